"""Balance: stay upright and hold the start pose under pushes."""

from __future__ import annotations

import numpy as np

from cmd_env.envs.tasks import POS_LIMIT, Task, register_task, world_to_body, wrap_angle
from cmd_env.envs.rewards import fall_or_roll_over, tracking_reward
from cmd_env.model._fast import jit

POS_MAX = POS_LIMIT


class BalanceTask(Task):
    """Hold ``(x, y, phi) = (0, 0, 0)`` upright; pushes are on by default (configs/envs/balance.yaml).

    Stay upright and hold the start pose ``(0, 0, 0)``, under random pushes (on by
    default). Tracking error: position error (inertial frame), heading error and ``theta_p``.
    """

    name = "Balance"
    config_name = "balance"
    obs_spec = (
        ("e_x_body", "m", -POS_MAX, POS_MAX),
        ("e_y_body", "m", -POS_MAX, POS_MAX),
        ("e_phi", "rad", -np.pi, np.pi),
    )
    error_spec = (("e_x", "m"), ("e_y", "m"), ("e_phi", "rad"), ("theta_p", "rad"))
    # reward: alive + tracking (errors scaled by reward.track_scale) - effort - constraint - fall;
    # terminated on a fall (|theta_p| > fall_threshold) or a roll-over (cmd_env.envs.rewards)
    reward_kernel = tracking_reward
    termination_kernel = fall_or_roll_over

    info_columns = (("reference", 0, 3, "f"),)

    def __init__(self, n_envs, options, dt, horizon):
        super().__init__(n_envs, options, dt, horizon)
        self.R = np.zeros((self.n, 3))  # the reference pose (0, 0, 0), reported in info


@jit(inline=True)
def observe_error(R, sel, S, tobs, err):
    ps, pm = S[0], S[2]
    for q in range(ps.shape[0]):
        ex, ey = world_to_body(pm[q, 2], -pm[q, 0], -pm[q, 1])
        tobs[q, 0] = ex
        tobs[q, 1] = ey
        tobs[q, 2] = wrap_angle(-pm[q, 2])
        err[q, 0] = -ps[q, 0]
        err[q, 1] = -ps[q, 1]
        err[q, 2] = wrap_angle(-ps[q, 2])
        err[q, 3] = ps[q, 3]


BalanceTask.kernel = observe_error

register_task(BalanceTask)  # defines BalanceEnv, BalanceVectorEnv; registers cmd_env/Balance-v0
