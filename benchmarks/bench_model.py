#!/usr/bin/env python
"""Benchmark: batched RK4 model steps per second vs gymnasium's numpy CartPole vector env.

One "model step" = one RK4 step (4 evaluations of the generated dynamics) of one state.
The baseline is ``gymnasium.make_vec("CartPole-v1", num_envs=N, vectorization_mode=
"vector_entry_point")`` stepped in the same process with random actions (env steps/s). Target
(issue): at N = 1024 the CMD model reaches >= 0.25x CartPole's steps/s.

Usage: python benchmarks/bench_model.py [--quick]
"""

from __future__ import annotations

import argparse
import time

import numpy as np


def _rate(fn, n_items, min_time):
    fn()  # warm-up
    reps, t0 = 0, time.perf_counter()
    while True:
        fn()
        reps += 1
        dt = time.perf_counter() - t0
        if dt >= min_time:
            return reps * n_items / dt, dt / reps


def cmd_rate(N, min_time):
    from cmd_env.model import CMDParams, rk4_step

    P = CMDParams.paper()
    rng = np.random.default_rng(0)
    if N == 1:
        p, v = np.array([0, 0, 0, 0.05]), np.zeros(4)
        tau = np.full(4, 0.01)
    else:
        p = np.zeros((N, 4))
        p[:, 3] = rng.uniform(-0.1, 0.1, N)
        v = rng.normal(size=(N, 4)) * 0.1
        tau = rng.normal(size=(N, 4)) * 0.01
    return _rate(lambda: rk4_step(p, v, tau, P, 1e-3), N, min_time)


def cartpole_rate(N, min_time):
    import gymnasium as gym

    if N == 1:
        env = gym.make("CartPole-v1")
        env.reset(seed=0)
        a = 1

        def step():
            _, _, term, trunc, _ = env.step(a)
            if term or trunc:
                env.reset()
    else:
        env = gym.make_vec("CartPole-v1", num_envs=N, vectorization_mode="vector_entry_point")
        env.reset(seed=0)
        acts = np.random.default_rng(0).integers(0, 2, size=N)

        def step():
            env.step(acts)

    return _rate(step, N, min_time)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--quick", action="store_true", help="shorter timing windows")
    args = ap.parse_args(argv)
    t = 0.3 if args.quick else 1.5
    rows = []
    for N in (1, 64, 1024, 8192):
        c, c_call = cmd_rate(N, t)
        b, _ = cartpole_rate(N, t)
        rows.append((N, c, b, c / b, c_call * 1e6))
    print("| N | CMD RK4 steps/s | CartPole-v1 steps/s | ratio | CMD us per call |")
    print("|---:|---:|---:|---:|---:|")
    for N, c, b, r, us in rows:
        print(f"| {N} | {c:,.0f} | {b:,.0f} | {r:.2f}x | {us:.1f} |")
    print("\nN = 1: one state (compiled single-state path, with the Python wrapper) vs one CartPole-v1 env;"
          " target at N = 1024: >= 0.25x.")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
