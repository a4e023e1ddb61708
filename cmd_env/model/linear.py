"""Linearisation of the reduced model (eq 32) by complex-step differentiation of ``rhs_u``.

Complex-step derivatives are exact to machine precision (no subtractive cancellation), and
they differentiate the one generated model -- no second copy of the equations.
"""

from __future__ import annotations

import numpy as np

from cmd_env.model.dynamics import rhs_u
from cmd_env.model.params import CMDParams

_H = 1e-30


def state_derivative(x, u, params: CMDParams):
    """x_dot for the state ``x = [p, v]`` (..., 8) and input ``u`` (..., 3)."""
    pd, vd = rhs_u(x[..., :4], x[..., 4:], u, params)
    return np.concatenate([pd, vd], axis=-1)


def jacobians(x0, u0, params: CMDParams):
    """(A, B) = (d x_dot / d x, d x_dot / d u) at (x0, u0); shapes (8, 8), (8, 3)."""
    x0 = np.asarray(x0, dtype=complex)
    u0 = np.asarray(u0, dtype=complex)
    A = np.empty((8, 8))
    B = np.empty((8, 3))
    for j in range(8):
        dx = x0.copy()
        dx[j] += 1j * _H
        A[:, j] = state_derivative(dx, u0, params).imag / _H
    for j in range(3):
        du = u0.copy()
        du[j] += 1j * _H
        B[:, j] = state_derivative(x0, du, params).imag / _H
    return A, B


def linearize(params: CMDParams, theta_p: float = 0.0):
    """(A 8x8, B 8x3) about the equilibrium at rest with lean ``theta_p`` (0: upright)."""
    x0 = np.zeros(8)
    x0[3] = theta_p
    return jacobians(x0, np.zeros(3), params)
