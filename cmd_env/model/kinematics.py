"""Kinematics of the CMD (paper section II, with the sign convention of ``params``).

All functions are batched over leading axes.
"""

from __future__ import annotations

import numpy as np

from cmd_env.model.params import CMDParams
from cmd_env.model.validation import check_last_dim


def body_to_inertial(phi, v_x, v_y):
    """(x_dot, y_dot) of B from body velocities; ``phi`` the heading."""
    c, s = np.cos(phi), np.sin(phi)
    return c * v_x - s * v_y, s * v_x + c * v_y


def inertial_to_body(phi, x_dot, y_dot):
    """(v_x, v_y) from inertial velocities (eq 88)."""
    c, s = np.cos(phi), np.sin(phi)
    return c * x_dot + s * y_dot, -s * x_dot + c * y_dot


def inverse_kinematics(body_vel, params: CMDParams) -> np.ndarray:
    """Wheel rates ``theta_dot`` (..., n_w) from body velocities (v_x, v_y, phi_dot) (..., 3).

    ``theta_i_dot = -(v_x cot(alpha_i) + v_y + l_i phi_dot) / r_w`` -- eq (8) with the sign
    that agrees with the paper's Lambda (see ``cmd_env.model.params``).
    """
    body_vel = check_last_dim(body_vel, 3, "body_vel")
    return body_vel @ params.kinematic_matrix.T


def forward_kinematics(wheel_rates, params: CMDParams) -> np.ndarray:
    """Body velocities (..., 3) from wheel rates (..., n_w) by least squares.

    Exact inverse of :func:`inverse_kinematics` on its range; for ``n_w > 3`` inconsistent
    wheel rates (slip) are projected onto the nearest consistent motion.
    """
    wheel_rates = check_last_dim(wheel_rates, params.n_w, "wheel_rates")
    return wheel_rates @ _fk_matrix(params).T


def _fk_matrix(params: CMDParams) -> np.ndarray:
    return np.linalg.pinv(params.kinematic_matrix)


def inertial_inverse_kinematics(phi, inertial_vel, params: CMDParams) -> np.ndarray:
    """Wheel rates from inertial velocities (x_dot, y_dot, phi_dot) at heading ``phi``."""
    inertial_vel = check_last_dim(inertial_vel, 3, "inertial_vel")
    vx, vy = inertial_to_body(phi, inertial_vel[..., 0], inertial_vel[..., 1])
    return inverse_kinematics(np.stack([vx, vy, inertial_vel[..., 2]], axis=-1), params)


def roller_rates(body_vel, params: CMDParams) -> np.ndarray:
    """Roller spin rates ``Omega_dot`` (..., n_w) about ``r_i`` from body velocities (eq 7).

    No slip across the roller gives ``Omega_i_dot = v_x / (r_r sin(alpha_i))``: the contact
    point of the wheel moves perpendicular to the roller axis with speed ``|v_x / sin(alpha_i)|``.
    """
    body_vel = check_last_dim(body_vel, 3, "body_vel")
    return body_vel[..., :1] / (params.r_r * np.sin(params.alpha_arr))
