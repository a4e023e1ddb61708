"""Calibration of the roller friction ``k_vr`` from measured or reference trajectories.

The v_x row of ``M v_dot + C v + G - F v = B tau`` is affine in ``k_vr`` (every friction model
is linear in its coefficients), so the least-squares ``k_vr`` has a closed form: with
``r(k) = r_0 + k r_1`` the residual of the v_x row, ``k* = -<r_0, r_1> / <r_1, r_1>``.
"""

from __future__ import annotations

import numpy as np

from cmd_env.errors import InfeasibleError
from cmd_env.model import CMDParams, inverse_dynamics
from cmd_env.model.validation import check_last_dim


def _vx_residual(p, v, v_dot, tau, params):
    return inverse_dynamics(p, v, v_dot, params)[..., 0] - (tau @ params.B.T)[..., 0]


def calibrate_k_vr(p, v, v_dot, tau, params: CMDParams) -> tuple[float, float]:
    """Least-squares ``k_vr`` for the v_x row; returns ``(k_vr, rms residual after fit)``.

    Arrays: ``p, v, v_dot`` (n, 4), ``tau`` (n, n_w). The friction model of ``params`` is kept.
    """
    p = check_last_dim(p, 4, "p", finite=True)
    v = check_last_dim(v, 4, "v", finite=True)
    v_dot = check_last_dim(v_dot, 4, "v_dot", finite=True)
    tau = check_last_dim(tau, params.n_w, "tau", finite=True)
    r0 = _vx_residual(p, v, v_dot, tau, params.replace(k_vr=0.0))
    r1 = _vx_residual(p, v, v_dot, tau, params.replace(k_vr=1.0)) - r0
    den = float(np.sum(r1 * r1))
    if den <= 1e-12 * max(1.0, float(np.sum(r0 * r0))):
        raise InfeasibleError("calibrate_k_vr: the trajectories have no v_x motion (v_x ~ 0)")
    k = max(0.0, -float(np.sum(r0 * r1)) / den)
    res = r0 + k * r1
    return k, float(np.sqrt(np.mean(res**2)))
