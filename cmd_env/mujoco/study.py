"""Contact-settings study, roller-count ripple study and XML dump of the MuJoCo roller model.

``python -m cmd_env.mujoco.study [--quick] [--out results/mujoco]`` writes

* ``settings_study.md``: for each variant of :class:`MujocoOptions` (one field changed from the
  defaults): kinematics error vs eq (8) (worst of the five motions, 12 and 8 rollers), steady-lean
  error vs ``f_vy_ss`` (worst of four cases), open-loop disagreement after 0.1 s, axle-height
  ripple while driving, and the ``mj_step`` cost;
* ``roller_ripple.md``: roller-transition disturbance (contact yaw torque and yaw-rate line at the
  roller-passing frequency, axle-height ripple) against the roller count;
* ``agreement.md``: the per-case agreement figures of the default model;
* ``cmd_paper_12r.xml`` (and ``cmd_prototype_12r.xml``): ``to_xml()`` of the built models.

Every number is measured by running the real MuJoCo model; nothing is typed in.
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import numpy as np

import mujoco

from cmd_env.model.params import CMDParams
from cmd_env.mujoco.builder import MujocoOptions
from cmd_env.mujoco.checks import (
    KINEMATIC_CASES,
    open_loop_segments,
    roller_ripple,
    run_wheel_rates,
    steady_lean,
    strafing_drag,
)
from cmd_env.mujoco.sim import MujocoCMD

LEAN_CASES = {
    "accelerate v_y +0.5 m/s^2": dict(a_y=0.5),
    "accelerate v_y -1.0 m/s^2": dict(a_y=-1.0),
    "turn v_x=0.3, phi_dot=1.5": dict(v_x=0.3, phi_dot=1.5),
    "turn v_x=-0.5, phi_dot=2.0": dict(v_x=-0.5, phi_dot=2.0),
}

VARIANTS = [
    ("defaults", {}),
    ("cone=pyramidal", dict(cone="pyramidal")),
    ("impratio=1", dict(impratio=1.0)),
    ("impratio=100", dict(impratio=100.0)),
    ("solref timeconst=0.008", dict(solref_timeconst=0.008)),
    ("solref timeconst=0.02 (MuJoCo default)", dict(solref_timeconst=0.02)),
    ("solimp=(0.9,0.95,0.001) (MuJoCo default)", dict(solimp=(0.9, 0.95, 0.001, 0.5, 2.0))),
    ("solimp=(0.99,0.999,0.001) (stiff)", dict(solimp=(0.99, 0.999, 0.001, 0.5, 2.0))),
    ("solimp=(0.5,0.9,0.001) (soft)", dict(solimp=(0.5, 0.9, 0.001, 0.5, 2.0))),
    ("noslip_iterations=10", dict(noslip_iterations=10)),
    ("timestep=0.0005 (timeconst 1 ms)", dict(timestep=0.0005)),
    ("timestep=0.001 (timeconst 2 ms)", dict(timestep=0.001)),
    ("timestep=0.001, timeconst 4 ms", dict(timestep=0.001, solref_timeconst=0.004)),
    ("timestep=0.004 (timeconst 8 ms)", dict(timestep=0.004)),
    ("integrator=implicitfast", dict(integrator="implicitfast")),
    ("integrator=rk4", dict(integrator="rk4")),
    ("roller_shape=sphere", dict(roller_shape="sphere")),
    ("roller_semi_axis=0.015 (shorter barrels)", dict(roller_semi_axis=0.015)),
    ("rolling_friction=damping", dict(rolling_friction="damping")),
]


def _relative_speed(params, n, opts, steps=600, rounds=7) -> tuple[float, float]:
    """(mj_step rate of ``opts`` / rate of the defaults, us/step of ``opts``), interleaved.

    The machine is shared, so absolute times drift; the ratio of blocks timed back to back
    (median over ``rounds``) is what the table reports.
    """
    sims = [MujocoCMD(params, n_rollers=n), MujocoCMD(params, n_rollers=n, **opts)]
    for s in sims:
        for _ in range(100):
            mujoco.mj_step(s.model, s.data)
    t = np.zeros((rounds, 2))
    for r in range(rounds):
        for k, s in enumerate(sims):
            m, d = s.model, s.data
            t0 = time.perf_counter()
            for _ in range(steps):
                mujoco.mj_step(m, d)
            t[r, k] = (time.perf_counter() - t0) / steps
    return float(np.median(t[:, 0] / t[:, 1])), float(np.median(t[:, 1]) * 1e6)


def evaluate(params, opts: dict, quick=False) -> dict:
    out: dict = {}
    probe = MujocoCMD(params, 12, **opts)
    probe.set_state(np.zeros(4), np.array([0.2, 0.2, 0.5, 0.0]))
    for _ in range(200):
        probe.step(np.full(params.n_w, 0.02))
    nbad = probe.data.warning[mujoco.mjtWarning.mjWARN_BADQACC].number
    if nbad or not np.all(np.isfinite(probe.data.qvel)):
        return {"ok": False, "error": "unstable: MuJoCo reset the state after NaN/huge qacc "
                f"({nbad} times in 0.4 s from a gentle start)"}
    try:
        kin12 = {c: run_wheel_rates(MujocoCMD(params, 12, **opts), v) for c, v in KINEMATIC_CASES.items()}
        kin8 = {c: run_wheel_rates(MujocoCMD(params, 8, **opts), v) for c, v in KINEMATIC_CASES.items()}
        out["kin12"] = max(r.rel_error for r in kin12.values())
        out["kin12_vx"] = kin12["v_x"].rel_error
        out["kin8"] = max(r.rel_error for r in kin8.values())
        out["ripple12"] = kin12["v_y"].axle_ripple
        out["yaw_drift_vx"] = abs(kin12["v_x"].measured[2])
        cases = list(LEAN_CASES.items())[: 2 if quick else 4]
        lean = [steady_lean(MujocoCMD(params, 12, **opts), c, t_end=3.0, t_window=1.0, **kw)
                for c, kw in cases]
        out["lean"] = max(r.rel_error for r in lean)
        ol = open_loop_segments(MujocoCMD(params, 12, **opts), n_segments=4 if quick else 8,
                                t_seg=0.1, tau_scale=0.1)
        d = np.max([r["max_abs_diff"] for r in ol], axis=0)
        out["ol_v"] = float(max(d[4], d[5]))
        out["ol_w"] = float(max(d[6], d[7]))
        out["speed"], out["us"] = _relative_speed(params, 12, opts)
        dt = MujocoOptions.from_kwargs(**opts).timestep
        out["simspeed"] = out["speed"] * dt / MujocoOptions().timestep
        out["ok"] = True
    except Exception as exc:  # noqa: BLE001 - a variant that blows up is a study result
        out["ok"] = False
        out["error"] = f"{type(exc).__name__}: {exc}"[:120]
    return out


def _pct(x):
    return f"{100 * x:.2f} %"


def settings_table(params, quick=False) -> str:
    lines = [
        "| variant (one change from the defaults) | kinematics worst, 12 rollers | v_x case | "
        "kinematics worst, 8 rollers | yaw drift strafing [rad/s] | lean vs f_vy_ss worst | "
        "open loop 0.1 s: max dv [m/s] | max d(phi_dot, theta_dot) [rad/s] | "
        "axle ripple driving [um] | mj_step rate vs defaults | sim-time rate vs defaults |",
        "|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for name, opts in VARIANTS:
        r = evaluate(params, opts, quick)
        if not r["ok"]:
            lines.append(f"| {name} | failed: {r['error']} |" + " |" * 10)
            continue
        lines.append(
            f"| {name} | {_pct(r['kin12'])} | {_pct(r['kin12_vx'])} | {_pct(r['kin8'])} | "
            f"{r['yaw_drift_vx']:.4f} | {_pct(r['lean'])} | {r['ol_v']:.4f} | {r['ol_w']:.4f} | "
            f"{r['ripple12'] * 1e6:.1f} | {r['speed']:.2f}x | {r['simspeed']:.2f}x |"
        )
        print(lines[-1], flush=True)
    return "\n".join(lines)


def ripple_table(params, counts=(6, 8, 10, 12, 16, 20, 30)) -> str:
    lines = [
        "| rollers | shape | mean wheel rate [rad/s] | roller-passing f [Hz] | "
        "yaw-torque line at f [mN m] | yaw-torque rms [mN m] | yaw-torque peak-to-peak [mN m] | "
        "phi_dot line at f [mrad/s] | dominant phi_dot line [Hz] | axle ripple measured [um] | "
        "axle ripple of the geometry [um] | pitch jitter rms [mrad] | contacts per wheel |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    runs = [(n, "ellipsoid") for n in counts] + [(12, "sphere")]
    for n, shape in runs:
        r = roller_ripple(params, n, v_x=0.2, v_y=0.0, shape=shape)
        lines.append(
            f"| {n} | {shape} | {r.wheel_rate:.2f} | {r.f_expected:.1f} | "
            f"{r.amp_yaw_torque_at_roll * 1e3:.2f} | {r.rms_yaw_torque * 1e3:.2f} | "
            f"{r.ptp_yaw_torque * 1e3:.1f} | {r.amp_phi_dot_at_roll * 1e3:.2f} | {r.f_phi_dot:.1f} | "
            f"{r.axle_ptp * 1e6:.1f} | {r.axle_design_ptp * 1e6:.1f} | {r.rms_theta * 1e3:.2f} | "
            f"{r.contacts_per_wheel:.2f} |"
        )
        print(lines[-1], flush=True)
    return "\n".join(lines)


def agreement_report(params) -> str:
    lines = ["### Kinematics (12 rollers, held upright, wheels servoed to eq (8))", "",
             "| motion | command (v_x, v_y, phi_dot) | measured | error (W-norm) | slip-only error "
             "(vs eq (8) of measured wheel rates) | axle ripple [um] |", "|---|---|---|---|---|---|"]
    for c, v in KINEMATIC_CASES.items():
        r = run_wheel_rates(MujocoCMD(params, 12), v)
        lines.append(f"| {c} | {tuple(round(float(x), 3) for x in r.command)} | "
                     f"{tuple(round(float(x), 4) for x in r.measured)} | {_pct(r.rel_error)} | "
                     f"{_pct(r.fk_error)} | {r.axle_ripple * 1e6:.1f} |")
    lines += ["", "### Steady lean vs f_vy_ss (12 rollers, velocity LQR + model feedforward)", "",
              "| case | theta_p MuJoCo [rad] | theta_p from f_vy_ss [rad] | error | measured "
              "(a_y, v_x, v_y, phi_dot) |", "|---|---|---|---|---|"]
    for c, kw in LEAN_CASES.items():
        r = steady_lean(MujocoCMD(params, 12), c, t_end=3.0, t_window=1.0, **kw)
        lines.append(f"| {c} | {r.theta_mujoco:.4f} | {r.theta_f_vy_ss:.4f} | {_pct(r.rel_error)} | "
                     f"({r.a_y:.3f}, {r.v_x:.3f}, {r.v_y:.3f}, {r.phi_dot:.3f}) |")
    lines += ["", "### Open-loop segments (0.1 s, held torques, 8 sampled states)", "",
              "| max |tau| [N m] | max abs difference x, y [mm] | phi, theta_p [mrad] | "
              "v_x, v_y [m/s] | phi_dot, theta_p_dot [rad/s] |", "|---|---|---|---|---|"]
    for ts in (0.05, 0.1, 0.2, 0.4):
        res = open_loop_segments(MujocoCMD(params, 12), n_segments=8, t_seg=0.1, tau_scale=ts)
        d = np.max([r["max_abs_diff"] for r in res], axis=0)
        lines.append(f"| {ts} | {d[0] * 1e3:.2f}, {d[1] * 1e3:.2f} | {d[2] * 1e3:.2f}, {d[3] * 1e3:.2f} | "
                     f"{d[4]:.4f}, {d[5]:.4f} | {d[6]:.4f}, {d[7]:.4f} |")
    lines += ["", "### Strafing drag (same torques on both backends: velocity LQR + analytic "
              "feedforward for v_x = 0.2 m/s)", "",
              "| rollers | v_x reached, analytic [m/s] | v_x reached, MuJoCo [m/s] | roller damping "
              "power MuJoCo / analytic k_vr term at that speed | contacts per wheel |",
              "|---|---|---|---|---|"]
    for n in (8, 12, 20, 30):
        r = strafing_drag(params, n)
        lines.append(f"| {n} | {r['v_x_analytic']:.3f} | {r['v_x_mujoco']:.3f} | "
                     f"{r['roller_power_mujoco'] / r['roller_power_analytic']:.2f} | "
                     f"{r['contacts_per_wheel']:.2f} |")
    return "\n".join(lines)


def main(argv=None) -> int:
    from cmd_env import results_dir

    ap = argparse.ArgumentParser(prog="python -m cmd_env.mujoco.study")
    ap.add_argument("--out", default=None)
    ap.add_argument("--quick", action="store_true")
    ap.add_argument("--only", choices=["settings", "ripple", "agreement", "xml"], nargs="*")
    args = ap.parse_args(argv)
    out = Path(args.out) if args.out else results_dir() / "mujoco"
    out.mkdir(parents=True, exist_ok=True)
    params = CMDParams.paper()
    only = set(args.only or ["settings", "ripple", "agreement", "xml"])
    header = (f"<!-- generated by `python -m cmd_env.mujoco.study`, MuJoCo {mujoco.__version__}, "
              f"preset=paper, defaults {MujocoOptions()} -->\n\n")
    if "xml" in only:
        for preset in ("paper", "prototype"):
            (out / f"cmd_{preset}_12r.xml").write_text(MujocoCMD(CMDParams.preset(preset), 12).to_xml())
    if "agreement" in only:
        (out / "agreement.md").write_text(header + agreement_report(params) + "\n")
    if "ripple" in only:
        (out / "roller_ripple.md").write_text(header + ripple_table(params) + "\n")
    if "settings" in only:
        (out / "settings_study.md").write_text(header + settings_table(params, args.quick) + "\n")
    print(f"wrote {out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
