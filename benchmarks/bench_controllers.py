#!/usr/bin/env python
"""Benchmark: time of one baseline controller step (PFL + Newton solve + laws + allocation).

Each controller first runs its paper scenario on the analytic model (Fig 5 body velocity,
Fig 7 inertial velocity, Fig 11 position, and LQR at (0.5, 0.5, 1)) to record a realistic
state trajectory; a fresh controller is then stepped over the recorded states and every
``control()`` call is timed with ``perf_counter``. The named baseline, timed in the same
process, is one RK4 step of the scalar analytic model (``cmd_env.model.rk4_step`` on one
state) -- the plant's cost per control period. Target (issue): median <= 50 us in Python.

Usage: python benchmarks/bench_controllers.py [--quick]
"""

from __future__ import annotations

import argparse
import math
import time

import numpy as np


def _time_calls(fn, args_list, reps=1):
    ts = []
    for _ in range(reps):
        for a in args_list:
            t0 = time.perf_counter()
            fn(a)
            ts.append(time.perf_counter() - t0)
    ts = np.array(ts) * 1e6
    return float(np.median(ts)), float(np.percentile(ts, 99))


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--quick", action="store_true", help="shorter trajectories")
    args = ap.parse_args(argv)
    t_end = 1.0 if args.quick else 4.0

    from baselines.backstepping import BodyVelocityController, InertialVelocityController, PositionController
    from baselines.config import BodyVelocityGains, InertialVelocityGains, PositionGains
    from baselines.lqr import LQRController
    from baselines.simulate import simulate
    from cmd_env.model import CMDParams, rk4_step

    par = CMDParams.paper()
    cases = {
        "body velocity (Fig 5)": (
            lambda: BodyVelocityController(par, BodyVelocityGains(theta_bar_p=0.6, w_bar_1=2, w_bar_2=4)),
            (1.0, 1.0, 4.0)),
        "inertial velocity (Fig 7)": (
            lambda: InertialVelocityController(par, InertialVelocityGains(theta_bar_p=0.4, v_bar_xf=2, w_bar_2=4)),
            (1.0, 1.0, 6.0)),
        "position (Fig 11)": (
            lambda: PositionController(par, PositionGains(v_bar=1.0),
                                       InertialVelocityGains(theta_bar_p=0.6, v_bar_xf=3, w_bar_2=15)),
            (2.0, 2.0, 2 * math.pi)),
        "LQR": (lambda: LQRController(par), (0.5, 0.5, 1.0)),
    }
    # baseline: one scalar RK4 plant step
    p0, v0, tau0 = np.array([0.0, 0.0, 0.0, 0.05]), np.zeros(4), np.full(4, 0.01)
    n_base = 2000 if args.quick else 10000
    base_med, base_p99 = _time_calls(lambda a: rk4_step(p0, v0, tau0, par, 1e-3), range(n_base))
    rows = []
    for name, (make, ref) in cases.items():
        c = make()
        r = simulate(c, par, ref, t_end)
        states = [np.concatenate([r["p"][i], r["v"][i]]) for i in range(len(r["t"]) - 1)]
        c2 = make()
        c2.reset(states[0])
        med, p99 = _time_calls(lambda x: c2.control(x, ref), states)
        rows.append((name, med, p99, med / base_med))
    print(f"Controller step time over {t_end:g} s of each scenario ({int(t_end * 1000)} steps), paper preset")
    print()
    print("| controller | median [us] | p99 [us] | median / plant RK4 step |")
    print("|---|---:|---:|---:|")
    for name, med, p99, ratio in rows:
        print(f"| {name} | {med:.1f} | {p99:.1f} | {ratio:.2f} |")
    print(f"| baseline: one scalar RK4 step of the model | {base_med:.1f} | {base_p99:.1f} | 1.00 |")
    print()
    worst = max(r[1] for r in rows[:3])
    print(f"target: median <= 50 us per backstepping step -> {'met' if worst <= 50 else 'NOT met'} "
          f"(worst median {worst:.1f} us)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
