"""InertialVelocity: track piecewise-constant inertial velocities (x_dot_r, y_dot_r, phi_dot_r)."""

from __future__ import annotations

import numpy as np

from cmd_env.envs.env import CMDEnv
from cmd_env.envs.tasks import ALL, PiecewiseConstantTask, world_to_body
from cmd_env.model import body_to_inertial

VMAX, WMAX = 50.0, 200.0


class InertialVelocityTask(PiecewiseConstantTask):
    """Section V-B: drive ``(x_dot, y_dot, phi_dot) -> (x_dot_r, y_dot_r, phi_dot_r)``.

    With ``phi_dot_r != 0`` exact tracking is infeasible (Remark 4): a small limit cycle remains.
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

    @staticmethod
    def _err_inertial(p, v, ref):
        xd, yd = body_to_inertial(p[:, 2], v[:, 0], v[:, 1])
        return ref[:, 0] - xd, ref[:, 1] - yd, ref[:, 2] - v[:, 2]

    def observe(self, pm, vm, sel=ALL):
        ref = self.ref[sel]
        ex, ey, ew = self._err_inertial(pm, vm, ref)
        bx, by = world_to_body(pm[:, 2], ex, ey)
        phi = pm[:, 2]
        return np.concatenate([ref, np.stack([np.sin(phi), np.cos(phi), bx, by, ew], axis=1)], axis=1)

    def error(self, p, v):
        return np.stack(self._err_inertial(p, v, self.ref), axis=1)


class InertialVelocityEnv(CMDEnv):
    """Track piecewise-constant inertial velocities ``(x_dot_r, y_dot_r, phi_dot_r)`` (paper section
    V-B; with ``phi_dot_r != 0`` exact tracking is impossible, Remark 4). Tracking error in E.
    """

    task_cls = InertialVelocityTask
