"""BodyVelocity: track piecewise-constant body-frame velocities (v_xr, v_yr, phi_dot_r)."""

from __future__ import annotations

from cmd_env.envs.tasks import PiecewiseConstantTask, V_LIMIT, W_LIMIT, register_task
from cmd_env.envs.rewards import fall_or_roll_over, tracking_reward
from cmd_env.model._fast import jit

VMAX, WMAX = V_LIMIT, W_LIMIT


class BodyVelocityTask(PiecewiseConstantTask):
    """Section V-A: drive ``(v_x, v_y, phi_dot) -> (v_xr, v_yr, phi_dot_r)``.

    Track piecewise-constant body-frame velocities ``(v_xr, v_yr, phi_dot_r)`` (paper section
    V-A). Tracking error ``(v_xr - v_x, v_yr - v_y, phi_dot_r - phi_dot)``.
    """

    name = "BodyVelocity"
    config_name = "body_velocity"
    obs_spec = (
        ("v_x_ref", "m/s", -VMAX, VMAX),
        ("v_y_ref", "m/s", -VMAX, VMAX),
        ("phi_dot_ref", "rad/s", -WMAX, WMAX),
        ("e_v_x", "m/s", -2 * VMAX, 2 * VMAX),
        ("e_v_y", "m/s", -2 * VMAX, 2 * VMAX),
        ("e_phi_dot", "rad/s", -2 * WMAX, 2 * WMAX),
    )
    error_spec = (("e_v_x", "m/s"), ("e_v_y", "m/s"), ("e_phi_dot", "rad/s"))
    # reward: alive + tracking (errors scaled by reward.track_scale) - effort - constraint - fall;
    # terminated on a fall (|theta_p| > fall_threshold) or a roll-over (cmd_env.envs.rewards)
    reward_kernel = tracking_reward
    termination_kernel = fall_or_roll_over


@jit(inline=True)
def observe_error(ref, sel, S, tobs, err):
    for q in range(S.shape[1]):
        j = q if sel.shape[0] == 0 else sel[q]
        for i in range(3):
            tobs[q, i] = ref[j, i]
            tobs[q, 3 + i] = ref[j, i] - S[3, q, i]
            err[q, i] = ref[j, i] - S[1, q, i]


BodyVelocityTask.kernel = observe_error

register_task(BodyVelocityTask)  # defines BodyVelocityEnv, BodyVelocityVectorEnv; registers cmd_env/BodyVelocity-v0
