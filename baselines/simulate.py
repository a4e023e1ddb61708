"""Closed-loop simulation of a baseline controller on the analytic model or on MuJoCo.

The same loop for both backends: at each control period the controller reads the state
``[p, v]`` (8,) and returns wheel torques, held over the period (zero-order hold).

* ``backend="analytic"`` (default): the plant is :func:`cmd_env.model.rk4_step`, ``substeps``
  RK4 steps per period.
* ``backend="mujoco"``: the plant is :class:`cmd_env.mujoco.MujocoCMD` (the roller model),
  ``round(dt / timestep)`` physics steps per period (``dt`` must be a multiple of the MuJoCo
  timestep); the controller sees ``MujocoCMD.get_state(unwrap=True)`` (continuous heading,
  which the position law needs) and the torques are those MuJoCo applied (clipped to
  ``+-tau_max`` by the motors). The run stops when the robot falls over sideways
  (``MujocoCMD.tipped(roll_limit)``): ``fell`` and ``t_fell`` say so, and the arrays end there.
  The result also has ``roll`` (n+1,) [rad] and ``normal_force_min`` (n+1,) [N] (the smallest
  wheel normal force: 0 = a wheel lifted off).
"""

from __future__ import annotations

import math

import numpy as np

from cmd_env.errors import ParameterError, StateShapeError
from cmd_env.model import rk4_step
from cmd_env.model.kinematics import body_to_inertial
from cmd_env.model.params import CMDParams

TRACE_KEYS = ("theta_pr", "w1", "w2", "w3", "theta_star", "slow", "vy_dot")


BACKENDS = ("analytic", "mujoco")


def simulate(controller, params: CMDParams, reference, t_end: float, x0=None, substeps: int = 1,
             reference_fn=None, extra_keys=(), backend: str = "analytic", mujoco=None,
             roll_limit: float = 0.2):
    """Run ``controller`` from ``x0`` (8-vector, default rest at the origin) for ``t_end`` s.

    ``reference_fn(t) -> reference`` overrides the constant ``reference``. ``backend``:
    ``"analytic"`` or ``"mujoco"`` (module docstring); ``mujoco``: a
    :class:`cmd_env.mujoco.MujocoCMD` to use, or a dict of its options (``n_rollers``,
    ``timestep``, contact settings; default: the defaults). Returns a dict of
    arrays: ``t`` (n+1,), ``p``, ``v`` (n+1, 4), ``tau`` (n, n_w), one array per key of
    :data:`TRACE_KEYS` and ``extra_keys`` (n,) (the controller's ``last`` values), the
    controller's ``diagnostics``, ``backend``, ``fell`` and ``t_fell`` (``None`` if it did
    not fall); on MuJoCo also ``roll`` and ``normal_force_min`` (n+1,).
    """
    if backend not in BACKENDS:
        raise ParameterError("backend", backend, f"one of {BACKENDS}")
    if backend == "mujoco":
        return _simulate_mujoco(controller, params, reference, t_end, x0, reference_fn, extra_keys,
                                mujoco, roll_limit)
    dt = controller.dt
    n = int(round(t_end / dt))
    x0 = np.zeros(8) if x0 is None else np.asarray(x0, dtype=float)
    p, v = x0[:4].copy(), x0[4:].copy()
    controller.reset(x0)
    P = np.empty((n + 1, 4))
    V = np.empty((n + 1, 4))
    TAU = np.empty((n, params.n_w))
    keys = tuple(TRACE_KEYS) + tuple(extra_keys)
    tr = {k: np.full(n, np.nan) for k in keys}
    P[0], V[0] = p, v
    for i in range(n):
        t = i * dt
        ref = reference if reference_fn is None else reference_fn(t)
        tau = controller.control(np.concatenate([p, v]), ref, t)
        TAU[i] = tau
        last = controller.last
        for k in keys:
            if k in last:
                tr[k][i] = last[k]
        p, v = rk4_step(p, v, np.asarray(tau, dtype=float), params, dt, substeps)
        if not (np.all(np.isfinite(p)) and np.all(np.isfinite(v))):
            raise StateShapeError(f"simulation diverged (non-finite state) at t = {t:.4f} s")
        P[i + 1], V[i + 1] = p, v
    out = dict(t=np.arange(n + 1) * dt, p=P, v=V, tau=TAU, diagnostics=dict(controller.diagnostics),
               backend="analytic", fell=False, t_fell=None)
    out.update(tr)
    return out


def _simulate_mujoco(controller, params, reference, t_end, x0, reference_fn, extra_keys, sim, roll_limit):
    from cmd_env.mujoco import MujocoCMD

    if sim is None or isinstance(sim, dict):
        sim = MujocoCMD(params, **(sim or {}))
    elif not isinstance(sim, MujocoCMD):
        raise ParameterError("mujoco", type(sim).__name__, "a MujocoCMD, a dict of its options, or None")
    dt = controller.dt
    n_sub = int(round(dt / sim.dt))
    if n_sub < 1 or abs(n_sub * sim.dt - dt) > 1e-9 * max(dt, 1.0):
        raise ParameterError("dt", dt, f"a multiple of the MuJoCo timestep {sim.dt} s (controller period)")
    n = int(round(t_end / dt))
    x0 = np.zeros(8) if x0 is None else np.asarray(x0, dtype=float)
    sim.reset()
    sim.set_state(x0[:4], x0[4:])
    p, v = sim.get_state(unwrap=True)
    controller.reset(np.concatenate([p, v]))
    P = np.empty((n + 1, 4))
    V = np.empty((n + 1, 4))
    ROLL = np.empty(n + 1)
    NMIN = np.empty(n + 1)
    TAU = np.empty((n, params.n_w))
    keys = tuple(TRACE_KEYS) + tuple(extra_keys)
    tr = {k: np.full(n, np.nan) for k in keys}
    P[0], V[0], ROLL[0], NMIN[0] = p, v, sim.roll(), sim.wheel_normal_forces().min()
    fell, t_fell, last = False, None, n
    for i in range(n):
        t = i * dt
        ref = reference if reference_fn is None else reference_fn(t)
        tau = controller.control(np.concatenate([p, v]), ref, t)
        last_c = controller.last
        for k in keys:
            if k in last_c:
                tr[k][i] = last_c[k]
        sim.step(np.asarray(tau, dtype=float), n_sub)
        TAU[i] = sim.applied_torque()
        p, v = sim.get_state(unwrap=True)
        if not (np.all(np.isfinite(p)) and np.all(np.isfinite(v))):
            raise StateShapeError(f"MuJoCo simulation diverged (non-finite state) at t = {t:.4f} s")
        P[i + 1], V[i + 1] = p, v
        ROLL[i + 1], NMIN[i + 1] = sim.roll(), sim.wheel_normal_forces().min()
        if sim.tipped(roll_limit):
            fell, t_fell, last = True, (i + 1) * dt, i + 1
            break
    out = dict(t=np.arange(last + 1) * dt, p=P[: last + 1], v=V[: last + 1], tau=TAU[:last],
               roll=ROLL[: last + 1], normal_force_min=NMIN[: last + 1],
               diagnostics=dict(controller.diagnostics), backend="mujoco", fell=fell, t_fell=t_fell)
    out.update({k: a[:last] for k, a in tr.items()})
    return out


def inertial_velocities(p, v):
    """(x_dot, y_dot) arrays from simulated p, v (n, 4)."""
    return body_to_inertial(p[:, 2], v[:, 0], v[:, 1])


def settling_time(t, err, tol):
    """First time after which ``|err| <= tol`` for the rest of the run (``inf`` if never)."""
    err = np.abs(np.asarray(err))
    bad = np.nonzero(err > tol)[0]
    if bad.size == 0:
        return float(t[0])
    if bad[-1] == len(err) - 1:
        return math.inf
    return float(t[bad[-1] + 1])
