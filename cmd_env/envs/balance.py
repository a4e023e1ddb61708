"""Balance: stay upright and hold the start pose under pushes."""

from __future__ import annotations

import numpy as np

from cmd_env.envs.env import CMDEnv
from cmd_env.envs.tasks import ALL, Task, wrap_angle, world_to_body

POS_MAX = 100.0


class BalanceTask(Task):
    """Hold ``(x, y, phi) = (0, 0, 0)`` upright; pushes are on by default (configs/envs/balance.yaml)."""

    name = "Balance"
    config_name = "balance"
    obs_spec = (
        ("e_x_body", "m", -POS_MAX, POS_MAX),
        ("e_y_body", "m", -POS_MAX, POS_MAX),
        ("e_phi", "rad", -np.pi, np.pi),
    )
    error_spec = (("e_x", "m"), ("e_y", "m"), ("e_phi", "rad"), ("theta_p", "rad"))

    def observe(self, pm, vm, sel=ALL):
        ex, ey = world_to_body(pm[:, 2], -pm[:, 0], -pm[:, 1])
        return np.stack([ex, ey, wrap_angle(-pm[:, 2])], axis=1)

    def error(self, p, v):
        return np.stack([-p[:, 0], -p[:, 1], wrap_angle(-p[:, 2]), p[:, 3]], axis=1)

    def reference_info(self):
        return {"reference": np.zeros((self.n, 3))}


class BalanceEnv(CMDEnv):
    """Stay upright and hold the start pose ``(0, 0, 0)``, under random pushes (on by
    default). Tracking error: position error (inertial frame), heading error and ``theta_p``.
    """

    task_cls = BalanceTask
