"""InertialVelocity: track piecewise-constant inertial velocities (x_dot_r, y_dot_r, phi_dot_r)."""

from __future__ import annotations

import numpy as np

from cmd_env.envs.tasks import PiecewiseConstantTask, V_LIMIT, W_LIMIT, body_to_inertial, register_task, world_to_body
from cmd_env.envs.rewards import fall_or_roll_over, tracking_reward
from cmd_env.model._fast import jit

VMAX, WMAX = V_LIMIT, W_LIMIT


class InertialVelocityTask(PiecewiseConstantTask):
    """Section V-B: drive ``(x_dot, y_dot, phi_dot) -> (x_dot_r, y_dot_r, phi_dot_r)``.

    With ``phi_dot_r != 0`` exact tracking is infeasible (Remark 4): a small limit cycle remains.

    Track piecewise-constant inertial velocities ``(x_dot_r, y_dot_r, phi_dot_r)`` (paper section
    V-B; with ``phi_dot_r != 0`` exact tracking is impossible, Remark 4). Tracking error in E.
    """

    name = "InertialVelocity"
    config_name = "inertial_velocity"
    obs_spec = (
        ("x_dot_ref", "m/s", -VMAX, VMAX),
        ("y_dot_ref", "m/s", -VMAX, VMAX),
        ("phi_dot_ref", "rad/s", -WMAX, WMAX),
        ("sin_phi", "-", -1.0, 1.0),
        ("cos_phi", "-", -1.0, 1.0),
        ("e_x_dot_body", "m/s", -2 * VMAX, 2 * VMAX),
        ("e_y_dot_body", "m/s", -2 * VMAX, 2 * VMAX),
        ("e_phi_dot", "rad/s", -2 * WMAX, 2 * WMAX),
    )
    error_spec = (("e_x_dot", "m/s"), ("e_y_dot", "m/s"), ("e_phi_dot", "rad/s"))
    # reward: alive + tracking (errors scaled by reward.track_scale) - effort - constraint - fall;
    # terminated on a fall (|theta_p| > fall_threshold) or a roll-over (cmd_env.envs.rewards)
    reward_kernel = tracking_reward
    termination_kernel = fall_or_roll_over



@jit(inline=True)
def _err_inertial(p, v, ref, q, j):
    xd, yd = body_to_inertial(p[q, 2], v[q, 0], v[q, 1])
    return ref[j, 0] - xd, ref[j, 1] - yd, ref[j, 2] - v[q, 2]


@jit(inline=True)
def observe_error(ref, sel, S, tobs, err):
    ps, vs, pm, vm = S[0], S[1], S[2], S[3]
    for q in range(ps.shape[0]):
        j = q if sel.shape[0] == 0 else sel[q]
        ex, ey, ew = _err_inertial(pm, vm, ref, q, j)
        bx, by = world_to_body(pm[q, 2], ex, ey)
        phi = pm[q, 2]
        for i in range(3):
            tobs[q, i] = ref[j, i]
        tobs[q, 3] = np.sin(phi)
        tobs[q, 4] = np.cos(phi)
        tobs[q, 5] = bx
        tobs[q, 6] = by
        tobs[q, 7] = ew
        err[q, 0], err[q, 1], err[q, 2] = _err_inertial(ps, vs, ref, q, j)


InertialVelocityTask.kernel = observe_error

register_task(InertialVelocityTask)  # defines InertialVelocityEnv, InertialVelocityVectorEnv; registers cmd_env/InertialVelocity-v0
