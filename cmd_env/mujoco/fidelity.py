"""Agreement of the MuJoCo roller model with the analytic model across the operating envelope.

``cmd-bench mujoco-study`` (or ``python -m cmd_env.mujoco.fidelity``) writes two deterministic
tables under ``results/mujoco/``:

* ``envelope.md`` -- steady motion along each body axis up to the envelope
  (``|v_x|, |v_y| <= 2 m/s``, ``|phi_dot| <= 6 rad/s``): robot held upright, wheels servoed to
  eq (8)'s rates (:func:`cmd_env.mujoco.checks.run_wheel_rates`'s servo, started at the speed);
  measured body velocity vs the command, and the motor power that holds it vs the analytic
  model's dissipation at that velocity (``k_vr sum Omega_i^2 + (k_vw + k_rw) sum theta_dot_i^2``
  from eq (7)/(8): "steady velocity per torque" in power terms), at the default friction and at
  ``mu = 1``; 1 s transients of the same LQR on both backends (velocity steps); lean equilibria
  vs ``f_vy,ss``.
* ``controllers.md`` -- the paper's controllers on their figure scenarios (Figs 5, 7, 11), LQR
  balancing, and seeded random body-velocity references inside ``A_ss``, on both backends
  through :func:`baselines.simulate.simulate` (the same loop): falls and tracking RMS per
  backend and their ratio (the fidelity gap).

Only ``CMDParams.friction="rayleigh"`` exists in MuJoCo (joint damping); the other friction
models raise ``ParameterError`` in the builder, so the study covers that one.
"""

from __future__ import annotations

import argparse
import math
import os
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from cmd_env.errors import ParameterError
from cmd_env.model import CMDParams
from cmd_env.model.kinematics import body_to_inertial, inverse_kinematics, roller_rates
from cmd_env.mujoco.checks import hold_upright
from cmd_env.mujoco.sim import MujocoCMD

#: steady-motion grid: (label, body-velocity direction, speeds)
STEADY_GRID = (
    ("v_x", (1.0, 0.0, 0.0), (0.5, 1.0, 1.5, 2.0, -1.0)),
    ("v_y", (0.0, 1.0, 0.0), (0.5, 1.0, 2.0)),
    ("phi_dot", (0.0, 0.0, 1.0), (2.0, 4.0, 6.0)),
    ("v_x + v_y", (1.0, 1.0, 0.0), (0.7,)),
    ("v_x + phi_dot", (1.0, 0.0, 4.0), (0.5,)),
)
#: tolerances stated in docs/mujoco.md (checked by the tests at a few grid points)
TOL_POWER = 0.10  # |P_mujoco / P_analytic - 1| (steady velocity per torque)
TOL_KIN = 0.03  # |v - v_cmd| / |v_cmd| (weighted)
L_SCALE = 0.105  # m: phi_dot -> speed scale in combined errors (max |l_i| of the paper robot)
#: open-loop yaw rows of the envelope study (cmd_env.mujoco.drag.open_loop_yaw)
YAW_RATES = (2.0, 4.0, 6.0)
YAW_SECONDS = 15.0


def controller_period(own_dt: float, options=None) -> float:
    """The control period [s] a controller of period ``own_dt`` runs at in the study, on both
    backends: ``max(own_dt, timestep)`` where ``options`` sets a MuJoCo ``timestep``
    (``simulate(..., backend="mujoco")`` needs a multiple of it), else ``own_dt``."""
    ts = (options or {}).get("timestep")
    return float(own_dt) if ts is None or not float(ts) > float(own_dt) else float(ts)


def _ms(dt: float) -> str:
    return f"{1e3 * dt:g} ms"


def axial_traction_limit(params: CMDParams, mu: float) -> float:
    """Steady speed along the axle [m/s] above which friction ``mu`` cannot hold eq (5)/(7)'s
    no-slip constraint (the analytic model assumes infinite traction, paper Sec. II-C).

    Closed form for wheels in ``+-alpha`` pairs (the paper's layout), each loaded with
    ``N = (m_p + n_w m_w) g / n_w``: at steady ``v_x`` a massless roller spins at
    ``Omega = v_x / (r_r |sin alpha|)`` (eq (7)) and its bearing drag ``k_vr Omega`` needs a
    contact force ``k_vr Omega / r_r`` across the roller axis; the robot does not accelerate, so
    the friction along the roller axes must cancel the pairs' net axial drag,
    ``k_vr v_x / (r_r^2 |cos alpha|)`` per wheel. Their resultant,
    ``2 k_vr v_x / (r_r^2 |sin 2 alpha|)``, reaches ``mu N`` at
    ``v_x = mu N r_r^2 |sin 2 alpha| / (2 k_vr)`` (1.18 m/s at mu = 1 for the paper's robot).
    """
    a = np.asarray(params.alpha, dtype=float)
    if not (np.allclose(np.abs(a), abs(a[0])) and np.sum(a > 0) == np.sum(a < 0)):
        raise ParameterError("alpha", tuple(params.alpha), "wheels in +-alpha pairs of one |alpha|")
    if not (math.isfinite(mu) and mu > 0):
        raise ParameterError("mu", mu, "a finite friction coefficient > 0")
    n_load = (params.m_p + params.n_w * params.m_w) * params.g / params.n_w
    return float(mu * n_load * params.r_r ** 2 * abs(math.sin(2 * a[0])) / (2 * params.k_vr))


def analytic_dissipation(body_vel, params: CMDParams) -> float:
    """Power [W] the analytic model dissipates at steady body velocity ``(v_x, v_y, phi_dot)``.

    ``k_vr sum Omega_i^2 + (k_vw + k_rw) sum theta_dot_i^2`` with eq (7) and (8) at
    ``theta_p_dot = 0`` (Rayleigh dissipation, ``friction="rayleigh"``).
    """
    v = np.asarray(body_vel, dtype=float)
    om = roller_rates(v, params)
    th = inverse_kinematics(v, params)
    return float(params.k_vr * np.sum(om**2) + (params.k_vw + params.k_rw) * np.sum(th**2))


@dataclass
class SteadyResult:
    command: np.ndarray
    measured: np.ndarray
    kin_error: float  # |(meas - cmd) W| / |cmd W|, W = (1, 1, L)
    power_mujoco: float  # mean motor power holding the motion [W]
    power_analytic: float
    contact_fraction: float  # share of (wheel, step) with a floor contact
    normal_force_min: float  # smallest wheel normal force seen [N]

    @property
    def power_ratio(self) -> float:
        return self.power_mujoco / self.power_analytic if self.power_analytic > 0 else float("nan")


def steady_motion(params: CMDParams, body_vel, t_end: float = 0.8, t_skip: float = 0.3,
                  **options) -> SteadyResult:
    """Hold ``body_vel`` (wheels PI-servoed to eq (8), pendulum held upright); measure it."""
    sim = MujocoCMD(params, **options)
    cmd = np.asarray(body_vel, dtype=float)
    wf = inverse_kinematics(cmd, params)
    sim.set_state(np.zeros(4), np.r_[cmd, 0.0])
    kp, ki, dt = 0.05, 50.0, sim.dt
    integ = np.zeros(params.n_w)
    vs, pw, cf, nmin = [], [], [], np.inf
    for k in range(int(round(t_end / dt))):
        err = wf - sim.sensors.wheel_rates_absolute()
        integ += err * dt
        hold_upright(sim)
        sim.step(np.clip(kp * err + ki * kp * integ, -params.tau_max, params.tau_max))
        if k * dt >= t_skip:
            vs.append(sim.get_state()[1][:3])
            pw.append(float(sim.applied_torque() @ sim.sensors.wheel_rates_absolute()))
            fn = sim.wheel_normal_forces()
            cf.append(np.mean(fn > 0))
            nmin = min(nmin, float(fn.min()))
    meas = np.mean(vs, axis=0)
    W = np.array([1.0, 1.0, L_SCALE])
    return SteadyResult(cmd, meas, float(np.linalg.norm((meas - cmd) * W) / np.linalg.norm(cmd * W)),
                        float(np.mean(pw)), analytic_dissipation(cmd, params), float(np.mean(cf)), nmin)


def lqr_transient(params: CMDParams, reference, t_end: float = 1.0, **options) -> dict:
    """1 s response of the LQR baseline to a velocity-reference step, on both backends (at
    :func:`controller_period`: the LQR's 1 ms, or a larger MuJoCo ``timestep`` in ``options``)."""
    from baselines.config import LQRGains
    from baselines.lqr import LQRController
    from baselines.simulate import simulate

    own = LQRGains().dt
    dt = controller_period(own, options)
    gains = None if dt == own else LQRGains().replace(dt=dt)
    out = {}
    for be in ("analytic", "mujoco"):
        c = LQRController(params, gains, reference=tuple(reference))
        out[be] = simulate(c, params, tuple(reference), t_end, backend=be, mujoco=dict(options))
    a, m = out["analytic"], out["mujoco"]
    n = min(len(a["t"]), len(m["t"]))
    dv = np.abs(m["v"][:n] - a["v"][:n])
    return dict(reference=tuple(reference), dt=c.dt, fell=m["fell"], dv_max=dv.max(axis=0),
                dtheta_max=float(np.max(np.abs(m["p"][:n, 3] - a["p"][:n, 3]))),
                v_end_analytic=a["v"][n - 1], v_end_mujoco=m["v"][n - 1])


def envelope_report(params: CMDParams, quick: bool = False, progress=print, options=None) -> str:
    """``options``: :class:`MujocoOptions` fields overriding the defaults in every MuJoCo run."""
    opts = dict(options or {})
    from cmd_env.mujoco.checks import steady_lean

    lines = [f"# MuJoCo vs analytic model across the envelope (paper preset, {opts.get('n_rollers', 12)} rollers)", "",
             "Steady motion: pendulum held upright, wheels servoed to eq (8); `kin` = |v - v_cmd| "
             "(phi_dot scaled by 0.105 m) / |v_cmd|; `P ratio` = motor power holding the motion / "
             "analytic dissipation at the commanded velocity (1 = same drag); `contact` = share of "
             "wheel-steps with a floor contact; `N min` = smallest wheel normal force [N].", ""]
    from cmd_env.mujoco.builder import MujocoOptions

    mu0 = MujocoOptions().friction
    for mu in (mu0, 1.0):
        lines += [f"## friction mu = {mu:g}" + (" (default)" if mu == mu0 else ""), "",
                  "| motion | command | measured (v_x, v_y, phi_dot) | kin | P analytic [W] | P ratio | P MuJoCo - analytic [W] | contact | N min [N] |",
                  "|---|---|---|---|---|---|---|---|---|"]
        for label, d, speeds in STEADY_GRID:
            for s in (speeds[:2] if quick else speeds):
                cmd = np.array(d) * s
                r = steady_motion(params, cmd, **{**opts, "friction": mu})
                lines.append(f"| {label} | {_v(cmd)} | {_v(r.measured)} | {100 * r.kin_error:.1f} % | "
                             f"{r.power_analytic:.2f} | {r.power_ratio:.2f} | {r.power_mujoco - r.power_analytic:+.2f} | {r.contact_fraction:.2f} | "
                             f"{r.normal_force_min:.1f} |")
                progress(f"  steady {label} {s:g} mu={mu:g}: kin {100 * r.kin_error:.1f} %, P ratio {r.power_ratio:.2f}")
        lines.append("")
    from cmd_env.mujoco.drag import open_loop_yaw

    lines += ["## Open-loop yaw: steady turning rate per torque (default friction)", "",
              "From pure yaw at phi_dot_0, held upright, the wheels get the analytic model's steady "
              f"torques `(k_vw + k_rw) J (0, 0, phi_dot_0)` for {YAW_SECONDS:g} s (~3 yaw time constants): "
              "in the analytic model phi_dot stays phi_dot_0 (closed form; no roller spins in pure yaw). "
              "`ratio` = MuJoCo's phi_dot (mean over the last quarter) / phi_dot_0.", "",
              "| phi_dot_0 [rad/s] | torques [mN m] | phi_dot MuJoCo [rad/s] | ratio |", "|---|---|---|---|"]
    for w0 in (YAW_RATES[:1] if quick else YAW_RATES):
        r = open_loop_yaw(params, w0, t_end=3.0 if quick else YAW_SECONDS, **opts)
        lines.append(f"| {w0:g} | {_v(1e3 * r['tau'])} | {r['phi_dot_end']:.3f} | {r['rate_per_torque_ratio']:.3f} |")
        progress(f"  open-loop yaw {w0:g}: ratio {r['rate_per_torque_ratio']:.3f}")
    lines.append("")
    from baselines.config import LQRGains

    dt_lqr = controller_period(LQRGains().dt, opts)
    lines += ["## 1 s transients: the LQR baseline, velocity-reference step from rest", ""]
    if dt_lqr != LQRGains().dt:  # (the default text stays as it was)
        lines += [f"Controller period {_ms(dt_lqr)} on both backends (the LQR's own {_ms(LQRGains().dt)} "
                  f"raised to the MuJoCo timestep {_ms(opts['timestep'])}).", ""]
    lines += ["| reference (v_x, v_y, phi_dot) | fell | max abs dv (v_x, v_y, phi_dot, theta_p_dot) | max abs d theta_p [rad] | v at 1 s analytic | v at 1 s MuJoCo |",
              "|---|---|---|---|---|---|"]
    for ref in ((0.5, 0.0, 0.0), (0.0, 1.0, 0.0), (0.0, 0.0, 3.0), (0.5, 0.5, 1.0)):
        r = lqr_transient(params, ref, **opts)
        lines.append(f"| {_v(ref)} | {'yes' if r['fell'] else 'no'} | {_v(r['dv_max'])} | {r['dtheta_max']:.3f} | "
                     f"{_v(r['v_end_analytic'][:3])} | {_v(r['v_end_mujoco'][:3])} |")
        progress(f"  transient {ref}: dv_max {np.round(r['dv_max'], 3)}")
    lines += ["", "## Lean equilibria vs f_vy,ss (velocity LQR, steady state)", "",
              "| case | theta MuJoCo [rad] | theta analytic closed loop | f_vy,ss^-1 at MuJoCo's measured motion | error |",
              "|---|---|---|---|---|"]
    cases = (("a_y = +0.5", dict(a_y=0.5)), ("turn (0.3, 1.5)", dict(v_x=0.3, phi_dot=1.5)),
             ("turn (0.8, 3.0)", dict(v_x=0.8, phi_dot=3.0)))
    for name, kw in (cases[:1] if quick else cases):
        r = steady_lean(MujocoCMD(params, **opts), name, **kw)
        lines.append(f"| {name} | {r.theta_mujoco:.4f} | {r.theta_analytic_closed_loop:.4f} | "
                     f"{r.theta_f_vy_ss:.4f} | {100 * r.rel_error:.1f} % |")
        progress(f"  lean {name}: {100 * r.rel_error:.1f} %")
    return "\n".join(lines) + "\n"


# ------------------------------------------------------------------ controllers on both backends
def tracking_rms(kind: str, r: dict, reference, window=None) -> float:
    """Tracking RMS of one run (same definition on both backends).

    body velocity: ``sqrt(mean(|v_x - v_xr|^2 + |v_y - v_yr|^2 + (L (phi_dot - phi_dot_r))^2))``
    [m/s]; inertial velocity: the same with ``(x_dot, y_dot)``; position:
    ``sqrt(mean(|(x, y) - (x_r, y_r)|^2 + (L (phi - phi_r))^2))`` [m]; balance: RMS of
    ``theta_p`` [rad]. ``window = (t0, t1)`` restricts the mean.
    """
    t, p, v = r["t"], r["p"], r["v"]
    w = np.ones(len(t), bool) if window is None else (t >= window[0]) & (t <= window[1])
    ref = np.asarray(reference, dtype=float)
    if kind == "body_velocity":
        e = np.c_[v[:, 0] - ref[0], v[:, 1] - ref[1], L_SCALE * (v[:, 2] - ref[2])]
    elif kind == "inertial_velocity":
        xd, yd = body_to_inertial(p[:, 2], v[:, 0], v[:, 1])
        e = np.c_[xd - ref[0], yd - ref[1], L_SCALE * (v[:, 2] - ref[2])]
    elif kind == "position":
        e = np.c_[p[:, 0] - ref[0], p[:, 1] - ref[1], L_SCALE * (p[:, 2] - ref[2])]
    else:
        e = p[:, 3:4]
    return float(np.sqrt(np.mean(np.sum(e[w] ** 2, axis=1))))


def run_both(controller_factory, params, reference, t_end, kind, x0=None, window=None, own_dt=None, **options):
    """Run ``controller_factory()`` on both backends (:func:`baselines.simulate.simulate`);
    per backend: ``fell``, ``t_fell``, ``rms`` (:func:`tracking_rms`), ``roll_max``, ``nmin``,
    ``dt`` (the control period it ran at) and ``own_dt`` (the controller's own period, if the
    caller raised it: :func:`controller_period`; default ``dt``). ``options``: MuJoCo options."""
    from baselines.simulate import simulate

    rows = {}
    for be in ("analytic", "mujoco"):
        c = controller_factory()
        r = simulate(c, params, tuple(reference), t_end, x0=x0, backend=be, mujoco=dict(options))
        # a run that fell: RMS up to the fall (its window may lie after the fall)
        rows[be] = dict(dt=c.dt, own_dt=c.dt if own_dt is None else float(own_dt), fell=r["fell"], t_fell=r["t_fell"],
                        rms=tracking_rms(kind, r, reference, None if r["fell"] else window),
                        roll_max=float(np.max(np.abs(r["roll"]))) if "roll" in r else 0.0,
                        nmin=float(np.min(r["normal_force_min"])) if "normal_force_min" in r else float("nan"))
    return rows


def scenario_rows(params, names=("fig5", "fig6", "fig7", "fig8", "fig11"), t_end=None, progress=print,
                  options=None):
    from baselines import scenarios

    out = []
    for name in names:
        c, s = scenarios.build(name, params)
        dt = controller_period(c.dt, options)
        dt = None if dt == c.dt else dt  # the scenario's own period unless the timestep is larger
        T = float(s["t_end"]) if t_end is None else min(t_end, float(s["t_end"]))
        win = s.get("rms_window") if t_end is None else None
        rows = run_both(lambda: scenarios.build(name, params, dt=dt)[0], params, s["reference"], T,
                        s["controller"], window=win, own_dt=c.dt, **(options or {}))
        out.append((f"{name} ({s['controller']}, {tuple(s['reference'])}, {T:g} s)", rows))
        progress(f"  {name}: analytic {rows['analytic']['rms']:.4f}, MuJoCo {rows['mujoco']['rms']:.4f}, fell {rows['mujoco']['fell']}")
    return out


def lqr_balance_row(params, theta0=0.1, t_end=5.0, options=None):
    from baselines.config import LQRGains
    from baselines.lqr import LQRController

    x0 = np.zeros(8)
    x0[3] = theta0
    dt = controller_period(LQRGains().dt, options)
    gains = None if dt == LQRGains().dt else LQRGains().replace(dt=dt)
    rows = run_both(lambda: LQRController(params, gains), params, (0.0, 0.0, 0.0), t_end, "balance", x0=x0,
                    own_dt=LQRGains().dt, **(options or {}))
    return (f"LQR balancing (theta_p0 = {theta0:g} rad, {t_end:g} s)", rows)


#: body-velocity gains of the random-reference set: the Fig 5 caption's constraints
RANDOM_GAINS = {"theta_bar_p": 0.6, "w_bar_1": 2.0, "w_bar_2": 4.0}


def random_references(params, n=20, seed=0, bound_frac=0.95, gains=None):
    """``n`` seeded body-velocity references inside ``A_ss`` of the body-velocity controller.

    Sampled uniformly in ``|v_x|, |v_y| <= 1`` m/s, ``|phi_dot| <= 3`` rad/s and kept when the
    steady lean ``f_vy,ss^-1(0)`` exists within ``bound_frac * theta_bar_p`` (the controller's
    own feasibility test, paper Fig 4). ``gains``: overrides of the body-velocity YAML
    (default :data:`RANDOM_GAINS`, the Fig 5 caption's bounds).
    """
    from baselines.config import load_gains
    from cmd_env.analysis.steady_state import theta_ss
    from cmd_env.errors import InfeasibleError

    bar = load_gains("body_velocity", RANDOM_GAINS if gains is None else gains).theta_bar_p * bound_frac
    rng = np.random.default_rng(seed)
    refs = []
    while len(refs) < n:
        r = rng.uniform([-1, -1, -3], [1, 1, 3])
        try:
            theta_ss(0.0, *r, params, bound=bar)
        except (InfeasibleError, ValueError):
            continue
        refs.append(tuple(float(round(x, 3)) for x in r))
    return refs


def random_rows(params, n=20, seed=0, t_end=5.0, gains=None, progress=print, options=None):
    from baselines.backstepping import BodyVelocityController
    from baselines.config import load_gains

    g = RANDOM_GAINS if gains is None else gains
    own = load_gains("body_velocity", g).dt
    dt = controller_period(own, options)
    gc = g if dt == own else {**g, "dt": dt}  # the references are drawn with g (dt plays no part)
    out = []
    for k, ref in enumerate(random_references(params, n, seed, gains=g)):
        rows = run_both(lambda: BodyVelocityController(params, load_gains("body_velocity", gc), ref),
                        params, ref, t_end, "body_velocity", own_dt=own, **(options or {}))
        out.append((f"random {k} {ref}", rows))
        progress(f"  random {k} {ref}: ratio {rows['mujoco']['rms'] / rows['analytic']['rms']:.2f}, fell {rows['mujoco']['fell']}")
    return out


def controllers_report(params, quick=False, n_random=20, progress=print, options=None) -> str:
    rows = scenario_rows(params, t_end=3.0 if quick else None, progress=progress, options=options)
    rows.append(lqr_balance_row(params, options=options))
    rand = random_rows(params, n=4 if quick else n_random, t_end=3.0 if quick else 5.0, progress=progress,
                       options=options)
    # the same references with the body-velocity YAML's own (harder) bounds, w_bar_1 = 3, w_bar_2 = 15
    hard = random_rows(params, n=2 if quick else 5, t_end=3.0 if quick else 5.0, gains={}, progress=progress,
                       options=options)
    hard = [(name.replace("random", "random (YAML gains)"), r) for name, r in hard]
    allrows = rows + rand + hard
    periods = sorted({r[be]["dt"] for _, r in allrows for be in ("analytic", "mujoco")})
    own = sorted({r[be]["own_dt"] for _, r in allrows for be in ("analytic", "mujoco")})
    period = " / ".join(_ms(d) for d in periods)
    if periods != own:  # a MuJoCo timestep above a controller's own period (the default text stays)
        period += (f" = max(own period {' / '.join(_ms(d) for d in own)}, MuJoCo timestep "
                   f"{_ms((options or {})['timestep'])}), on both backends")
    lines = [f"# The baselines on both backends (paper preset; MuJoCo defaults, {(options or {}).get('n_rollers', 12)} rollers)", "",
             f"Same loop (`baselines.simulate.simulate`, controller period {period}); RMS as in "
             "`cmd_env.mujoco.fidelity.tracking_rms` (velocities [m/s], position [m], balance "
             "theta_p [rad]; phi terms scaled by 0.105 m; over the scenario's `rms_window` if it has one, "
             "and up to the fall for a run that fell); `fell` = |roll| > 0.2 rad. Random references: "
             "the body-velocity controller with the Fig 5 caption's bounds "
             f"{RANDOM_GAINS}; the last rows (YAML gains): references drawn from the same seed, "
             "feasible under the YAML's own bounds (w_bar_1 = 3, w_bar_2 = 15, theta_bar_p = 0.4), "
             "run with those bounds.", "",
             "| scenario | fell (MuJoCo) | RMS analytic | RMS MuJoCo | ratio | max abs roll [rad] | min wheel N [N] |",
             "|---|---|---|---|---|---|---|"]
    for name, r in allrows:
        a, m = r["analytic"], r["mujoco"]
        lines.append(f"| {name} | {'yes at %.2f s' % m['t_fell'] if m['fell'] else 'no'} | {a['rms']:.4f} | "
                     f"{m['rms']:.4f} | {m['rms'] / a['rms']:.2f} | {m['roll_max']:.4f} | {m['nmin']:.2f} |")
    falls = sum(r["mujoco"]["fell"] for _, r in allrows)
    ratios = [r["mujoco"]["rms"] / r["analytic"]["rms"] for _, r in allrows]
    lines += ["", f"Falls on MuJoCo: {falls} of {len(allrows)} runs; ratio MuJoCo/analytic: "
              f"median {np.median(ratios):.2f}, max {np.max(ratios):.2f}."]
    return "\n".join(lines) + "\n"


def _v(x) -> str:
    return "(" + ", ".join(f"{float(a):.3f}" for a in x) + ")"


def _write(path: Path, text: str) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=path.name, suffix=".tmp")
    with os.fdopen(fd, "w") as f:
        f.write(text)
    os.replace(tmp, path)


def _stiffness(text: str):
    """``--suspension-stiffness``: a spring rate [N/m] or ``none`` (MujocoOptions checks the range)."""
    return "none" if text.lower() == "none" else float(text)


def main(argv=None) -> int:
    import mujoco

    from cmd_env import results_dir
    from cmd_env.mujoco.builder import BENCHMARK_MODEL, CONES, ROLLERS, WHEEL_CONTACTS, MujocoOptions, build

    ap = argparse.ArgumentParser(prog="cmd-bench mujoco-study",
                                 description="MuJoCo vs analytic model: envelope and controllers")
    ap.add_argument("--only", choices=["envelope", "controllers"], nargs="*")
    ap.add_argument("--quick", action="store_true", help="a few grid points and short runs (not the tables)")
    ap.add_argument("--out", default=None, help="output folder (default results/mujoco; with --quick "
                                                "results/mujoco/quick, untracked: the checked-in tables stay)")
    # each sets one MujocoOptions field in every MuJoCo run of the study (default: the model's own)
    model_flags = (("wheel_contacts", WHEEL_CONTACTS), ("rollers", ROLLERS), ("cone", sorted(CONES)))
    for name, choices in model_flags:
        ap.add_argument("--" + name.replace("_", "-"), choices=choices, default=None,
                        help=f"MujocoOptions.{name} for every MuJoCo run (default: the model's default)")
    ap.add_argument("--preset", choices=["reference", "benchmark"], default="reference",
                    help="the model the flags below modify: 'reference' (MujocoOptions defaults, 12 rollers: "
                         "the jointed model of results/mujoco/*.md) or 'benchmark' (the envs' MuJoCo model, "
                         "cmd_env.mujoco.builder.BENCHMARK_MODEL)")
    ap.add_argument("--n-rollers", type=int, default=None, help="rollers per wheel (default 12)")
    ap.add_argument("--suspension-stiffness", type=_stiffness, default=None,
                    help="MujocoOptions.suspension_stiffness [N/m] for every MuJoCo run, or 'none' (rigid axle)")
    ap.add_argument("--timestep", type=float, default=None,
                    help="MujocoOptions.timestep [s] for every MuJoCo run (the controllers' periods must be "
                         "multiples of it)")
    args = ap.parse_args(argv)
    out = Path(args.out) if args.out else results_dir() / "mujoco" / ("quick" if args.quick else "")
    params = CMDParams.paper()
    only = set(args.only or ["envelope", "controllers"])
    flagged = {name: getattr(args, name) for name, _ in model_flags if getattr(args, name) is not None}
    for name in ("suspension_stiffness", "n_rollers", "timestep"):
        if getattr(args, name) is not None:
            flagged[name] = None if getattr(args, name) == "none" else getattr(args, name)
    options = {**(BENCHMARK_MODEL if args.preset == "benchmark" else {}), **flagged}
    # a combination the model refuses fails here, before any run
    build(params, options.get("n_rollers", 12),
          MujocoOptions(**{k: v for k, v in options.items() if k != "n_rollers"}))
    flags = (" --quick" if args.quick else "") + (" --preset benchmark" if args.preset == "benchmark" else "") + "".join(
        f" --{name.replace('_', '-')} {value}" for name, value in flagged.items())
    header = (f"<!-- generated by `cmd-bench mujoco-study{flags}`, MuJoCo "
              f"{mujoco.__version__}, defaults {MujocoOptions()}"
              + (f", overridden in every MuJoCo run: {options}" if options else "") + " -->\n\n")
    t0 = time.time()

    def progress(msg):
        print(f"[{time.time() - t0:6.0f} s] {msg}", flush=True)

    if "envelope" in only:
        progress("envelope ...")
        _write(out / "envelope.md", header + envelope_report(params, args.quick, progress, options))
    if "controllers" in only:
        progress("controllers ...")
        _write(out / "controllers.md", header + controllers_report(params, args.quick, progress=progress,
                                                                   options=options))
    progress(f"wrote {out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
