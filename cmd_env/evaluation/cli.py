"""``cmd-bench eval``: score an entry on a suite (or a recorded log) with the harness.

Examples::

    cmd-bench eval --entry backstepping --suite standard --task all --backend both
    cmd-bench eval --entry lqr --task BodyVelocity --suite smoke --workers 2
    cmd-bench eval --entry mpc --suite standard --task Position --backend mujoco
    cmd-bench eval --entry mpc --set horizon=75 --name mpc-h75 --task BodyVelocity --out results/demo/runs
    cmd-bench eval --builder mypkg.policies:make --dt 0.01 --name mine --task BodyVelocity
    cmd-bench eval --log robot_run.csv --suite standard
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import sys
from pathlib import Path

from cmd_env.errors import ParameterError


def _parser():
    ap = argparse.ArgumentParser(prog="cmd-bench eval", description=__doc__.split("\n\n")[0],
                                 formatter_class=argparse.RawDescriptionHelpFormatter,
                                 epilog=__doc__.split("\n\n", 1)[1])
    ap.add_argument("--entry", default=None,
                    help="a baseline (backstepping, lqr, mpc), or agent:RUN_DIR / bundle:DIR when those packages exist")
    ap.add_argument("--builder", default=None, help="module:function(env, **args) -> Policy (a custom entry)")
    ap.add_argument("--name", default=None, help="entry name for --builder (default: the function name), a baseline with --set, or "
                    "agent:DIR (default: the run tag, e.g. ppo, ppo-res-backstepping, ppo-lag)")
    ap.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                    help="a baseline's override, repeatable: a gain (backstepping, lqr: K_v=5) or a dotted key of "
                    "configs/baselines/mpc.yaml (horizon=75, bound_margin=0.9, weights.body_velocity.q_vy=20); "
                    "VALUE is read as YAML; give the variant its own --name")
    ap.add_argument("--dt", type=float, default=None, help="the entry's control period [s] (backstepping, lqr: 0.001; mpc: 0.02)")
    ap.add_argument("--suite", default="standard", help="suite name (configs/suites/) or path (default standard)")
    ap.add_argument("--task", nargs="+", default=["all"], help="task names, or 'all' (the suite's tasks the entry supports)")
    ap.add_argument("--backend", default="analytic", choices=["analytic", "mujoco", "both"])
    ap.add_argument("--scenario", nargs="+", default=None, help="only these scenario ids")
    ap.add_argument("--workers", type=int, default=1, help="processes over scenarios (default 1)")
    ap.add_argument("--out", default=None, help="results directory (default results/runs)")
    ap.add_argument("--resume", action="store_true", help="skip scenarios an interrupted run finished")
    ap.add_argument("--quiet", action="store_true", help="no progress bars, only the summary")
    ap.add_argument("--log", default=None, help="score a recorded log (CSV, format cmd-bench-log/1) instead")
    return ap


def _overrides(items) -> dict:
    """``--set KEY=VALUE`` items -> {KEY: value} (VALUE parsed as YAML: numbers, lists, true; a string
    that reads as a float, e.g. ``2.5e1``, is that float)."""
    import yaml

    out = {}
    for item in items:
        key, eq, val = item.partition("=")
        if not eq or not key.strip():
            raise ParameterError("--set", item, "KEY=VALUE")
        try:
            v = yaml.safe_load(val)
        except yaml.YAMLError:
            raise ParameterError("--set", item, "KEY=VALUE with a YAML value") from None
        if isinstance(v, str):  # YAML 1.1 reads 2.5e1 as a string
            try:
                v = float(v)
            except ValueError:
                pass
        out[key.strip()] = v
    return out


def _entry(a):
    from cmd_env.evaluation.runner import Entry, baseline

    if (a.entry is None) == (a.builder is None) and a.log is None:
        raise ParameterError("--entry/--builder", None, "exactly one of --entry NAME or --builder module:function")
    if a.builder is not None:
        if ":" not in a.builder or a.dt is None:
            raise ParameterError("--builder", a.builder, "module:function together with --dt SECONDS")
        return Entry(name=a.name or a.builder.split(":")[1], kind="custom", dt=a.dt, builder=a.builder)
    if a.set and a.entry not in ("backstepping", "lqr", "mpc"):
        raise ParameterError("--set", a.set, "overrides of a baseline entry (backstepping, lqr, mpc)")
    if a.entry in ("backstepping", "lqr", "mpc"):
        e = baseline(a.entry, **({"dt": a.dt} if a.dt else {}), **_overrides(a.set))
        return dataclasses.replace(e, name=a.name) if a.name else e
    kind, _, path = a.entry.partition(":")
    if kind in ("agent", "bundle") and path:
        from cmd_env.evaluation.entries import agent_entry, bundle_entry

        if not Path(path).exists():
            raise ParameterError("--entry", a.entry, f"{kind}:PATH with an existing {'run' if kind == 'agent' else 'bundle'} directory")
        if kind == "agent":
            return agent_entry(path, dt=a.dt, name=a.name)
        return bundle_entry(path, dt=a.dt)
    raise ParameterError("--entry", a.entry, "backstepping, lqr, mpc, agent:RUN_DIR or bundle:DIR")


def main(argv) -> int:
    a = _parser().parse_args(argv)
    from cmd_env import results_dir
    from cmd_env.evaluation import suites as S

    if a.workers < 1 or a.workers > 64:
        raise ParameterError("--workers", a.workers, "1..64")
    if a.dt is not None and not (0 < a.dt <= 0.1):
        raise ParameterError("--dt", a.dt, "(0, 0.1] s")
    suite = S.load(a.suite)
    if a.log is not None:
        from cmd_env.evaluation.log import score_log

        rec = score_log(a.log, suite)
        print(json.dumps(rec, indent=1, sort_keys=True))
        return 0
    entry = _entry(a)
    from cmd_env.evaluation.entries import SUPPORTED
    from cmd_env.evaluation.runner import evaluate

    if a.task == ["all"]:
        if "task" in entry.args:  # a trained agent: the task it was trained on
            tasks = [entry.args["task"]]
        else:
            tasks = [t for t in sorted(suite.tasks) if entry.kind != "baseline" or t in SUPPORTED[entry.args["kind"]]]
    else:
        tasks = a.task
        for t in tasks:
            suite.task(t)
    backends = ["analytic", "mujoco"] if a.backend == "both" else [a.backend]
    out = Path(a.out) if a.out else results_dir() / "runs"
    rows = []
    for task in tasks:
        for be in backends:
            r = evaluate(entry, suite, task, be, out_dir=out, workers=a.workers, resume=a.resume,
                         progress=not a.quiet, scenario_ids=a.scenario)
            ms = [s["metrics"] for s in r["scenarios"]]  # (all runs x scenarios)
            n = len(ms)
            rows.append((task, be, n, sum(m["tracking_score"] for m in ms) / n,
                         sum(m["within_bounds_frac"] for m in ms) / n, max(m["worst_violation"] for m in ms),
                         sum(m["fell"] for m in ms)))
    runs = f" ({entry.n_runs} runs)" if entry.n_runs > 1 else ""
    print(f"{entry.name}{runs} on suite {suite.name} (v{suite.version}, {suite.hash[:12]}) -> {out}")
    print(f"{'task':<18}{'backend':<10}{'n':>4}{'track':>9}{'in-bounds':>11}{'worst':>8}{'falls':>7}")
    for task, be, n, tr, wb, wv, f in rows:
        print(f"{task:<18}{be:<10}{n:>4}{tr:>9.4f}{wb:>11.3f}{wv:>8.2f}{f:>7}")
    return 0


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main(sys.argv[1:]))
