"""Solve time per control step of the nonlinear MPC, against the backstepping controller.

    python benchmarks/bench_mpc.py [--seconds 2] [--horizon N ...] [--tasks body_velocity ...]
                                   [--set KEY=VALUE ...]   (MPC config overrides, e.g. solver.max_iter=10)

For each task (paper-figure reference, from rest, the analytic model as plant) the MPC runs
closed loop for ``--seconds`` simulated seconds; every ``control()`` call is timed (wall clock
``perf_counter`` and this process's CPU time ``process_time``: on a shared machine the wall
clock includes waiting for a core, the CPU time does not). The baseline row is the backstepping
body-velocity controller's ``control()`` on the Fig 5 scenario, in the same process. The
table gives median and p99 per step [ms], the ratio of CPU medians to the baseline's, the
IPOPT iterations per step, and whether the p99 fits the control period (real time), by wall
clock and by CPU time (the solver is single-threaded, so on an idle machine the two agree).
Timings are machine-dependent: they are printed (``--out FILE`` also writes the table,
atomically), never checked in.
"""

from __future__ import annotations

import argparse
import os
import sys
import time

import numpy as np

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), ".."))

REFS = {"body_velocity": (1.0, 1.0, 4.0), "inertial_velocity": (1.0, 1.0, 6.0),
        "position": (2.0, 2.0, 2 * np.pi), "balance": (0.0, 0.0, 0.0)}


def _timed_run(ctrl, params, ref, seconds, substeps):
    from cmd_env.model import rk4_step

    n = int(round(seconds / ctrl.dt))
    x = np.zeros(8)
    if ctrl.__class__.__name__ == "MPCController" and ref == (0.0, 0.0, 0.0):
        x[3] = 0.1  # balance: start leaning
    ctrl.reset(x)
    wall, cpu, iters = np.empty(n), np.empty(n), []
    for i in range(n):
        w0, c0 = time.perf_counter(), time.process_time()
        tau = ctrl.control(x, ref, i * ctrl.dt)
        wall[i], cpu[i] = time.perf_counter() - w0, time.process_time() - c0
        iters.append(getattr(ctrl, "last", {}).get("iterations", 0))
        p, v = rk4_step(x[:4], x[4:], np.asarray(tau, dtype=float), params, ctrl.dt, substeps)
        x = np.concatenate([p, v])
    return wall * 1e3, cpu * 1e3, float(np.mean(iters))


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--seconds", type=float, default=2.0, help="simulated seconds per task")
    ap.add_argument("--horizon", type=int, nargs="+", default=None, help="horizons (default: the YAML's)")
    ap.add_argument("--tasks", nargs="+", default=["body_velocity", "inertial_velocity", "position", "balance"])
    ap.add_argument("--set", nargs="+", default=None, metavar="KEY=VALUE",
                    help="overrides of configs/baselines/mpc.yaml (dotted keys), for the MPC rows")
    ap.add_argument("--out", default=None, help="also write the table to this file (atomically)")
    a = ap.parse_args(argv)

    from baselines.config import load_gains
    from baselines.backstepping import BodyVelocityController
    from baselines.mpc import MPCController, load_config
    from cmd_env.model import CMDParams

    params = CMDParams.paper()
    cfg0 = load_config(a.set)
    horizons = a.horizon or [cfg0.horizon]
    bs = BodyVelocityController(params, load_gains("body_velocity", {"theta_bar_p": 0.6, "w_bar_1": 2.0,
                                                                       "w_bar_2": 4.0}), REFS["body_velocity"])
    print(f"baseline: backstepping body velocity, {a.seconds:g} s at dt = {bs.dt:g} s ...", flush=True)
    bw, bc, _ = _timed_run(bs, params, REFS["body_velocity"], a.seconds, 1)
    base = float(np.median(bc))
    rows = [("backstepping (baseline)", "body_velocity", "-", bs.dt, bw, bc, float("nan"))]
    for N in horizons:
        cfg = cfg0.replace(horizon=N)
        for task in a.tasks:
            print(f"mpc {task}, N = {N}: build ...", flush=True)
            c = MPCController(params, task, cfg, REFS[task])
            print(f"mpc {task}, N = {N}: {a.seconds:g} s at dt = {c.dt:g} s ...", flush=True)
            w, cp, it = _timed_run(c, params, REFS[task], a.seconds, 20)
            rows.append((f"mpc {cfg.solver.name}", task, N, c.dt, w, cp, it))
    lines = [
        f"MPC solve time per control step (analytic model, paper preset, {a.seconds:g} s per task from rest; "
        f"load average {os.getloadavg()[0]:.1f} on {os.cpu_count()} cores)"
        + (f"; overrides {' '.join(a.set)}" if a.set else ""),
        "",
        "| controller | task | N | dt [ms] | wall median [ms] | wall p99 [ms] | CPU median [ms] | CPU p99 [ms] "
        "| CPU median / baseline | iterations/step | wall p99 <= dt | CPU p99 <= dt |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for name, task, N, dt, w, cp, it in rows:
        md, p99, cmd, cp99 = np.median(w), np.percentile(w, 99), np.median(cp), np.percentile(cp, 99)
        lines.append(
            f"| {name} | {task} | {N} | {dt * 1e3:g} | {md:.3f} | {p99:.3f} | {cmd:.3f} | {cp99:.3f} | "
            f"{cmd / base:.0f}x | {'-' if it != it else f'{it:.1f}'} | {'yes' if p99 <= dt * 1e3 else 'no'} | "
            f"{'yes' if cp99 <= dt * 1e3 else 'no'} |"
        )
    text = "\n".join(lines)
    print("\n" + text)
    if a.out:
        os.makedirs(os.path.dirname(a.out) or ".", exist_ok=True)
        tmp = a.out + ".tmp"
        with open(tmp, "w") as f:
            f.write(text + "\n")
        os.replace(tmp, a.out)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
