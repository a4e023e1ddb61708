#!/usr/bin/env python
"""Benchmark: the evaluation harness -- overhead per step, and the whole leaderboard's wall time.

1. **Harness vs SB3's evaluate_policy** (named baseline, same process): the LQR entry on the
   same BodyVelocity scenarios (10 ms, the smoke suite's scenario repeated), env steps/s through
   ``cmd_env.evaluation.evaluate`` (which also records info on the grid and scores every metric)
   against ``stable_baselines3.common.evaluation.evaluate_policy`` on the same env and policy.
2. **Leaderboard from scratch** (``--full``): every baseline on every task of the standard suite
   it applies to, on both backends (``--backends``), with ``--workers`` processes; wall time and
   scenarios/s, then ``cmd-bench leaderboard`` on the result files. Target (issue): <= 10 min on
   2 cores. Result files go to a temporary directory (``--out`` to keep them).

Usage: python benchmarks/bench_eval.py [--full] [--workers 2] [--backends analytic mujoco]
"""

from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path


def _overhead(reps: int):
    import gymnasium as gym
    import numpy as np
    from stable_baselines3.common.evaluation import evaluate_policy
    from stable_baselines3.common.vec_env import DummyVecEnv

    import cmd_env.envs  # noqa: F401
    from cmd_env.evaluation import baseline, baseline_policy, evaluate
    from cmd_env.evaluation.suites import Scenario, Suite, TaskSuite

    dur = 5.0
    sc = tuple(Scenario(id=f"s{i}", task="BodyVelocity", duration=dur, seed=i, reference=((0.0, 0.3, 0.2, 1.0),),
                        init_p=(0, 0, 0, 0.02), init_v=(0, 0, 0, 0)) for i in range(reps))
    suite = Suite("bench", 1, "-", 0.01, {"BodyVelocity": TaskSuite("BodyVelocity", (0.5, 0.5, 2.0), sc)})
    entry = baseline("lqr", dt=0.01)
    evaluate(entry, suite, "BodyVelocity", progress=False, scenario_ids=["s0"])  # warm-up (compile)
    t0 = time.perf_counter()
    evaluate(entry, suite, "BodyVelocity", progress=False)
    t_h = time.perf_counter() - t0
    steps = reps * int(round(dur / 0.01))
    venv = DummyVecEnv([lambda: gym.make("cmd_env/BodyVelocity-v0", dt=0.01, episode_seconds=dur)])
    pol = baseline_policy(venv.envs[0], "lqr")
    evaluate_policy(pol, venv, n_eval_episodes=1)
    t0 = time.perf_counter()
    evaluate_policy(pol, venv, n_eval_episodes=reps)
    t_s = time.perf_counter() - t0
    return steps / t_h, steps / t_s


def _full(workers: int, backends, out: Path):
    from cmd_env.evaluation import baseline, evaluate, load_suite
    from cmd_env.evaluation.entries import SUPPORTED
    from cmd_env.evaluation import leaderboard

    suite = load_suite("standard")
    n = 0
    t0 = time.perf_counter()
    for kind in ("backstepping", "lqr"):
        for task in sorted(suite.tasks):
            if task not in SUPPORTED[kind]:
                continue
            for be in backends:
                r = evaluate(baseline(kind), suite, task, be, out_dir=out, workers=workers, progress=True)
                n += len(r["scenarios"])
                print(f"  {kind:<13}{task:<18}{be:<9}{len(r['scenarios']):>3} scenarios  "
                      f"{time.perf_counter() - t0:7.1f} s", flush=True)
    t_eval = time.perf_counter() - t0
    t1 = time.perf_counter()
    leaderboard.main(["--results", str(out), "--out", str(out / "leaderboard.md"), "--no-plots", "--quiet"])
    return n, t_eval, time.perf_counter() - t1


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--reps", type=int, default=8, help="scenarios in the overhead comparison")
    ap.add_argument("--full", action="store_true", help="also time the whole standard-suite leaderboard")
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--backends", nargs="+", default=["analytic", "mujoco"], choices=["analytic", "mujoco"])
    ap.add_argument("--out", default=None)
    a = ap.parse_args(argv)
    h, s = _overhead(a.reps)
    print("| path (LQR entry, BodyVelocity, 10 ms) | env steps/s | ratio vs evaluate_policy |")
    print("|---|---:|---:|")
    print(f"| SB3 evaluate_policy (baseline) | {s:,.0f} | 1.00 |")
    print(f"| cmd_env.evaluation.evaluate (records + all metrics) | {h:,.0f} | {h / s:.2f} |")
    if a.full:
        out = Path(a.out) if a.out else Path(tempfile.mkdtemp(prefix="cmd-bench-eval-"))
        n, t_eval, t_lb = _full(a.workers, a.backends, out)
        print()
        print("| standard suite, every baseline | scenarios | wall [s] | scenarios/s | target |")
        print("|---|---:|---:|---:|---|")
        print(f"| evaluate ({', '.join(a.backends)}; {a.workers} workers) | {n} | {t_eval:.1f} | {n / t_eval:.2f} | "
              f"whole leaderboard <= 600 s |")
        print(f"| cmd-bench leaderboard (tables) | - | {t_lb:.1f} | - | - |")
        print(f"| total | | {t_eval + t_lb:.1f} | | {'met' if t_eval + t_lb <= 600 else 'NOT met'} |")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
