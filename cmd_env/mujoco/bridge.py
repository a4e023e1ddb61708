"""State bridge between the analytic model ``(p, v)`` and MuJoCo's ``(qpos, qvel)``.

Analytic: ``p = [x, y, phi, theta_p]``, ``v = [v_x, v_y, phi_dot, theta_p_dot]`` (body frame B).
MuJoCo (see :mod:`cmd_env.mujoco.builder`): free joint of the pendulum (position of B, orientation
``Rz(phi) Rx(theta_p)``), wheel hinges ``q_i = theta_i - theta_p`` (relative to the pendulum),
roller hinges ``Omega_{i,k}``.

Analytic -> MuJoCo fills the coordinates the analytic state does not have so that the robot is
consistent with rolling without slip: wheel rates from eq (8) (``theta_dot = J v``, minus
``theta_p_dot`` for the hinge), every roller of wheel ``i`` spinning at eq (7)'s
``v_x / (b sin alpha_i)`` (``b`` the roller radius at the contact), and the axle height from the
roller envelope at the current absolute wheel angles (wheel and roller angles are kept, so the
roller phase carries over). MuJoCo -> analytic reads the yaw from the axle direction and the pitch
from the pendulum's rotation about the axle; it is exact when the axle is level (no roll) and
ignores the heave/roll the analytic model does not have (read them with
:func:`roll_from_qpos`, ``MujocoCMD.roll()``/``tipped()`` and ``sensors.base_height()``).
"""

from __future__ import annotations

import functools
import math

import numpy as np

from cmd_env.model.kinematics import body_to_inertial, inertial_to_body, inverse_kinematics, roller_rates
from cmd_env.model.validation import check_last_dim

import mujoco


def quat_from_yaw_pitch(phi: float, theta: float) -> np.ndarray:
    """Quaternion (w, x, y, z) of ``Rz(phi) Rx(theta)``."""
    cz, sz = math.cos(phi / 2), math.sin(phi / 2)
    cx, sx = math.cos(theta / 2), math.sin(theta / 2)
    # q_z * q_x
    return np.array([cz * cx, cz * sx, sz * sx, sz * cx])


def pendulum_angular_qvel(theta: float, phi_dot: float, theta_dot: float) -> tuple[float, float, float]:
    """The free joint's angular velocity ``phi_dot e_z + theta_dot p_x`` in the pendulum frame
    (MuJoCo's ``qvel[d + 3 : d + 6]``) at pitch ``theta``."""
    return theta_dot, phi_dot * math.sin(theta), phi_dot * math.cos(theta)


def yaw_pitch_roll_from_mat(R: np.ndarray) -> tuple[float, float, float]:
    """(phi, theta_p, roll) of a pendulum orientation ``R`` (3x3, body axes in columns).

    ``phi`` is the heading of the axle ``R[:, 0]`` projected on the floor; ``theta_p`` the
    rotation of the pendulum about the axle, measured after removing the yaw; ``roll`` the tilt
    of the axle out of the floor plane. Exact for ``roll = 0`` and every ``theta_p``.
    """
    phi = math.atan2(R[1, 0], R[0, 0])
    c, s = math.cos(phi), math.sin(phi)
    # R' = Rz(-phi) R
    r11 = -s * R[0, 1] + c * R[1, 1]
    r21 = R[2, 1]
    theta = math.atan2(r21, r11)
    roll = math.asin(max(-1.0, min(1.0, R[2, 0])))
    return phi, theta, roll


def pose_to_qpos(built, qpos: np.ndarray, p, geometries=None, z_offset: float = 0.0) -> None:
    """Write the analytic pose ``p`` into ``qpos`` in place (wheel/roller angles kept).

    The axle height is the roller envelope at the current wheel angles plus ``z_offset``
    (negative: the static contact penetration, measured by :class:`MujocoCMD`).
    """
    idx = built.index
    p = check_last_dim(p, 4, "p", finite=True)
    x, y, phi, theta = p.tolist()  # (Python floats)
    r = idx.root_qpos
    # absolute wheel angles theta_i = q_i + theta_p are kept; re-express relative to new pitch
    old_theta = _pitch_from_qpos(qpos, r)
    theta_abs = qpos[idx.wheel_qpos] + old_theta
    qpos[idx.wheel_qpos] = theta_abs - theta
    z = _axle_height(built, theta_abs, geometries) + z_offset
    qpos[r : r + 3] = (x, y, z)
    qpos[r + 3 : r + 7] = quat_from_yaw_pitch(phi, theta)
    qpos[idx.susp_qpos] = 0.0  # suspension (if any) at its preloaded rest deflection


def _pitch_from_qpos(qpos, r) -> float:
    R = np.zeros(9)
    mujoco.mju_quat2Mat(R, np.asarray(qpos[r + 3 : r + 7], dtype=float))
    return yaw_pitch_roll_from_mat(R.reshape(3, 3))[1]


def _axle_height(built, theta_abs, geometries=None) -> float:
    opt = getattr(built, "options", None)
    if opt is not None and opt.wheel_contacts == "centred":
        return float(built.params.r_w)  # the tread sphere: the wheel is round
    geos = geometries or _roller_geometries(built)
    return _envelope_height(tuple(geos), tuple(theta_abs.tolist()))


def _roller_geometries(built):
    from cmd_env.mujoco.builder import roller_geometries

    return roller_geometries(built)


@functools.lru_cache(maxsize=1024)
def _envelope_height(geos: tuple, theta_abs: tuple) -> float:
    """The highest roller envelope of the wheels at absolute wheel angles ``theta_abs``: roller
    ``k`` is at ``beta = theta + psi_k`` from the bottom. Memoised (a pure function of frozen
    geometries and angles: the same value, ~0.2 ms saved per call -- every env reset starts at
    the same wheel angles)."""
    hs = [g.wheel_height(t) for g, t in zip(geos, theta_abs)]
    return float(np.max(hs))


def state_to_qpos_qvel(built, qpos: np.ndarray, qvel: np.ndarray, p, v, geometries=None,
                       z_offset: float = 0.0) -> None:
    """Write analytic ``(p, v)`` into ``qpos``/``qvel`` in place (see module docstring)."""
    idx, prm = built.index, built.params
    v = check_last_dim(v, 4, "v", finite=True)
    pose_to_qpos(built, qpos, p, geometries, z_offset)
    phi, theta = float(p[2]), float(p[3])
    vx, vy, phid, thd = v.tolist()  # (Python floats)
    d = idx.root_dof
    xd, yd = body_to_inertial(phi, vx, vy)
    qvel[d : d + 3] = (xd, yd, 0.0)
    qvel[d + 3 : d + 6] = pendulum_angular_qvel(theta, phid, thd)
    body_vel = np.array([vx, vy, phid])
    qvel[idx.wheel_dof] = inverse_kinematics(body_vel, prm) - thd  # eq (8), relative to the body
    qvel[idx.susp_dof] = 0.0
    if not idx.roller_dof.size:
        return  # (no roller joints: rollers="jointless")
    geos = geometries or _roller_geometries(built)
    # eq (7) at the roller's own radius b at the contact: roller_rates uses r_r, and b = r_r for
    # the barrels (default), b = the sphere radius for roller_shape="sphere"
    omega = roller_rates(body_vel, prm)
    for i in range(prm.n_w):
        qvel[idx.roller_dof[i]] = omega[i] * (prm.r_r / geos[i].b)


def qpos_qvel_to_state(built, qpos: np.ndarray, qvel: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Analytic ``(p (4,), v (4,))`` from MuJoCo ``qpos``/``qvel``."""
    idx = built.index
    r, d = idx.root_qpos, idx.root_dof
    R = np.zeros(9)
    mujoco.mju_quat2Mat(R, np.asarray(qpos[r + 3 : r + 7], dtype=float))
    R = R.reshape(3, 3)
    phi, theta, _ = yaw_pitch_roll_from_mat(R)
    vx, vy = inertial_to_body(phi, float(qvel[d]), float(qvel[d + 1]))
    w_world = R @ np.asarray(qvel[d + 3 : d + 6], dtype=float)
    axle = R[:, 0]
    p = np.array([qpos[r], qpos[r + 1], phi, theta])
    v = np.array([vx, vy, w_world[2], float(w_world @ axle)])
    return p, v


def body_frame_acceleration(phi, v_x, v_y, phi_dot, x_ddot, y_ddot, alpha_world_z, alpha_x):
    """``(v_x_dot, v_y_dot, phi_ddot, theta_p_ddot)`` from the free joint's accelerations: the world
    linear acceleration ``(x_ddot, y_ddot)`` of B, the angular acceleration ``alpha`` (its world
    z component ``(R alpha)_z`` and its local x component, about the axle) and the state's
    ``phi``, ``v_x``, ``v_y``, ``phi_dot``; ``c, s = cos, sin phi``: ``v_x_dot = c x_ddot + s
    y_ddot + phi_dot v_y``, ``v_y_dot = -s x_ddot + c y_ddot - phi_dot v_x``. Exact for zero roll,
    like :func:`qpos_qvel_to_state` (``MujocoCMD.body_acceleration``; compiled in its read-out)."""
    c, s = np.cos(phi), np.sin(phi)
    return c * x_ddot + s * y_ddot + phi_dot * v_y, -s * x_ddot + c * y_ddot - phi_dot * v_x, alpha_world_z, alpha_x


def roll_from_qpos(built, qpos: np.ndarray) -> float:
    """Roll of the pendulum in ``qpos`` [rad]: the tilt of the axle out of the floor plane.

    Positive when the ``+b_x`` end of the axle is higher. The analytic state has no roll, so
    :func:`qpos_qvel_to_state` drops it; a robot that tips over sideways shows it here.
    """
    r = built.index.root_qpos
    R = np.zeros(9)
    mujoco.mju_quat2Mat(R, np.asarray(qpos[r + 3 : r + 7], dtype=float))
    return float(yaw_pitch_roll_from_mat(R.reshape(3, 3))[2])


def set_analytic_pose(built, data, p, v=None, z_offset: float | None = None) -> None:
    """Draw an analytic state through the visual model: write ``(p, v)`` and ``mj_forward``.

    No stepping. ``v`` defaults to rest. ``built`` is a :class:`BuiltModel` (``MujocoCMD.built``)
    or a :class:`MujocoCMD` (then its measured contact penetration is used for the height).
    """
    if z_offset is None:
        z_offset = float(getattr(built, "z_offset", 0.0))
    built = getattr(built, "built", built)
    v = np.zeros(4) if v is None else v
    state_to_qpos_qvel(built, data.qpos, data.qvel, p, v, z_offset=z_offset)
    mujoco.mj_forward(built.model, data)
