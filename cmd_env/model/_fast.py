"""Compiled batched RK4 over the generated scalar kernels (numba), with a pure-Python fallback.

The same generated ``vdot`` code object (``_generated.vdot``, math-based) is compiled by numba;
nothing is retyped. The functions below are plain Python decorated with :data:`jit`: with numba
they are compiled, without it (numba missing, or ``CMD_BENCH_NO_NUMBA=1``) they run as written,
slowly but with the same arithmetic. :mod:`cmd_env.model.integrate` uses them only when numba
is there (its numpy path is faster than interpreted loops over states); the environments
(:mod:`cmd_env.envs`) always step through :func:`rk4_tau`.
"""

from __future__ import annotations

import os

import numpy as np

from cmd_env.model import _generated as gen
from cmd_env.model.kinematics import body_to_inertial

try:  # pragma: no branch
    if os.environ.get("CMD_BENCH_NO_NUMBA", "") not in ("", "0"):
        raise ImportError("disabled by CMD_BENCH_NO_NUMBA")
    import numba
    from numba.np.unsafe.ndarray import to_fixed_tuple
except ImportError:  # numba is a dependency; the fallback keeps the package importable
    numba = None

    def to_fixed_tuple(a, n):
        return tuple(a[:n].tolist())


AVAILABLE = numba is not None
if AVAILABLE:  # before the first kernel is defined (see cmd_env._numba_cache)
    from cmd_env._numba_cache import purge_if_stale

    purge_if_stale()

# error_model="numpy": no zero-division checks (a division by zero gives inf/nan, which the
# callers detect). No fastmath: reassociation/FMA contraction made a freshly compiled kernel and
# one loaded from numba's cache differ by an ulp, so seeded runs in two processes could differ.
_JIT = dict(cache=True, nogil=True, error_model="numpy")


def jit(f=None, *, inline=False):
    """``numba.njit`` with the project's options, or ``f`` itself without numba.

    ``inline=True``: numba inlines the function into its compiled callers (``inline="always"``),
    so a fused kernel is one function to LLVM (no call overhead, refcounts pruned across it)."""
    if f is None:
        return lambda g: jit(g, inline=inline)
    if not AVAILABLE:
        return f
    return numba.njit(**_JIT, inline="always" if inline else "never")(f)


N_LUMPED = len(gen.LUMPED_NAMES)
_vdot = jit(gen.vdot)
_body_to_inertial = jit(body_to_inertial)  # the model's kinematics (one definition), compiled


@jit
def _deriv(p2, p3, v0, v1, v2, v3, u0, u1, u2, k):
    xd, yd = _body_to_inertial(p2, v0, v1)
    a0, a1, a2, a3 = _vdot(p3, v0, v1, v2, v3, u0, u1, u2, k)
    return xd, yd, v2, v3, a0, a1, a2, a3


@jit
def _axpy(x, a, d):
    return (
        x[0] + a * d[0], x[1] + a * d[1], x[2] + a * d[2], x[3] + a * d[3],
        x[4] + a * d[4], x[5] + a * d[5], x[6] + a * d[6], x[7] + a * d[7],
    )


@jit
def _f(y, u0, u1, u2, k):
    return _deriv(y[2], y[3], y[4], y[5], y[6], y[7], u0, u1, u2, k)


@jit
def _rk4_tuple(x, u0, u1, u2, k, h, n):
    # x: 8-tuple (p, v); everything stays in registers (no heap allocation per state)
    for _ in range(n):
        k1 = _f(x, u0, u1, u2, k)
        k2 = _f(_axpy(x, 0.5 * h, k1), u0, u1, u2, k)
        k3 = _f(_axpy(x, 0.5 * h, k2), u0, u1, u2, k)
        k4 = _f(_axpy(x, h, k3), u0, u1, u2, k)
        s = _axpy(_axpy(_axpy(k1, 2.0, k2), 2.0, k3), 1.0, k4)
        x = _axpy(x, h / 6.0, s)
    return x


@jit
def _rk4_one(x, u0, u1, u2, k, h, n):
    # x: array of 8 floats (p, v), updated in place
    y = _rk4_tuple((x[0], x[1], x[2], x[3], x[4], x[5], x[6], x[7]), u0, u1, u2, k, h, n)
    for i in range(8):
        x[i] = y[i]


@jit
def _rk4_serial(X, U, k, h, n):
    out = X.copy()
    for j in range(X.shape[0]):
        _rk4_one(out[j], U[j, 0], U[j, 1], U[j, 2], k, h, n)
    return out


@jit
def rk4_single(x, u, k, h, n):
    """One state ``x`` (8,) = [p, v], inputs ``u`` (3,); returns the advanced copy."""
    out = x.copy()
    _rk4_one(out, u[0], u[1], u[2], k, h, n)
    return out


@jit
def _rk4_serial_k(X, U, K, h, n):
    out = X.copy()
    for j in range(X.shape[0]):
        k = to_fixed_tuple(K[j], N_LUMPED)
        _rk4_one(out[j], U[j, 0], U[j, 1], U[j, 2], k, h, n)
    return out


@jit
def rk4_tau(X, TAU, LAM, K, h, n):
    """Advance states ``X`` (N, 8) under wheel torques ``TAU`` (N, n_w); returns a new array.

    ``u = Lambda tau`` per state with a fixed left-to-right summation order (the same bits for
    any N), then ``n`` RK4 steps of ``h``. ``LAM`` (M, 3, n_w) and lumped constants ``K``
    (M, n_k) are one row per state (M = N, per-env parameters) or one row for all (M = 1).
    """
    out = np.empty_like(X)
    rk4_tau_into(X, TAU, LAM, K, h, n, out)
    return out


@jit(inline=True)
def _u_of(LAM, TAU, r, j):
    """``u = Lambda tau`` of state ``j`` (parameter row ``r``), summed left to right."""
    nw = TAU.shape[1]
    u0 = LAM[r, 0, 0] * TAU[j, 0]
    u1 = LAM[r, 1, 0] * TAU[j, 0]
    u2 = LAM[r, 2, 0] * TAU[j, 0]
    for i in range(1, nw):
        u0 = u0 + LAM[r, 0, i] * TAU[j, i]
        u1 = u1 + LAM[r, 1, i] * TAU[j, i]
        u2 = u2 + LAM[r, 2, i] * TAU[j, i]
    return u0, u1, u2


@jit
def rk4_tau_into(X, TAU, LAM, K, h, n, out):
    """:func:`rk4_tau` writing the advanced states into ``out`` (N, 8)."""
    N = X.shape[0]
    per_env = LAM.shape[0] > 1
    for j in range(N):
        for i in range(8):
            out[j, i] = X[j, i]
    k = to_fixed_tuple(K[0], N_LUMPED)
    for j in range(N):
        r = j if per_env else 0
        if per_env:
            k = to_fixed_tuple(K[r], N_LUMPED)
        u0, u1, u2 = _u_of(LAM, TAU, r, j)
        _rk4_one(out[j], u0, u1, u2, k, h, n)


@jit
def vdot_tau_into(X, TAU, LAM, K, out):
    """The state derivative ``v_dot`` (N, 4) of states ``X`` (N, 8) under wheel torques
    ``TAU`` (``u = Lambda tau`` as in :func:`rk4_tau`): the generated model's ``vdot``."""
    per_env = LAM.shape[0] > 1
    k = to_fixed_tuple(K[0], N_LUMPED)
    for j in range(X.shape[0]):
        r = j if per_env else 0
        if per_env:
            k = to_fixed_tuple(K[r], N_LUMPED)
        u0, u1, u2 = _u_of(LAM, TAU, r, j)
        a = _vdot(X[j, 3], X[j, 4], X[j, 5], X[j, 6], X[j, 7], u0, u1, u2, k)
        for i in range(4):
            out[j, i] = a[i]


@jit
def drift_input(TH, V, K, f, G):
    """``v_dot = f + G u`` at states ``(theta_p, v)``: ``TH`` (N,), ``V`` (N, 4), lumped
    constants ``K`` (1 or N rows); writes ``f`` (N, 4) = v_dot(u = 0) and column ``c`` of
    ``G`` (N, 4, 3) = v_dot(u = e_c) - f (exact: v_dot is affine in u)."""
    per_env = K.shape[0] > 1
    k = to_fixed_tuple(K[0], N_LUMPED)
    for j in range(TH.shape[0]):
        if per_env:
            k = to_fixed_tuple(K[j], N_LUMPED)
        a = _vdot(TH[j], V[j, 0], V[j, 1], V[j, 2], V[j, 3], 0.0, 0.0, 0.0, k)
        for i in range(4):
            f[j, i] = a[i]
        for c in range(3):
            e0 = 1.0 if c == 0 else 0.0
            e1 = 1.0 if c == 1 else 0.0
            e2 = 1.0 if c == 2 else 0.0
            b = _vdot(TH[j], V[j, 0], V[j, 1], V[j, 2], V[j, 3], e0, e1, e2, k)
            for i in range(4):
                G[j, i, c] = b[i] - a[i]


def rk4_batch_k(X, U, K, h, n):
    """Like :func:`rk4_batch` with one row of lumped constants per state (K: (N, n_k))."""
    return _rk4_serial_k(X, U, K, h, n)


def rk4_batch(X, U, k, h, n):
    """X (N, 8) states [p, v], U (N, 3) inputs u; returns the advanced copy of X.

    (A numba ``prange`` version was measured slower on 2 shared cores and dropped.)"""
    return _rk4_serial(X, U, k, h, n)
