"""Fixed-step RK4 integration of the reduced model, batched, with substeps (zero-order hold).

The model's RK4 is written once, in :mod:`cmd_env.model._fast` (compiled with numba; the same
code runs interpreted without it); :func:`rk4_integrate` is the generic RK4 of an arbitrary
``x_dot = f(t, x)`` (closed loops whose input changes inside the step)."""

from __future__ import annotations

import math

import numpy as np

from cmd_env.errors import ParameterError, StateShapeError
from cmd_env.model import _fast
from cmd_env.model.params import CMDParams, CMDParamsBatch
from cmd_env.model.validation import check_last_dim


def _check_step(dt, substeps):
    if not (isinstance(dt, (int, float, np.floating)) and 0 < dt < math.inf):
        raise ParameterError("dt", dt, "a finite float > 0 [s]")
    if not (isinstance(substeps, (int, np.integer)) and substeps >= 1):
        raise ParameterError("substeps", substeps, "an integer >= 1")


def rk4_step_u(p, v, u, params: CMDParams, dt: float, substeps: int = 1):
    """Advance (p, v) by ``dt`` with body inputs ``u`` (..., 3) held constant.

    ``substeps`` RK4 steps of ``dt / substeps`` each, by the one RK4 of
    :mod:`cmd_env.model._fast` (compiled; interpreted without numba). Tested against
    :func:`rk4_integrate` of the numpy :func:`state_derivative`.
    """
    _check_step(dt, substeps)
    p = check_last_dim(p, 4, "p")
    v = check_last_dim(v, 4, "v")
    u = check_last_dim(u, 3, "u")
    k = params.lumped
    h = dt / substeps
    if isinstance(params, CMDParamsBatch):
        return _rk4_param_batch(p, v, u, params, h, substeps)
    p, v, u = (np.asarray(a, dtype=float) for a in (p, v, u))
    if p.ndim == 1 and v.ndim == 1 and u.ndim == 1:
        x = _fast.rk4_single(np.concatenate((p, v)), np.ascontiguousarray(u), k, float(h), int(substeps))
        return x[:4], x[4:]
    shape = np.broadcast_shapes(p.shape[:-1], v.shape[:-1], u.shape[:-1])
    X = np.empty(shape + (8,))
    X[..., :4] = p
    X[..., 4:] = v
    U = np.ascontiguousarray(np.broadcast_to(u, shape + (3,))).reshape(-1, 3)
    out = _fast.rk4_batch(X.reshape(-1, 8), U, k, float(h), int(substeps)).reshape(X.shape)
    return out[..., :4], out[..., 4:]


def _rk4_param_batch(p, v, u, batch, h, substeps):
    n = len(batch)
    shape = np.broadcast_shapes(p.shape[:-1], v.shape[:-1], u.shape[:-1])
    if shape != (n,):
        raise StateShapeError(f"a CMDParamsBatch of {n} sets needs states of shape ({n}, 4); got {shape}")
    X = np.empty((n, 8))
    X[:, :4] = p
    X[:, 4:] = v
    U = np.ascontiguousarray(np.broadcast_to(np.asarray(u, dtype=float), (n, 3)))
    out = _fast.rk4_batch_k(X, U, batch.lumped_array, float(h), int(substeps))
    return out[:, :4], out[:, 4:]


def rk4_step(p, v, tau, params: CMDParams, dt: float, substeps: int = 1):
    """Advance (p, v) by ``dt`` with wheel torques ``tau`` (..., n_w) held constant.

    ``params`` may be a :class:`CMDParamsBatch` (one parameter set per state)."""
    tau = check_last_dim(tau, params.n_w, "tau")
    return rk4_step_u(p, v, body_inputs(tau, params), params, dt, substeps)


def body_inputs(tau, params) -> np.ndarray:
    """``u = Lambda tau`` (..., 3), per state for a :class:`CMDParamsBatch`."""
    if isinstance(params, CMDParamsBatch):
        return params.body_inputs(tau)
    return tau @ params.Lambda.T


def rollout(p0, v0, tau_fn, params: CMDParams, dt: float, n_steps: int, substeps: int = 1):
    """Closed- or open-loop rollout: ``tau = tau_fn(t, p, v)`` at each control step.

    Returns ``(t, P, V, TAU)`` with shapes (n+1,), (n+1, ..., 4), (n+1, ..., 4), (n, ..., n_w).
    """
    p = check_last_dim(p0, 4, "p0")
    v = check_last_dim(v0, 4, "v0")
    P, V, TAU = [p], [v], []
    for i in range(int(n_steps)):
        tau = np.asarray(tau_fn(i * dt, p, v), dtype=float)
        p, v = rk4_step(p, v, tau, params, dt, substeps)
        P.append(p)
        V.append(v)
        TAU.append(tau)
    return np.arange(n_steps + 1) * dt, np.array(P), np.array(V), np.array(TAU)


def rk4_integrate(fun, x0, dt: float, n_steps: int, t0: float = 0.0):
    """Fixed-step RK4 of a general ``x_dot = fun(t, x)`` (closed loops whose input depends on
    the state inside the step, e.g. the PFL of ``cmd_env.pfl``). Returns ``(t, X)``."""
    _check_step(dt, 1)
    x = np.asarray(x0, dtype=float)
    X = np.empty((int(n_steps) + 1,) + x.shape)
    X[0] = x
    t = t0
    for i in range(int(n_steps)):
        k1 = fun(t, x)
        k2 = fun(t + dt / 2, x + (dt / 2) * k1)
        k3 = fun(t + dt / 2, x + (dt / 2) * k2)
        k4 = fun(t + dt, x + dt * k3)
        x = x + (dt / 6) * (k1 + 2 * k2 + 2 * k3 + k4)
        t = t0 + (i + 1) * dt
        X[i + 1] = x
    return t0 + dt * np.arange(int(n_steps) + 1), X
