"""Env throughput: cmd_env envs against named Gymnasium baselines run in the same process.

    .venv/bin/python benchmarks/bench_envs.py [--repeats 9] [--quick] [--out results/bench_envs.local.md]

Timings are not checked in (they change from run to run): ``--out`` writes the table to an
untracked file (``results/*.local.md`` is git-ignored), atomically.

Rows (env steps per second, random actions drawn beforehand, auto-reset on episode end; each
row's runs alternate with its baseline's within a round, best of ``--repeats`` rounds each):

* single env (``gymnasium.make``, with its default wrappers) vs ``Pendulum-v1``, and the
  model's public single-state RK4 alone (a reference: it includes argument checks the env's
  direct kernel call does not make);
* batched analytic env (``gymnasium.make_vec(..., vectorization_mode="vector_entry_point")``) at
  N = 64, 1024, 4096 vs Gymnasium's numpy ``CartPole-v1`` vector env at the same N (its
  ``vector_entry_point``), plus the SB3 ``VecEnv`` at the same N, and the model's batched RK4
  alone at the same N (the ceiling of any env on this model);
* MuJoCo-backed env vs ``InvertedPendulum-v5``.

The ratio column is cmd_env / baseline. Timings are wall-clock, best of ``--repeats`` runs.
"""

from __future__ import annotations

import argparse
import platform
import time

import gymnasium as gym
import numpy as np

import cmd_env.envs  # noqa: F401  (registers the IDs)


def _single_runner(env, n_steps, seed=0):
    """A function timing ``n_steps`` random-action steps of ``env`` (auto-reset on episode end)."""
    env.reset(seed=seed)
    env.action_space.seed(seed)
    acts = [env.action_space.sample() for _ in range(1000)]

    def run():
        env.reset(seed=seed)
        t0 = time.perf_counter()
        for k in range(n_steps):
            _, _, term, trunc, _ = env.step(acts[k % 1000])
            if term or trunc:
                env.reset()
        return n_steps / (time.perf_counter() - t0)

    return run


def _interleaved(runners, repeats):
    """Best rate of each runner over ``repeats`` rounds, the runners alternating within a round
    (so that a slow spell of a shared machine hits both sides of a ratio alike)."""
    best = [0.0] * len(runners)
    for _ in range(repeats):
        for i, r in enumerate(runners):
            best[i] = max(best[i], r())
    return best


def _vector_runner(venv, n_steps, seed=0):
    """A function timing ``n_steps`` batched random-action steps (Gymnasium or SB3 ``VecEnv``)."""
    rng = np.random.default_rng(seed)
    if hasattr(venv, "seed"):  # SB3: seed(s) then reset()
        venv.seed(seed)
        venv.reset()
        shape = (venv.num_envs,) + venv.action_space.shape
        acts = [rng.uniform(-1, 1, shape).astype(np.float32) for _ in range(16)]
    else:
        venv.reset(seed=seed)
        space = venv.action_space
        if isinstance(space, gym.spaces.MultiDiscrete):
            acts = [rng.integers(0, 2, space.shape) for _ in range(16)]
        else:
            acts = [rng.uniform(-1, 1, space.shape).astype(np.float32) for _ in range(16)]

    def run():
        t0 = time.perf_counter()
        for k in range(n_steps):
            venv.step(acts[k % 16])
        return n_steps * venv.num_envs / (time.perf_counter() - t0)

    return run


def _physics_runner(n, n_steps):
    """The model's public batched RK4 alone (``rk4_step_u``, 2 substeps of the 10 ms period):
    for a batch, the rate no env built on it can exceed, bookkeeping excluded."""
    from cmd_env.model import CMDParams, rk4_step_u

    prm = CMDParams.paper()
    rng = np.random.default_rng(0)
    shape = () if n is None else (n,)  # None: one state of shape (4,), as the single env steps it
    p = np.zeros(shape + (4,))
    p[..., 3] = rng.uniform(-0.05, 0.05, shape)
    v = rng.uniform(-0.05, 0.05, shape + (4,))
    u = rng.uniform(-1, 1, shape + (3,))
    rk4_step_u(p, v, u, prm, 0.01, 2)

    def run():
        t0 = time.perf_counter()
        for _ in range(n_steps):
            rk4_step_u(p, v, u, prm, 0.01, 2)
        return n_steps * (1 if n is None else n) / (time.perf_counter() - t0)

    return run


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="fewer steps (a smoke run)")
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--out", default=None, help="also write the markdown table here")
    ap.add_argument("--sizes", default="64,1024,4096")
    args = ap.parse_args(argv)
    q = args.quick
    n_single = 2000 if q else 20000
    n_mj = 200 if q else 2000
    rows = []

    def row(what, ours, base_name, base):
        rows.append((what, ours, base_name, base, ours / base))
        print(f"{what:48s} {ours:12.0f} | {base_name:34s} {base:12.0f} | ratio {ours / base:6.3f}", flush=True)

    # ---------------------------------------------------------------- single envs
    pend_run = _single_runner(gym.make("Pendulum-v1"), n_single)

    def single(what, env, n):
        ours, pend = _interleaved([_single_runner(env, n), pend_run], args.repeats)
        row(what, ours, "Pendulum-v1 (make)", pend)

    for eid in ("cmd_env/Balance-v0", "cmd_env/BodyVelocity-v0", "cmd_env/InertialVelocity-v0",
                "cmd_env/Position-v0", "cmd_env/Trajectory-v0"):
        single(f"{eid} (single, make)", gym.make(eid), n_single)
    single("cmd_env/BodyVelocity-v0 action_mode=u (single)", gym.make("cmd_env/BodyVelocity-v0", action_mode="u"),
           n_single)
    single("cmd_env/BodyVelocity-v0 action_mode=w (single)", gym.make("cmd_env/BodyVelocity-v0", action_mode="w"),
           n_single // 4)
    single("cmd_env/BodyVelocity-v0 param. randomisation (single)",
           gym.make("cmd_env/BodyVelocity-v0", robustness={"param_randomization": {"m_p": 0.1}}), n_single // 4)
    phys, pend = _interleaved([_physics_runner(None, n_single), pend_run], args.repeats)
    row("  physics alone: model rk4_step_u, one state (reference)", phys, "Pendulum-v1 (make)", pend)

    # ---------------------------------------------------------------- batched
    from cmd_env.envs.sb3 import make_sb3_vec_env

    for n in [int(s) for s in args.sizes.split(",")]:
        steps = max(20, (20000 if not q else 2000) // n * 10) if n <= 1024 else (50 if not q else 10)
        base = f"CartPole-v1 vector_entry_point N={n}"
        runners = [
            _vector_runner(gym.make_vec("CartPole-v1", num_envs=n, vectorization_mode="vector_entry_point"), steps),
            _vector_runner(gym.make_vec("cmd_env/BodyVelocity-v0", num_envs=n, vectorization_mode="vector_entry_point"),
                           steps),
            _vector_runner(gym.make_vec("cmd_env/BodyVelocity-v0", num_envs=n, vectorization_mode="vector_entry_point",
                                        robustness={"param_randomization": {"m_p": 0.1}}), steps),
            _vector_runner(make_sb3_vec_env("cmd_env/BodyVelocity-v0", n), steps),
            _physics_runner(n, steps),
        ]
        cart, ours, ours_r, sb3, phys = _interleaved(runners, args.repeats)
        row(f"cmd_env/BodyVelocity-v0 VectorEnv N={n}", ours, base, cart)
        row(f"  same, param. randomisation N={n}", ours_r, base, cart)
        row(f"cmd_env/BodyVelocity-v0 SB3 VecEnv N={n}", sb3, base, cart)
        row(f"  physics alone: model rk4_step_u N={n} (ceiling)", phys, base, cart)

    # ---------------------------------------------------------------- MuJoCo
    try:
        ours, inv = _interleaved([_single_runner(gym.make("cmd_env/Balance-MuJoCo-v0"), n_mj),
                                  _single_runner(gym.make("InvertedPendulum-v5"), n_mj * 5)], args.repeats)
        row("cmd_env/Balance-MuJoCo-v0 (single, make)", ours, "InvertedPendulum-v5 (make)", inv)
    except Exception as e:  # noqa: BLE001
        print(f"MuJoCo rows skipped: {type(e).__name__}: {e}")

    lines = [
        f"Env throughput (env steps/s, best of {args.repeats}; {platform.processor() or platform.machine()}, "
        f"numpy {np.__version__}, gymnasium {gym.__version__}{', quick' if q else ''})",
        "",
        "| cmd_env | steps/s | baseline (same process) | steps/s | ratio |",
        "|---|---:|---|---:|---:|",
    ]
    for what, ours, bname, base, ratio in rows:
        lines.append(f"| {what.strip()} | {ours:,.0f} | {bname} | {base:,.0f} | {ratio:.3f} |")
    table = "\n".join(lines)
    print()
    print(table)
    if args.out:
        import os

        tmp = f"{args.out}.{os.getpid()}.tmp"
        with open(tmp, "w") as f:
            f.write(table + "\n")
        os.replace(tmp, args.out)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
