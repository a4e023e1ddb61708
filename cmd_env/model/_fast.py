"""Compiled batched RK4 over the generated scalar kernels (numba), with a numpy fallback.

The same generated ``vdot`` code object (``_generated.vdot``, math-based) is compiled by numba;
nothing is retyped. If numba is not installed, or ``CMD_BENCH_NO_NUMBA=1`` is set, callers use
the numpy path of :mod:`cmd_env.model.integrate` instead (identical results to rounding; tested).
"""

from __future__ import annotations

import math
import os

import numpy as np

from cmd_env.model import _generated as gen

try:  # pragma: no branch
    if os.environ.get("CMD_BENCH_NO_NUMBA", "") not in ("", "0"):
        raise ImportError("disabled by CMD_BENCH_NO_NUMBA")
    import numba
except ImportError:  # numba is a dependency; the fallback keeps the package importable
    numba = None

AVAILABLE = numba is not None

if AVAILABLE:
    _vdot = numba.njit(cache=True, nogil=True)(gen.vdot)

    @numba.njit(cache=True, nogil=True)
    def _deriv(p2, p3, v0, v1, v2, v3, u0, u1, u2, k):
        c = math.cos(p2)
        s = math.sin(p2)
        a0, a1, a2, a3 = _vdot(p3, v0, v1, v2, v3, u0, u1, u2, k)
        return c * v0 - s * v1, s * v0 + c * v1, v2, v3, a0, a1, a2, a3

    @numba.njit(cache=True, nogil=True)
    def _rk4_one(x, u0, u1, u2, k, h, n):
        # x: 8 floats (p, v), updated in place
        y = np.empty(8)
        for _ in range(n):
            k1 = _deriv(x[2], x[3], x[4], x[5], x[6], x[7], u0, u1, u2, k)
            for i in range(8):
                y[i] = x[i] + 0.5 * h * k1[i]
            k2 = _deriv(y[2], y[3], y[4], y[5], y[6], y[7], u0, u1, u2, k)
            for i in range(8):
                y[i] = x[i] + 0.5 * h * k2[i]
            k3 = _deriv(y[2], y[3], y[4], y[5], y[6], y[7], u0, u1, u2, k)
            for i in range(8):
                y[i] = x[i] + h * k3[i]
            k4 = _deriv(y[2], y[3], y[4], y[5], y[6], y[7], u0, u1, u2, k)
            for i in range(8):
                x[i] = x[i] + (h / 6.0) * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i])

    @numba.njit(cache=True, nogil=True)
    def _rk4_serial(X, U, k, h, n):
        out = X.copy()
        for j in range(X.shape[0]):
            _rk4_one(out[j], U[j, 0], U[j, 1], U[j, 2], k, h, n)
        return out

    @numba.njit(cache=True, nogil=True)
    def rk4_single(x, u, k, h, n):
        out = x.copy()
        _rk4_one(out, u[0], u[1], u[2], k, h, n)
        return out

    def rk4_batch(X, U, k, h, n):
        """X (N, 8) states [p, v], U (N, 3) inputs u; returns the advanced copy of X.

        (A numba ``prange`` version was measured slower on 2 shared cores and dropped.)"""
        return _rk4_serial(X, U, k, h, n)
