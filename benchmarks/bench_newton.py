#!/usr/bin/env python
"""Benchmark: the scalar Newton-Raphson solve theta_p = f_vy,ss^-1(v_y_dot) (paper: "microseconds").

Cases: a cold start (theta0 = 0) at random feasible (v_x, v_y, phi_dot, target), and a warm
start (theta0 = the solution of a neighbouring state, as in a control loop at 1 kHz). The
named baseline, timed in the same process, is one scalar evaluation of f_vy,ss (the cost of a
single Newton iteration's function value without its derivative). Also: the batched solver's
time per element for 10 000 states.

Usage: python benchmarks/bench_newton.py [--quick]
"""

from __future__ import annotations

import argparse
import time

import numpy as np


def _stats(fn, args_list):
    ts = []
    for a in args_list:
        t0 = time.perf_counter()
        fn(*a)
        ts.append(time.perf_counter() - t0)
    ts = np.array(ts) * 1e6
    return float(np.median(ts)), float(np.percentile(ts, 99))


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--quick", action="store_true")
    args = ap.parse_args(argv)
    n = 2000 if args.quick else 20000

    from cmd_env.analysis.steady_state import newton_theta_ss, solve_theta_ss
    from cmd_env.model import CMDParams
    from cmd_env.pfl import scalar_pfl

    par = CMDParams.paper()
    sp = scalar_pfl(par)
    rng = np.random.default_rng(0)
    vx, vy, dp = rng.uniform(-1, 1, n), rng.uniform(-1, 1, n), rng.uniform(-4, 4, n)
    tg = rng.uniform(-1, 1, n)
    bound = np.pi / 2
    cold = [(float(tg[i]), float(vx[i]), float(vy[i]), float(dp[i]), sp, bound, 0.0) for i in range(n)]
    sols = [newton_theta_ss(*a)[0] for a in cold]
    # warm: a neighbouring state (1 ms of a 1 m/s^2, 4 rad/s^2 motion) started from its solution
    warm = [(a[0], a[1] + 1e-3, a[2] + 1e-3, a[3] + 4e-3, sp, bound, sols[i]) for i, a in enumerate(cold)]
    iters_cold = np.mean([newton_theta_ss(*a)[2] for a in cold[:500]])
    iters_warm = np.mean([newton_theta_ss(*a)[2] for a in warm[:500]])
    base = _stats(lambda t, a, b, c: sp.f_ss(0.1, a, b, c), [(0, float(vx[i]), float(vy[i]), float(dp[i])) for i in range(n)])
    c_med, c_p99 = _stats(newton_theta_ss, cold)
    w_med, w_p99 = _stats(newton_theta_ss, warm)
    N = 10000
    t0 = time.perf_counter()
    solve_theta_ss(rng.uniform(-1, 1, N), rng.uniform(-1, 1, N), rng.uniform(-1, 1, N), rng.uniform(-4, 4, N), par)
    batched = (time.perf_counter() - t0) / N * 1e6
    print(f"Scalar Newton solve of f_vy,ss^-1 ({n} random feasible states, paper preset, tol 1e-12)")
    print()
    print("| case | median [us] | p99 [us] | mean iterations | median / one f_vy,ss evaluation |")
    print("|---|---:|---:|---:|---:|")
    print(f"| cold start (theta0 = 0) | {c_med:.1f} | {c_p99:.1f} | {iters_cold:.2f} | {c_med / base[0]:.2f} |")
    print(f"| warm start (1 kHz neighbour) | {w_med:.1f} | {w_p99:.1f} | {iters_warm:.2f} | {w_med / base[0]:.2f} |")
    print(f"| baseline: one scalar f_vy,ss evaluation | {base[0]:.1f} | {base[1]:.1f} | - | 1.00 |")
    print(f"| batched solver, per element (N = {N}) | {batched:.2f} | - | - | {batched / base[0]:.2f} |")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
