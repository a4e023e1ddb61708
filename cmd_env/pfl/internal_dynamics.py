"""The internal dynamics of the partially linearised CMD (eqs 63-72), with the chain rule.

With ``z = T(x)`` (eq 61), ``z_6 = v_y - g~_6(theta_p) . (v_x, phi_dot, theta_p_dot)``, so

    z6_dot = v_y_dot - theta_p_dot * (d g~_6 / d theta_p) . (v_x, phi_dot, theta_p_dot)
             - g~_6 . w,

and with ``v_y_dot = f_vy(x, w) = f_6 - g~_6 . f_(5,7,8) + g~_6 . w`` (eq 77) the input cancels:

    z6_dot = f_6 - g~_6 . f_(5,7,8) - theta_p_dot * (d g~_6 / d theta_p) . (v_x, phi_dot, theta_p_dot).

The paper's eqs (64) and (70) print the ``d g~/d x_4`` terms without the factor
``theta_p_dot = x_8`` (and (64) writes ``d g~_62`` for ``d g~_61``). ``d g~_6/d theta_p`` is
computed by complex-step differentiation through the model (exact to machine precision).
"""

from __future__ import annotations

import numpy as np

from cmd_env.model.dynamics import kinematics_rhs
from cmd_env.model.params import CMDParams
from cmd_env.pfl.core import RCOND, _split_x, check_w, f_vy, g_tilde6, inverse_state_transform

_H = 1e-30
_ROWS = (0, 2, 3)


def dg_tilde6_dtheta(theta_p, params: CMDParams, rcond: float = RCOND) -> np.ndarray:
    """``d g~_6 / d theta_p`` (..., 3); ``g~_6`` depends on ``theta_p`` only."""
    th = np.asarray(theta_p, dtype=float)
    p = np.zeros(th.shape + (4,), dtype=complex)
    p[..., 3] = th + 1j * _H
    return g_tilde6(p, np.zeros(4, dtype=complex), params, rcond).imag / _H


def z6_dot(x, params: CMDParams, w=None, rcond: float = RCOND) -> np.ndarray:
    """``z6_dot`` (...,) at state ``x = [p, v]``; independent of ``w`` (given for checking)."""
    x, p, v = _split_x(x)
    w = np.zeros(3) if w is None else check_w(w)
    g6 = g_tilde6(p, v, params, rcond)
    dg6 = dg_tilde6_dtheta(p[..., 3], params, rcond)
    vr = v[..., _ROWS]
    return (
        f_vy(p, v, w, params, rcond)
        - v[..., 3] * np.einsum("...k,...k->...", dg6, vr)
        - np.einsum("...k,...k->...", g6, w)
    )


def z_dynamics(z, w, params: CMDParams, rcond: float = RCOND) -> np.ndarray:
    """``z_dot`` (..., 8) of eqs (65)-(72): kinematics, ``z5_dot = w1``, ``z6_dot`` (internal),
    ``z7_dot = w2``, ``z8_dot = w3``."""
    z, _, _ = _split_x(z)
    w = check_w(w)
    x = inverse_state_transform(z, params, rcond)
    zd = np.empty(np.broadcast_shapes(z.shape, w.shape[:-1] + (8,)))
    zd[..., :4] = kinematics_rhs(x[..., :4], x[..., 4:])
    zd[..., 4] = w[..., 0]
    zd[..., 5] = z6_dot(x, params, w, rcond)
    zd[..., 6] = w[..., 1]
    zd[..., 7] = w[..., 2]
    return zd
