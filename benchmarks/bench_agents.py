#!/usr/bin/env python
"""Benchmark: PPO training throughput (env steps/s of ``model.learn``) on the batched CMD env.

Rows, all SB3 PPO (MlpPolicy 64x64, CPU) timed in this process, in three settings:

* ``zoo``: the shipped ``configs/agents/ppo.yml`` entry for BodyVelocity (16 envs x 256 steps,
  batch 1024, 10 epochs);
* ``throughput``: 256 envs x 32 steps, batch 4096, 4 epochs (many cheap envs, fewer updates per
  sample -- what the batched env is for);
* ``fast``: the settings of ``configs/agents/fast/ppo.yml``'s BodyVelocity entry, read from the
  file (256 envs x 64 steps, batch 4096, 3 epochs, VecNormalize on both rows) -- the config that
  ``--time-to-lqr`` is meant for; plain PPO and the CartPole baseline only.

Each row also gives env steps per CPU second of this process (``time.process_time``; torch on
one thread), beside the wall clock; on a loaded machine both are below the idle figure.

Each setting trains on ``cmd_env/BodyVelocity-v0`` through ``make_sb3_vec_env`` (one compiled call
steps all envs), on the residual env (:class:`agents.residual.ResidualVecEnv` over the batched
Gymnasium vector env at 1 ms, the agent at 10 ms: 10 inner steps of the base per agent step,
the agent's correction held) with the paper's backstepping as the base (one controller per env,
``cmd_env.evaluation.entries.baseline_policy``: the batched compiled base of
:mod:`agents.residual_fast`, one numba call per inner step for all envs, and, as the reference,
the per-env Python path it replaces, ``compiled_base=False``) and with a vectorised linear base
(the wrapper's own cost, no controller), and, as the named baseline, on Gymnasium's
``CartPoleVectorEnv`` (numpy-vectorised) through a small next-step adapter (one extra
transition per episode, the reset step; harmless for timing). ``ratio`` = steps/s over the
CartPole row of the same setting. Residual rows count agent steps (10 ms; the learner's
timesteps) and list the inner 1 ms env steps beside them. The env alone (random actions, no
learning) is listed for scale. Targets (issue): >= 20 k env steps/s for PPO on the batched env,
residual PPO >= 10 k, on 2 cores.

The machine may be shared: run it on an idle machine for figures to quote, and quote the load
average it prints. Usage: python benchmarks/bench_agents.py [--quick] [--threads 1]

``--time-to-lqr [--config configs/agents/fast/ppo.yml]`` (not in the default run; minutes): the
issue's "wall time for PPO to reach LQR's tracking error on BodyVelocity" (target <= 10 min).
The named baseline, LQR (the leaderboard's entry: 1 ms, the YAML gains), is scored first in
this process by the evaluation harness on the standard suite's BodyVelocity scenarios (or
``--scenarios``); then PPO trains with the given zoo config through ``cmd-bench train``'s own
env / model construction (:class:`agents.train._Training`), and every ``--eval-every`` env
steps the current policy (deterministic, frozen normaliser) is scored by the same harness code
(:func:`cmd_env.evaluation.runner.evaluate`, the same scenarios, the IQM of
:func:`cmd_env.evaluation.aggregate.iqm`). It prints one line per evaluation and the training
wall time (evaluations excluded; also the total) and env steps at which the IQM first reaches
LQR's, or that it did not within ``--max-steps`` (default: the config's ``n_timesteps``, the
horizon of its ``lin_`` schedules) / ``--max-minutes``. IQM only: the constraint figures are
printed beside it, not part of the criterion.
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # this checkout's agents / cmd_env

KINDS = ("cartpole", "cmd", "residual", "residual-per-env", "residual-linear")
SETTINGS = {
    "zoo": dict(n_envs=16, n_steps=256, batch_size=1024, n_epochs=10),
    "throughput": dict(n_envs=256, n_steps=32, batch_size=4096, n_epochs=4),
}
FAST_CONFIG = Path(__file__).resolve().parents[1] / "configs" / "agents" / "fast" / "ppo.yml"


def _fast_setting():
    """The ``fast`` setting: n_envs / n_steps / batch / epochs / normaliser of the BodyVelocity
    entry of ``configs/agents/fast/ppo.yml`` (read from the file, the time-to-LQR config)."""
    from agents.hyperparams import load_hyperparams

    hp = load_hyperparams("ppo", "cmd_env/BodyVelocity-v0", FAST_CONFIG)
    return dict(n_envs=int(hp["n_envs"]), n_steps=int(hp["n_steps"]), batch_size=int(hp["batch_size"]),
                n_epochs=int(hp["n_epochs"]), normalize=bool(hp.get("normalize", False)))


def _cartpole_venv(n):
    import gymnasium
    from stable_baselines3.common.vec_env import VecEnv

    class NextStepAdapter(VecEnv):
        """SB3 VecEnv over a next-step-autoreset Gymnasium VectorEnv (benchmark use only)."""

        def __init__(self, env):
            self.env = env
            super().__init__(env.num_envs, env.single_observation_space, env.single_action_space)

        def reset(self):
            obs, _ = self.env.reset(seed=0)
            return obs

        def step_async(self, actions):
            self._a = actions

        def step_wait(self):
            obs, rew, term, trunc, _ = self.env.step(np.asarray(self._a))
            done = term | trunc
            infos = [{} for _ in range(self.num_envs)]
            for i in np.nonzero(done)[0]:
                infos[i] = {"terminal_observation": obs[i].copy(), "TimeLimit.truncated": bool(trunc[i] and not term[i])}
            return obs, rew.astype(np.float32), done, infos

        def close(self):
            self.env.close()

        def get_attr(self, name, indices=None):
            return [None] * self.num_envs

        def set_attr(self, *a, **k):
            pass

        def env_method(self, *a, **k):
            return [None] * self.num_envs

        def env_is_wrapped(self, wrapper_class, indices=None):
            return [False] * self.num_envs

    return NextStepAdapter(gymnasium.make_vec("CartPole-v1", num_envs=n, vectorization_mode="vector_entry_point"))


class _LinearBase:
    """Vectorised linear feedback (the stand-in base of the residual-linear row)."""

    dt = 0.001

    def __init__(self, obs_dim=11, act_dim=4):
        self.K = 0.05 * np.random.default_rng(0).standard_normal((act_dim, obs_dim))

    def predict(self, obs, state=None, episode_start=None, deterministic=True):
        return np.clip(np.asarray(obs, dtype=np.float64) @ self.K.T, -1, 1), None

    def reset(self):
        pass


RES_ENV = {"dt": 0.001}  # the base's period; the agent acts at the task's default 10 ms


def _backstepping():
    import gymnasium

    from cmd_env.evaluation.entries import baseline_policy

    return baseline_policy(gymnasium.make("cmd_env/BodyVelocity-v0", **RES_ENV), "backstepping")


def _make(kind, n):
    from stable_baselines3.common.vec_env import VecMonitor

    from cmd_env.envs import make_sb3_vec_env

    if kind == "cmd":
        return VecMonitor(make_sb3_vec_env("cmd_env/BodyVelocity-v0", n, seed=0))
    if kind.startswith("residual"):
        from agents.residual import ResidualVecEnv
        from agents.vec import make_gym_vector_env

        base = {"base": _LinearBase()} if kind == "residual-linear" else {"base_factory": _backstepping}
        compiled = {"residual": True, "residual-per-env": False}.get(kind)  # (the linear base: batched)
        venv = ResidualVecEnv(make_gym_vector_env("cmd_env/BodyVelocity-v0", n, RES_ENV), **base, agent_dt=0.01,
                              compiled_base=compiled)
        venv.seed(0)
        return VecMonitor(venv)
    return VecMonitor(_cartpole_venv(n))


def time_ppo(kind, setting, rollouts):
    """``(agent env steps/s, inner env steps/s or None, agent env steps per CPU second)`` of PPO
    ``learn`` (the CPU figure: this process's CPU time, less sensitive to a shared machine's load)."""
    from stable_baselines3 import PPO

    s = SETTINGS[setting]
    venv = mon = _make(kind, s["n_envs"])
    if s.get("normalize"):  # the fast setting's VecNormalize (both rows, the baseline too)
        from stable_baselines3.common.vec_env import VecNormalize

        venv = VecNormalize(mon, gamma=0.99)
    model = PPO("MlpPolicy", venv, n_steps=s["n_steps"], batch_size=s["batch_size"], n_epochs=s["n_epochs"],
                seed=0, device="cpu", policy_kwargs={"net_arch": [64, 64]})
    per = s["n_envs"] * s["n_steps"]
    model.learn(per)  # warm-up: first rollout and update (allocations, numba, torch)
    inner = getattr(mon.venv, "n_inner_steps", None)
    t0, c0 = time.perf_counter(), time.process_time()
    model.learn(per * rollouts, reset_num_timesteps=False)
    dt, cpu = time.perf_counter() - t0, time.process_time() - c0
    inner_sps = None if inner is None else (mon.venv.n_inner_steps - inner) / dt
    venv.close()
    return per * rollouts / dt, inner_sps, per * rollouts / cpu


def time_env(n, steps):
    from cmd_env.envs import make_sb3_vec_env

    venv = make_sb3_vec_env("cmd_env/BodyVelocity-v0", n, seed=0)
    venv.reset()
    a = np.random.default_rng(0).uniform(-1, 1, (steps, n, 4)).astype(np.float32)
    venv.step(a[0])
    t0 = time.perf_counter()
    for k in range(steps):
        venv.step(a[k])
    return n * steps / (time.perf_counter() - t0)


#: the policy being trained, for the harness's builder (``__main__:_live_policy``; in process)
_LIVE = {}


def _live_policy(env):
    return _LIVE["policy"]


def _harness_iqm(entry, suite, scenario_ids):
    from cmd_env.evaluation.aggregate import iqm
    from cmd_env.evaluation.runner import evaluate

    res = evaluate(entry, suite, "BodyVelocity", progress=False, scenario_ids=scenario_ids)
    m = [r["metrics"] for r in res["scenarios"]]
    return (iqm(np.array([[x["tracking_score"] for x in m]])), float(np.mean([x["within_bounds_frac"] for x in m])),
            float(max(x["worst_violation"] for x in m)), sum(bool(x["fell"]) for x in m), len(m))


def time_to_lqr(args) -> int:
    """Train PPO on BodyVelocity with harness evaluations until its IQM reaches LQR's."""
    import tempfile

    from stable_baselines3.common.callbacks import BaseCallback

    from agents.train import TrainConfig, _Training
    from cmd_env.evaluation.entries import agent_env_kwargs
    from cmd_env.evaluation.runner import Entry, baseline
    from cmd_env.evaluation.suites import load

    suite = load("standard")
    ids = args.scenarios or [s.id for s in suite.task("BodyVelocity").scenarios]
    t0 = time.perf_counter()
    lqr = _harness_iqm(baseline("lqr"), suite, ids)
    print(f"LQR (named baseline, harness, {lqr[4]} scenarios {', '.join(ids)}): IQM {lqr[0]:.4f}, within bounds "
          f"{lqr[1]:.3f}, worst {lqr[2]:.2f}x, falls {lqr[3]} ({time.perf_counter() - t0:.0f} s)", flush=True)
    target = lqr[0]
    tmp = tempfile.mkdtemp(prefix="bench-ttl-")
    tr = _Training(TrainConfig(algo="ppo", env_id="cmd_env/BodyVelocity-v0", seed=args.seed, conf_file=args.config,
                               timesteps=args.max_steps, run_dir=tmp, progress=False, tensorboard=False))
    entry = Entry(name="ppo-live", kind="agent", dt=tr.dt, builder="__main__:_live_policy",
                  env=agent_env_kwargs({"env_kwargs": tr.hp.env_kwargs}))
    venv = tr.build_env(args.seed)
    model = tr.build_model(venv)
    state = {"train_s": 0.0, "eval_s": 0.0, "hit": None, "next": args.eval_every, "mark": None}

    class Evaluate(BaseCallback):
        def _on_training_start(self):
            state["mark"] = time.perf_counter()

        def _on_step(self):
            if self.num_timesteps < state["next"]:
                if state["train_s"] + time.perf_counter() - state["mark"] < args.max_minutes * 60:
                    return True
                state["train_s"] += time.perf_counter() - state["mark"]  # the cap: stop here
                return False
            now = time.perf_counter()
            state["train_s"] += now - state["mark"]
            state["next"] += args.eval_every
            _LIVE["policy"] = tr.policy(self.model)
            q, wb, worst, falls, n = _harness_iqm(entry, suite, ids)
            state["eval_s"] += time.perf_counter() - now
            print(f"  {self.num_timesteps:>9,d} steps  train {state['train_s']:7.1f} s  IQM {q:.4f}  "
                  f"(LQR {target:.4f})  within bounds {wb:.3f}  worst {worst:.2f}x  falls {falls}/{n}", flush=True)
            state["mark"] = time.perf_counter()
            if q <= target:
                state["hit"] = (self.num_timesteps, state["train_s"], state["train_s"] + state["eval_s"], q)
                return False
            return state["train_s"] < args.max_minutes * 60

    print(f"PPO ({args.config or 'configs/agents/ppo.yml'}, env kwargs {tr.hp.env_kwargs or {}}, {tr.hp.n_envs} "
          f"envs, seed {args.seed}, at most {tr.cfg.timesteps:,d} env steps): a harness evaluation every "
          f"{args.eval_every:,d} env steps", flush=True)
    try:
        model.learn(total_timesteps=tr.cfg.timesteps, callback=Evaluate(), progress_bar=False)
    finally:
        venv.close()
    load = os.getloadavg()[0] if hasattr(os, "getloadavg") else float("nan")
    if state["hit"]:
        steps, train_s, total_s, q = state["hit"]
        print(f"\nreached LQR's IQM ({q:.4f} <= {target:.4f}) after {steps:,d} env steps: {train_s / 60:.2f} min of "
              f"training ({total_s / 60:.2f} min with the evaluations); target <= 10 min -> "
              f"{'met' if train_s <= 600 else 'NOT met'}; load average {load:.1f} at end")
    else:
        print(f"\nLQR's IQM {target:.4f} NOT reached within {model.num_timesteps:,d} env steps / "
              f"{state['train_s'] / 60:.2f} min of training; load average {load:.1f} at end")
    return 0


# --- residual env (agents/residual.py): where an inner 1 ms step's time goes, no learner -------------
def time_residual_parts(n=256, steps=30):
    """us per env and inner 1 ms step of the residual env on backstepping (agent actions
    ``N(0, 0.3^2)``, 10 inner steps per agent step), no learner: the whole ``ResidualVecEnv.step``
    on the batched compiled base and on the per-env Python base, and its two compiled parts --
    the batched env step alone (the named baseline: zero actions, the same 1 ms env) and the
    compiled base call (:meth:`agents.residual_fast.CompiledBackstepping.actions`)."""
    from agents.residual import ResidualVecEnv
    from agents.vec import make_gym_vector_env

    a = 0.3 * np.random.default_rng(0).standard_normal((steps + 2, n, 4))
    out = {}
    for compiled in (True, False):
        venv = ResidualVecEnv(make_gym_vector_env("cmd_env/BodyVelocity-v0", n, RES_ENV), base_factory=_backstepping,
                              agent_dt=0.01, compiled_base=compiled)
        venv.seed(0)
        venv.reset()
        venv.step(a[0])
        m = steps if compiled else max(2, steps // 10)
        t_base = [0.0]
        if compiled:
            inner = venv.compiled.actions

            def timed(*args, _f=inner):
                t0 = time.perf_counter()
                r = _f(*args)
                t_base[0] += time.perf_counter() - t0
                return r

            venv.compiled.actions = timed
        i0 = venv.n_inner_steps
        t0 = time.perf_counter()
        for k in range(m):
            venv.step(a[k + 1])
        total = time.perf_counter() - t0
        per = 1e6 / (venv.n_inner_steps - i0)
        out["compiled" if compiled else "per-env"] = total * per
        if compiled:
            out["base"] = t_base[0] * per
        venv.close()
    venv = make_gym_vector_env("cmd_env/BodyVelocity-v0", n, RES_ENV)
    venv.reset(seed=0)
    z = np.zeros((n, 4))
    venv.step(z)
    t0 = time.perf_counter()
    for _ in range(steps * 10):
        venv.step(z)
    out["env"] = (time.perf_counter() - t0) / (steps * 10 * n) * 1e6
    return out


# --- projection safety layer (agents/safety.py): its cost per env step, batched N = 16 ---------------
def time_safety_layer(n=16, steps=300):
    """us per env step of the BodyVelocity batched env alone (the named baseline) and of the same
    env under :class:`agents.safety.SafetyVecEnv` (projection in the loop), on PPO-like exploration
    actions (``N(0, 0.37^2)``: ``log_std_init = -1``) -- most of them get projected -- and the
    fraction per stage."""
    from agents.safety import SafetyVecEnv
    from cmd_env.envs import make_sb3_vec_env

    a = np.clip(0.37 * np.random.default_rng(0).standard_normal((steps + 10, n, 4)), -1, 1).astype(np.float32)
    out = {}
    for kind in ("env", "safety"):
        venv = make_sb3_vec_env("cmd_env/BodyVelocity-v0", n, seed=0)
        if kind == "safety":
            venv = SafetyVecEnv(venv)
        venv.reset()
        for k in range(10):
            venv.step(a[k])
        t0 = time.perf_counter()
        for k in range(10, steps + 10):
            venv.step(a[k])
        out[kind] = (time.perf_counter() - t0) / (steps * n) * 1e6
        if kind == "safety":
            out["stages"] = venv.layer.stage_fractions()
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--quick", action="store_true", help="fewer rollouts (noisier)")
    ap.add_argument("--threads", type=int, default=1, help="torch threads (default 1)")
    ap.add_argument("--rows", nargs="+", default=list(KINDS), choices=KINDS,
                    help="rows to time (the CartPole baseline always runs)")
    ap.add_argument("--time-to-lqr", action="store_true",
                    help="wall time for PPO to reach LQR's BodyVelocity IQM (harness evaluations; minutes)")
    ap.add_argument("--config", default=None, help="--time-to-lqr: the zoo config (default configs/agents/ppo.yml)")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--eval-every", type=int, default=50_000, help="--time-to-lqr: env steps between evaluations")
    ap.add_argument("--max-steps", type=int, default=None,
                    help="--time-to-lqr: env steps at most (default: the config's n_timesteps, the horizon of "
                         "its lin_ schedules)")
    ap.add_argument("--max-minutes", type=float, default=15.0, help="--time-to-lqr: training wall-time cap")
    ap.add_argument("--scenarios", nargs="+", default=None, help="--time-to-lqr: standard-suite BodyVelocity ids")
    args = ap.parse_args(argv)
    import torch

    torch.set_num_threads(args.threads)
    if args.time_to_lqr:
        load = os.getloadavg()[0] if hasattr(os, "getloadavg") else float("nan")
        print(f"bench_agents --time-to-lqr: torch threads {args.threads}, {os.cpu_count()} CPUs, load average "
              f"{load:.1f} at start", flush=True)
        return time_to_lqr(args)
    SETTINGS["fast"] = _fast_setting()
    rollouts = {"zoo": 2 if args.quick else 6, "throughput": 3 if args.quick else 10, "fast": 2 if args.quick else 5}
    res_rollouts = 1 if args.quick else 2  # (the per-env Python backstepping: ~10x the time per rollout)
    load = os.getloadavg()[0] if hasattr(os, "getloadavg") else float("nan")
    print(f"bench_agents: torch threads {args.threads}, {os.cpu_count()} CPUs, load average {load:.1f} at start")
    rows = []
    for setting in SETTINGS:
        base = None
        for kind in ("cartpole", *[k for k in KINDS if k in args.rows and k != "cartpole"
                                   and (setting != "fast" or k == "cmd")]):  # fast: the plain PPO row
            n_roll = res_rollouts if kind == "residual-per-env" else rollouts[setting]
            sps, inner, cps = time_ppo(kind, setting, n_roll)
            base = sps if kind == "cartpole" else base
            rows.append((setting, kind, sps, sps / base, inner, cps))
            extra = f" ({inner:,.0f} inner 1 ms steps/s)" if inner is not None else ""
            print(f"  {setting:<10} {kind:<15} {sps:>10,.0f} steps/s ({cps:,.0f} per CPU s){extra}", flush=True)
    env_sps = time_env(256, 50 if args.quick else 200)
    end_load = os.getloadavg()[0] if hasattr(os, "getloadavg") else float("nan")
    names = {"cartpole": "SB3 PPO, gymnasium CartPoleVectorEnv (baseline)",
             "cmd": "SB3 PPO, make_sb3_vec_env BodyVelocity",
             "residual": "SB3 PPO, residual on backstepping (batched compiled base), base 1 ms in a 10 ms agent step "
                         "(BodyVelocity)",
             "residual-per-env": "SB3 PPO, residual on backstepping (per-env Python base, the reference path), "
                                 "1 ms in 10 ms (BodyVelocity)",
             "residual-linear": "SB3 PPO, residual on a vectorised linear base, 1 ms in 10 ms (BodyVelocity)"}
    print()
    print("| setting | run | env steps/s (agent) | per CPU s | inner 1 ms steps/s | ratio vs CartPole |")
    print("|---|---|---:|---:|---:|---:|")
    for setting, kind, sps, ratio, inner, cps in rows:
        s = SETTINGS[setting]
        label = (f"{setting} ({s['n_envs']} envs x {s['n_steps']}, batch {s['batch_size']}, {s['n_epochs']} epochs"
                 f"{', VecNormalize' if s.get('normalize') else ''})")
        print(f"| {label} | {names[kind]} | {sps:,.0f} | {cps:,.0f} | {'-' if inner is None else f'{inner:,.0f}'} "
              f"| {ratio:.2f} |")
    print(f"| - | BodyVelocity batched env alone, 256 envs, random actions | {env_sps:,.0f} | - | - | - |")
    if "residual" in args.rows:  # where the residual env's inner step goes (no learner)
        rp = time_residual_parts(256, 10 if args.quick else 30)
        print(f"\n| residual env on backstepping, 256 envs, no learner | us per env and inner 1 ms step | ratio vs env "
              f"step |\n|---|---:|---:|\n| batched env step alone, 1 ms (baseline) | {rp['env']:.2f} | 1.00 |\n"
              f"| compiled base call (all envs, one numba call) | {rp['base']:.2f} | {rp['base'] / rp['env']:.2f} |\n"
              f"| ResidualVecEnv.step, compiled base (all of it) | {rp['compiled']:.2f} | "
              f"{rp['compiled'] / rp['env']:.2f} |\n| ResidualVecEnv.step, per-env Python base | {rp['per-env']:.2f} | "
              f"{rp['per-env'] / rp['env']:.2f} |")
    sl = time_safety_layer(16, 100 if args.quick else 300)  # the projection safety layer's cost
    st = sl["stages"]
    print(f"\n| safety layer (N = 16, BodyVelocity) | us per env step | ratio vs env step |\n|---|---:|---:|\n"
          f"| batched env step alone (baseline) | {sl['env']:.1f} | 1.00 |\n"
          f"| env step + SafetyVecEnv projection ({st['projected'] + st['tilt_dropped'] + st['least_violation']:.0%} "
          f"projected, {st['tilt_dropped'] + st['least_violation']:.1%} fallback) | {sl['safety']:.1f} | "
          f"{sl['safety'] / sl['env']:.1f} |")
    print(f"\nload average {load:.1f} at start, {end_load:.1f} at end (on a shared machine the figures "
          "are lower bounds)")
    best = max([sps for setting, kind, sps, *_ in rows if kind == "cmd"], default=float("nan"))
    print(f"target >= 20,000 env steps/s (PPO, batched env): best {best:,.0f} -> "
          f"{'met' if best >= 20_000 else 'NOT met'}")
    best = max([sps for setting, kind, sps, *_ in rows if kind == "residual"], default=float("nan"))
    print(f"target >= 10,000 env steps/s (residual PPO on backstepping): best {best:,.0f} -> "
          f"{'met' if best >= 10_000 else 'NOT met'}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
