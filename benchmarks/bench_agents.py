#!/usr/bin/env python
"""Benchmark: PPO training throughput (env steps/s of ``model.learn``) on the batched CMD env.

Rows, all SB3 PPO (MlpPolicy 64x64, CPU) timed in this process, in two settings:

* ``zoo``: the shipped ``configs/agents/ppo.yml`` entry for BodyVelocity (16 envs x 256 steps,
  batch 1024, 10 epochs);
* ``throughput``: 256 envs x 32 steps, batch 4096, 4 epochs (many cheap envs, fewer updates per
  sample -- what the batched env is for).

Each setting trains on ``cmd_env/BodyVelocity-v0`` through ``make_sb3_vec_env`` (one compiled call
steps all envs), on the residual env (:class:`agents.residual.ResidualVecEnv` over the batched
Gymnasium vector env at 1 ms, the agent at 10 ms: 10 inner steps of the base per agent step,
the agent's correction held) with the paper's backstepping as the base (one controller per env,
``cmd_env.evaluation.entries.baseline_policy``) and with a vectorised linear base (the
wrapper's own cost, no controller), and, as the named baseline, on Gymnasium's
``CartPoleVectorEnv`` (numpy-vectorised) through a small next-step adapter (one extra
transition per episode, the reset step; harmless for timing). ``ratio`` = steps/s over the
CartPole row of the same setting. Residual rows count agent steps (10 ms; the learner's
timesteps) and list the inner 1 ms env steps beside them. The env alone (random actions, no
learning) is listed for scale. Targets (issue): >= 20 k env steps/s for PPO on the batched env,
residual PPO >= 10 k, on 2 cores.

The machine may be shared: run it on an idle machine for figures to quote, and quote the load
average it prints. Usage: python benchmarks/bench_agents.py [--quick] [--threads 1]
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # this checkout's agents / cmd_env

KINDS = ("cartpole", "cmd", "residual", "residual-linear")
SETTINGS = {
    "zoo": dict(n_envs=16, n_steps=256, batch_size=1024, n_epochs=10),
    "throughput": dict(n_envs=256, n_steps=32, batch_size=4096, n_epochs=4),
}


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
        venv = ResidualVecEnv(make_gym_vector_env("cmd_env/BodyVelocity-v0", n, RES_ENV), **base, agent_dt=0.01)
        venv.seed(0)
        return VecMonitor(venv)
    return VecMonitor(_cartpole_venv(n))


def time_ppo(kind, setting, rollouts):
    """``(agent env steps/s, inner env steps/s or None)`` of PPO ``learn``."""
    from stable_baselines3 import PPO

    s = SETTINGS[setting]
    venv = _make(kind, s["n_envs"])
    model = PPO("MlpPolicy", venv, n_steps=s["n_steps"], batch_size=s["batch_size"], n_epochs=s["n_epochs"],
                seed=0, device="cpu", policy_kwargs={"net_arch": [64, 64]})
    per = s["n_envs"] * s["n_steps"]
    model.learn(per)  # warm-up: first rollout and update (allocations, numba, torch)
    inner = getattr(venv.venv, "n_inner_steps", None)
    t0 = time.perf_counter()
    model.learn(per * rollouts, reset_num_timesteps=False)
    dt = time.perf_counter() - t0
    inner_sps = None if inner is None else (venv.venv.n_inner_steps - inner) / dt
    venv.close()
    return per * rollouts / dt, inner_sps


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


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--quick", action="store_true", help="fewer rollouts (noisier)")
    ap.add_argument("--threads", type=int, default=1, help="torch threads (default 1)")
    ap.add_argument("--rows", nargs="+", default=list(KINDS), choices=KINDS,
                    help="rows to time (the CartPole baseline always runs)")
    args = ap.parse_args(argv)
    import torch

    torch.set_num_threads(args.threads)
    rollouts = {"zoo": 2 if args.quick else 6, "throughput": 3 if args.quick else 10}
    res_rollouts = 1 if args.quick else 2  # (the Python backstepping: ~10x the time per rollout)
    load = os.getloadavg()[0] if hasattr(os, "getloadavg") else float("nan")
    print(f"bench_agents: torch threads {args.threads}, {os.cpu_count()} CPUs, load average {load:.1f} at start")
    rows = []
    for setting in SETTINGS:
        base = None
        for kind in ("cartpole", *[k for k in KINDS if k in args.rows and k != "cartpole"]):
            n_roll = rollouts[setting] if kind in ("cartpole", "cmd", "residual-linear") else res_rollouts
            sps, inner = time_ppo(kind, setting, n_roll)
            base = sps if kind == "cartpole" else base
            rows.append((setting, kind, sps, sps / base, inner))
            extra = f" ({inner:,.0f} inner 1 ms steps/s)" if inner is not None else ""
            print(f"  {setting:<10} {kind:<15} {sps:>10,.0f} steps/s{extra}", flush=True)
    env_sps = time_env(256, 50 if args.quick else 200)
    end_load = os.getloadavg()[0] if hasattr(os, "getloadavg") else float("nan")
    names = {"cartpole": "SB3 PPO, gymnasium CartPoleVectorEnv (baseline)",
             "cmd": "SB3 PPO, make_sb3_vec_env BodyVelocity",
             "residual": "SB3 PPO, residual on backstepping, base 1 ms in a 10 ms agent step (BodyVelocity)",
             "residual-linear": "SB3 PPO, residual on a vectorised linear base, 1 ms in 10 ms (BodyVelocity)"}
    print()
    print("| setting | run | env steps/s (agent) | inner 1 ms steps/s | ratio vs CartPole |")
    print("|---|---|---:|---:|---:|")
    for setting, kind, sps, ratio, inner in rows:
        s = SETTINGS[setting]
        label = f"{setting} ({s['n_envs']} envs x {s['n_steps']}, batch {s['batch_size']}, {s['n_epochs']} epochs)"
        print(f"| {label} | {names[kind]} | {sps:,.0f} | {'-' if inner is None else f'{inner:,.0f}'} | {ratio:.2f} |")
    print(f"| - | BodyVelocity batched env alone, 256 envs, random actions | {env_sps:,.0f} | - | - |")
    print(f"\nload average {load:.1f} at start, {end_load:.1f} at end (on a shared machine the figures "
          "are lower bounds)")
    best = max([sps for setting, kind, sps, _, _ in rows if kind == "cmd"], default=float("nan"))
    print(f"target >= 20,000 env steps/s (PPO, batched env): best {best:,.0f} -> "
          f"{'met' if best >= 20_000 else 'NOT met'}")
    best = max([sps for setting, kind, sps, _, _ in rows if kind == "residual"], default=float("nan"))
    print(f"target >= 10,000 env steps/s (residual PPO on backstepping): best {best:,.0f} -> "
          f"{'met' if best >= 10_000 else 'NOT met'}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
