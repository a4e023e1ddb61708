"""A task written as one file outside the package (tests/envs/test_task_registry.py).

SpinTest: the heading-rate reference steps from 0 to 0.5 rad/s at t = 1 s; the observation
appends the reference and the measured error, the tracking error is the true one. Nothing
else is needed: ``@register_task`` registers ``cmd_env/SpinTest-v0`` (single, batched,
MuJoCo aliases), and the fused compiled step is generated from these kernels.
"""

import numpy as np

from cmd_env.envs.tasks import Task, register_task
from cmd_env.model._fast import jit


@jit(inline=True)
def update(R, sel, t):
    all_envs = sel.shape[0] == 0
    n = t.shape[0] if all_envs else sel.shape[0]
    for q in range(n):
        j = q if all_envs else sel[q]
        R[j, 0] = 0.5 if t[j] >= 1.0 - 1e-9 else 0.0


@jit(inline=True)
def observe_error(R, sel, S, tobs, err):
    for q in range(S.shape[1]):
        j = q if sel.shape[0] == 0 else sel[q]
        tobs[q, 0] = R[j, 0]
        tobs[q, 1] = R[j, 0] - S[3, q, 2]
        err[q, 0] = R[j, 0] - S[1, q, 2]


@register_task
class SpinTestTask(Task):
    """Track a heading-rate step (0 -> 0.5 rad/s at t = 1 s)."""

    name = "SpinTest"
    defaults = {"episode_seconds": 3.0, "reward": {"track_scale": [0.5]}}
    obs_spec = (("phi_dot_ref", "rad/s", -10.0, 10.0), ("e_phi_dot", "rad/s", -400.0, 400.0))
    error_spec = (("e_phi_dot", "rad/s"),)
    info_columns = (("reference", 0, 1, "f"),)
    kernel = observe_error
    update_kernel = update

    def __init__(self, n_envs, options, dt, horizon):
        super().__init__(n_envs, options, dt, horizon)
        self.R = np.zeros((self.n, 1))
