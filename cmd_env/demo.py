"""``cmd-bench demo``: balance the robot from a small tilt with an LQR on the linearised model.

What it does (all through the model API -- no dynamics are typed here):

1. build the parameters (``CMDParams.paper()`` by default) and print the key ones;
2. ``A, B = linearize(params)`` about the upright equilibrium (state ``x = [p, v]``, input ``u``)
   and ``K, P, _ = control.lqr(A, B, Q, R)``;
3. integrate the full nonlinear model with ``rk4_step`` at 1 kHz for 5 s from ``theta_p = 0.05``
   rad, with ``u = -K x`` and wheel torques ``tau = Lambda^+ u`` held over each step;
4. print theta_p and the velocities at t = 0, 1, ..., 5 s, compare the realised LQR cost with
   the cost ``x0' P x0`` that the Riccati solution predicts for the linearised model, and write
   the same report to ``results/demo.md`` (atomically: temp file, then ``os.replace``).

The report is deterministic (``cmd_env.reports.formatting``: fixed significant digits, round-off
of exact zeros printed as 0, no commit id or timing); the commit and the wall time of the run go
to the untracked ``results/timings/demo.txt``.

Torques are NOT clipped; the report states the peak ``|tau_i|`` against ``tau_max``.
"""

from __future__ import annotations

import argparse
import math
import sys
import time
from pathlib import Path

import numpy as np

from cmd_env.provenance import write_atomic
from cmd_env.cli import ArgumentParser
from cmd_env.reports.formatting import sci, sig, write_side_file

#: LQR weights (Bryson's rule): 1 / (acceptable excursion)^2 per state and input.
#: state x = [x, y, phi, theta_p, v_x, v_y, phi_dot, theta_p_dot]; input u = [F_x, F_y, T_z].
Q_DIAG = (
    1 / 0.1**2,
    1 / 0.1**2,
    1 / 0.1**2,
    1 / 0.05**2,
    1 / 0.5**2,
    1 / 0.5**2,
    1 / 1.0**2,
    1 / 1.0**2,
)
R_DIAG = (1 / 5.0**2, 1 / 5.0**2, 1 / 0.5**2)
MAX_STEPS = 1_000_000


def _positive_float(text: str) -> float:
    try:
        val = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a number") from None
    if not (math.isfinite(val) and val > 0):
        raise argparse.ArgumentTypeError(f"{text!r}: allowed finite and > 0")
    return val


def _tilt(text: str) -> float:
    try:
        val = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a number") from None
    if not (math.isfinite(val) and abs(val) < 0.5):
        raise argparse.ArgumentTypeError(
            f"{text!r}: allowed |tilt| < 0.5 rad (the LQR is designed on the linearisation)"
        )
    return val


def build_parser() -> argparse.ArgumentParser:
    parser = ArgumentParser(
        prog="cmd-bench balance-demo",
        description="LQR balancing rollout of the CMD on the nonlinear model (RK4).",
    )
    parser.add_argument("--preset", default="paper", help="parameter preset (paper, prototype)")
    parser.add_argument("--tilt", type=_tilt, default=0.05, help="initial theta_p [rad]")
    parser.add_argument("--duration", type=_positive_float, default=5.0, help="seconds")
    parser.add_argument("--dt", type=_positive_float, default=1e-3, help="control period [s]")
    parser.add_argument(
        "--out",
        default=None,
        help="report path (default: <repo>/results/demo.md); '-' writes no file",
    )
    return parser


def lqr_gain(params):
    """(K, P, A, B, Q, R): LQR on ``linearize(params)`` via python-control."""
    from cmd_env.errors import MissingDependencyError
    from cmd_env.model import linearize

    try:
        import control
    except ImportError:  # pragma: no cover - control is a declared dependency
        raise MissingDependencyError("control", purpose="the LQR demo") from None
    A, B = linearize(params)
    A = np.asarray(A, dtype=float)
    B = np.asarray(B, dtype=float)
    Q = np.diag(Q_DIAG)
    R = np.diag(R_DIAG)
    K, P, _ = control.lqr(A, B, Q, R)
    return np.asarray(K), np.asarray(P), A, B, Q, R


def rollout(params, K, tilt: float = 0.05, duration: float = 5.0, dt: float = 1e-3):
    """Closed-loop rollout; returns dict of arrays t (N+1,), x (N+1, 8), u (N+1, 3), tau."""
    from cmd_env.model import rk4_step

    n_steps = int(round(duration / dt))
    p = np.array([0.0, 0.0, 0.0, tilt])
    v = np.zeros(4)
    xs = np.empty((n_steps + 1, 8))
    us = np.empty((n_steps + 1, 3))
    taus = np.empty((n_steps + 1, params.n_w))
    Lp = params.Lambda_pinv
    for k in range(n_steps + 1):
        x = np.concatenate([p, v])
        u = -K @ x
        tau = Lp @ u
        xs[k], us[k], taus[k] = x, u, tau
        if k == n_steps:
            break
        p, v = rk4_step(p, v, tau, params, dt)
        if not (np.all(np.isfinite(p)) and np.all(np.isfinite(v))):
            from cmd_env.errors import ConvergenceError

            raise ConvergenceError(f"demo rollout diverged (non-finite state) at t = {k*dt:g} s")
    return {"t": np.arange(n_steps + 1) * dt, "x": xs, "u": us, "tau": taus}


def realised_cost(traj, Q, R) -> float:
    """Trapezoidal integral of x'Qx + u'Ru along the rollout."""
    x, u, t = traj["x"], traj["u"], traj["t"]
    stage = np.einsum("ni,ij,nj->n", x, Q, x) + np.einsum("ni,ij,nj->n", u, R, u)
    return float(np.sum(0.5 * (stage[1:] + stage[:-1]) * np.diff(t)))


def simulate(params, tilt: float = 0.05, duration: float = 5.0, dt: float = 1e-3) -> dict:
    """LQR design + closed-loop rollout + cost bookkeeping, as a dict (used by the tests).

    Keys: K, P, A, B, Q, R, traj, j_pred (``x0' P x0``), j_real (realised cost over
    [0, duration]) and j_tail (``x_T' P x_T``, the linear cost-to-go left at the end).
    """
    K, P, A, B, Q, R = lqr_gain(params)
    traj = rollout(params, K, tilt=tilt, duration=duration, dt=dt)
    x0, xT = traj["x"][0], traj["x"][-1]
    return {
        "K": K, "P": P, "A": A, "B": B, "Q": Q, "R": R, "traj": traj,
        "j_pred": float(x0 @ P @ x0),
        "j_real": realised_cost(traj, Q, R),
        "j_tail": float(xT @ P @ xT),
    }


def _fmt(x: float) -> str:
    return sci(x, 3)


def report(params, sim: dict, tilt: float, duration: float, dt: float) -> str:
    """The markdown report (also printed)."""
    K, A, B, Q, R, traj = sim["K"], sim["A"], sim["B"], sim["Q"], sim["R"], sim["traj"]
    t, x, tau = traj["t"], traj["x"], traj["tau"]
    j_pred, j_real, j_tail = sim["j_pred"], sim["j_real"], sim["j_tail"]
    eig_ol = np.linalg.eigvals(A)
    eig_cl = np.linalg.eigvals(A - B @ K)
    lines = []
    lines.append("# cmd-bench demo: LQR balancing on the nonlinear model")
    lines.append("")
    lines.append(
        f"Preset `{params.name}`, initial tilt theta_p = {tilt:g} rad, {duration:g} s at "
        f"{1 / dt:g} Hz (RK4, torque held over each step)."
    )
    lines.append("Regenerate with `cmd-bench demo` (or `make demo`).")
    lines.append("")
    lines.append("## Parameters")
    lines.append("")
    lines.append("| parameter | value |")
    lines.append("| --- | --- |")
    rows = [
        ("n_w", f"{params.n_w}"),
        ("m_p [kg]", f"{params.m_p:.4g}"),
        ("m_w [kg]", f"{params.m_w:.4g}"),
        ("h [m]", f"{params.h:.4g}"),
        ("I_p (pitch, roll, yaw) [kg m^2]", ", ".join(f"{v:.4g}" for v in params.I_p)),
        ("I_wx, I_wyz [kg m^2]", f"{params.I_wx:.3g}, {params.I_wyz:.3g}"),
        ("r_w, r_r [m]", f"{params.r_w:.4g}, {params.r_r:.4g}"),
        ("l [m]", ", ".join(f"{v:+.3f}" for v in params.l)),
        ("alpha [deg]", ", ".join(f"{math.degrees(a):+.0f}" for a in params.alpha)),
        (
            "k_vw, k_vr, k_rw [N m s/rad]",
            f"{params.k_vw:.3g}, {params.k_vr:.3g}, {params.k_rw:.3g}",
        ),
        ("g [m/s^2]", f"{params.g:.4g}"),
        ("tau_max [N m]", f"{params.tau_max:.3g}"),
    ]
    lines += [f"| {a} | {b} |" for a, b in rows]
    lines.append("")
    lines.append("## Linearisation and LQR")
    lines.append("")
    unstable = sorted(e.real for e in eig_ol if e.real > 1e-9)
    lines.append(
        "Open-loop eigenvalues with positive real part: "
        + (", ".join(sig(e, 4) for e in unstable) if unstable else "none")
        + " [1/s]."
    )
    lines.append(
        f"Closed-loop eigenvalues: max real part {sig(max(e.real for e in eig_cl), 4)} [1/s]."
    )
    lines.append(
        "Q = diag(" + ", ".join(f"{q:g}" for q in Q_DIAG) + "), R = diag("
        + ", ".join(f"{r:g}" for r in R_DIAG) + ") (Bryson's rule)."
    )
    lines.append("")
    lines.append("## Rollout")
    lines.append("")
    lines.append(
        "| t [s] | theta_p [rad] | v_x [m/s] | v_y [m/s] | phi_dot [rad/s] "
        "| theta_p_dot [rad/s] |"
    )
    lines.append("| ---: | ---: | ---: | ---: | ---: | ---: |")
    # one row per whole second, plus the final time if it is not a whole second
    rows_at = sorted({min(int(round(sec / dt)), len(t) - 1) for sec in range(int(duration) + 1)})
    if rows_at[-1] != len(t) - 1:
        rows_at.append(len(t) - 1)
    for k in rows_at:
        xk = x[k]
        lines.append(
            f"| {t[k]:g} | {_fmt(xk[3])} | {_fmt(xk[4])} | {_fmt(xk[5])} | {_fmt(xk[6])} | "
            f"{_fmt(xk[7])} |"
        )
    lines.append("")
    peak = float(np.max(np.abs(tau)))
    within = "within" if peak <= params.tau_max else "EXCEEDS"
    lines.append(
        f"Peak wheel torque max|tau_i| = {peak:.4f} N m ({within} tau_max = {params.tau_max:g}"
        " N m; torques are not clipped)."
    )
    rel = (j_real + j_tail - j_pred) / j_pred
    lines.append(
        f"LQR cost check: realised cost on the nonlinear model over [0, {duration:g}] s "
        f"{sig(j_real, 6)}, plus the linear cost-to-go x_T' P x_T = {sig(j_tail, 3)} left at the "
        f"end, against x0' P x0 = {sig(j_pred, 6)} predicted by the Riccati solution for the "
        f"linearisation: relative difference {rel:+.2%} (nonlinearity and the 1/dt = "
        f"{1 / dt:g} Hz zero-order hold)."
    )
    lines.append("")
    return "\n".join(lines)


def main(argv=None) -> int:
    parser = build_parser()
    ns = parser.parse_args(argv)
    n_steps = round(ns.duration / ns.dt)
    if not 1 <= n_steps <= MAX_STEPS:
        parser.error(
            f"--duration / --dt = {n_steps} steps: allowed 1 to {MAX_STEPS} (a pure-Python "
            "rollout; use cmd_env.model.rollout for long runs)"
        )
    from cmd_env import results_dir
    from cmd_env.model import CMDParams

    t0 = time.perf_counter()
    params = CMDParams.preset(ns.preset)
    sim = simulate(params, tilt=ns.tilt, duration=ns.duration, dt=ns.dt)
    text = report(params, sim, ns.tilt, ns.duration, ns.dt)
    print(text)
    wall = time.perf_counter() - t0
    if ns.out != "-":
        out = results_dir() / "demo.md" if ns.out is None else Path(ns.out)
        write_atomic(out, text)  # ends with a newline
        print(f"wrote {out}")
        if ns.out is None:  # the checked-in report: its provenance goes to an untracked file
            side = write_side_file("demo", [f"wall time: {wall:.2f} s", f"argv: {argv}"])
            print(f"wrote {side} (commit and timing; untracked)")
    print(f"demo finished in {wall:.1f} s")
    return 0


if __name__ == "__main__":
    sys.exit(main())
