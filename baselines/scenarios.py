"""The paper-figure scenarios (Figs 5-8, 11, 12) and their metrics, on the analytic model.

Scenarios are defined in ``configs/baselines/figures.yaml`` (reference, constraint values from
the figure captions, duration); gains are the controller YAMLs overridden by the scenario's
``gains:``. :func:`run_scenario` simulates from rest at the origin with the ``paper`` preset
and returns the trajectories and a metrics dict (cached per process).

Metrics (all computed from the simulated trajectories):

* settling time ``t_s(q)``: first time after which ``|q - q_ref| <= 0.02 max(|q_ref|, 1)``
  (``inf`` if never);
* constraint maxima: ``max |theta_pr| / theta_bar_p``, ``max |w_1| / w_bar_1`` (body) or
  ``max |w_1 - phi_dot v_y| / v_bar_xf`` (inertial), ``max |w_2| / w_bar_2`` -- all must be < 1;
* RMS velocity error (inertial velocity, Figs 7-8), over the scenario's ``rms_window`` (the
  steady-state limit cycle). The paper does not define its normalisation, so two are given:

  - headline ``rms velocity error %``:
    ``100 * sqrt(mean_window((x_dot - x_dot_r)^2 + (y_dot - y_dot_r)^2)) / |(x_dot_r, y_dot_r)|``
    (combined error over the reference speed, ``sqrt 2`` m/s in Fig 7);
  - ``rms velocity error % (per-axis ref)``: the same combined error over the RMS per-axis
    reference ``sqrt((x_dot_r^2 + y_dot_r^2) / 2)`` (1 m/s in Fig 7), i.e. ``sqrt 2`` times
    the headline;

  plus the per-axis ``100 * rms(x_dot - x_dot_r) / |(x_dot_r, y_dot_r)|`` and the same for
  ``y`` (and both over the RMS per-axis reference, keys ``... (per-axis ref)``);
* position (Figs 11-12): final position error, time to within 2 cm, overshoots.
"""

from __future__ import annotations

import functools
import math

import numpy as np

from baselines.backstepping import BodyVelocityController, InertialVelocityController, PositionController
from baselines.config import load_gains
from baselines.simulate import inertial_velocities, settling_time, simulate
from cmd_env.analysis.steady_state import theta_ss
from cmd_env.errors import ParameterError
from cmd_env.model.params import CMDParams


def load_scenarios() -> dict:
    import yaml

    from baselines.config import yaml_path

    path = yaml_path("figures")
    with open(path) as f:
        return yaml.safe_load(f)


def _with_dt(overrides, dt):
    """``overrides`` (None, a dict or ``KEY=VALUE`` strings) with ``dt`` set (``dt=None``: as is)."""
    if dt is None:
        return overrides
    if overrides is None or isinstance(overrides, dict):
        return {**(overrides or {}), "dt": float(dt)}
    return [*overrides, f"dt={float(dt)!r}"]


def build(name: str, params: CMDParams | None = None, dt: float | None = None):
    """``(controller, scenario dict)`` for a figure scenario name (``fig5``, ...).

    ``dt``: the control period [s], overriding the gains' ``dt`` (the YAML's, 1 ms; for the
    position controller that of its inner inertial-velocity loop, which sets the period);
    ``None``: the gains' own.
    """
    sc = load_scenarios()
    if name not in sc:
        raise ParameterError("scenario", name, f"one of {sorted(sc)}")
    s = sc[name]
    params = params or CMDParams.paper()
    kind = s["controller"]
    if kind == "body_velocity":
        c = BodyVelocityController(params, load_gains(kind, _with_dt(s.get("gains"), dt)), s["reference"])
    elif kind == "inertial_velocity":
        c = InertialVelocityController(params, load_gains(kind, _with_dt(s.get("gains"), dt)), s["reference"])
    elif kind == "position":
        c = PositionController(params, load_gains("position", s.get("gains")),
                               load_gains("inertial_velocity", _with_dt(s.get("velocity_gains"), dt)),
                               s["reference"])
    else:  # pragma: no cover
        raise ParameterError(f"{name}.controller", kind, "body_velocity, inertial_velocity or position")
    return c, s


def _rel_max(x, bar):
    return float(np.nanmax(np.abs(x)) / bar)


@functools.lru_cache(maxsize=None)
def run_scenario(name: str):
    """Simulate scenario ``name``; returns ``(result, metrics, scenario)`` (cached)."""
    params = CMDParams.paper()
    c, s = build(name, params)
    extra = ("q", "x_dot_r", "y_dot_r", "phi_dot_r")
    r = simulate(c, params, tuple(s["reference"]), float(s["t_end"]), extra_keys=extra)
    t, p, v = r["t"], r["p"], r["v"]
    ref = s["reference"]
    m = dict(controller=s["controller"], t_end=float(s["t_end"]), diagnostics=r["diagnostics"])
    kind = s["controller"]
    if kind == "body_velocity":
        g = c.gains
        for k, lab in enumerate(("v_x", "v_y", "phi_dot")):
            m[f"t_s({lab})"] = settling_time(t, v[:, k] - ref[k], 0.02 * max(abs(ref[k]), 1.0))
            m[f"final error {lab}"] = float(v[-1, k] - ref[k])
        m["theta_ss"] = theta_ss(0.0, *ref, params, bound=g.theta_bar_p)
        m["final theta_p - theta_ss"] = float(p[-1, 3] - m["theta_ss"])
        m["max |theta_pr|/theta_bar"] = _rel_max(r["theta_pr"], g.theta_bar_p)
        m["max |w1|/w_bar_1"] = _rel_max(r["w1"], g.w_bar_1)
        m["max |w2|/w_bar_2"] = _rel_max(r["w2"], g.w_bar_2)
        m["max |theta_p - theta_pr|"] = float(np.max(np.abs(p[:-1, 3] - r["theta_pr"])))
    else:
        g = c.gains if kind == "inertial_velocity" else c.inner.gains
        m["max |theta_pr|/theta_bar"] = _rel_max(r["theta_pr"], g.theta_bar_p)
        m["max |w1 - phidot vy|/v_bar_xf"] = _rel_max(r["q"], g.v_bar_xf)
        m["max |w2|/w_bar_2"] = _rel_max(r["w2"], g.w_bar_2)
        m["max |theta_p - theta_pr|"] = float(np.max(np.abs(p[:-1, 3] - r["theta_pr"])))
        xd, yd = inertial_velocities(p, v)
        if kind == "inertial_velocity":
            a, b = s.get("rms_window", (0.5 * s["t_end"], s["t_end"]))
            w = (t >= a) & (t <= b)
            spd = math.hypot(ref[0], ref[1])
            m["rms window"] = (float(a), float(b))
            comb = float(np.sqrt(np.mean((xd[w] - ref[0]) ** 2 + (yd[w] - ref[1]) ** 2)))
            m["rms velocity error %"] = 100 * comb / spd
            m["rms velocity error % (per-axis ref)"] = 100 * comb / (spd / math.sqrt(2))
            m["rms x_dot error %"] = 100 * float(np.sqrt(np.mean((xd[w] - ref[0]) ** 2))) / spd
            m["rms y_dot error %"] = 100 * float(np.sqrt(np.mean((yd[w] - ref[1]) ** 2))) / spd
            for ax in ("x", "y"):
                m[f"rms {ax}_dot error % (per-axis ref)"] = m[f"rms {ax}_dot error %"] * math.sqrt(2)
            m["final phi_dot"] = float(v[-1, 2])
            m["t_s(phi_dot)"] = settling_time(t, v[:, 2] - ref[2], 0.02 * abs(ref[2]))
        else:
            pg = c.gains
            err = np.hypot(p[:, 0] - ref[0], p[:, 1] - ref[1])
            m["final position error [m]"] = float(err[-1])
            m["final heading error [rad]"] = float(p[-1, 2] - ref[2])
            m["t(position error < 2 cm)"] = settling_time(t, err, 0.02)
            m["t(heading error < 0.02 rad)"] = settling_time(t, p[:, 2] - ref[2], 0.02)
            m["overshoot x [m]"] = float(max(0.0, p[:, 0].max() - ref[0]))
            m["overshoot y [m]"] = float(max(0.0, p[:, 1].max() - ref[1]))
            m["overshoot phi [rad]"] = float(max(0.0, p[:, 2].max() - ref[2]))
            m["max |(x_dot_r, y_dot_r)|/v_bar"] = float(np.nanmax(np.hypot(r["x_dot_r"], r["y_dot_r"])) / pg.v_bar)
            m["max |phi_dot_r|/phidot_bar"] = _rel_max(r["phi_dot_r"], pg.phidot_bar)
            m["max speed [m/s]"] = float(np.max(np.hypot(xd, yd)))
    m["max |tau| [N m]"] = float(np.max(np.abs(r["tau"])))
    return r, m, s
