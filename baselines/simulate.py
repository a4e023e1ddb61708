"""Closed-loop simulation of a baseline controller on the analytic model.

The plant is :func:`cmd_env.model.rk4_step` with the controller's torque held over each
control period (zero-order hold), ``substeps`` RK4 steps per period.
"""

from __future__ import annotations

import math

import numpy as np

from cmd_env.errors import StateShapeError
from cmd_env.model import rk4_step
from cmd_env.model.kinematics import body_to_inertial
from cmd_env.model.params import CMDParams

TRACE_KEYS = ("theta_pr", "w1", "w2", "w3", "theta_star", "slow", "vy_dot")


def simulate(controller, params: CMDParams, reference, t_end: float, x0=None, substeps: int = 1,
             reference_fn=None, extra_keys=()):
    """Run ``controller`` from ``x0`` (8-vector, default rest at the origin) for ``t_end`` s.

    ``reference_fn(t) -> reference`` overrides the constant ``reference``. Returns a dict of
    arrays: ``t`` (n+1,), ``p``, ``v`` (n+1, 4), ``tau`` (n, n_w), one array per key of
    :data:`TRACE_KEYS` and ``extra_keys`` (n,) (the controller's ``last`` values), and the
    controller's ``diagnostics``.
    """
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
    out = dict(t=np.arange(n + 1) * dt, p=P, v=V, tau=TAU, diagnostics=dict(controller.diagnostics))
    out.update(tr)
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
