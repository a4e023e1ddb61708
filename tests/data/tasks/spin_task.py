"""A task written as one file outside the package (tests/envs/test_task_registry.py).

SpinTest: the heading-rate reference steps from 0 to 0.5 rad/s at t = 1 s; the observation
appends the reference and the measured error, the tracking error is the true one. The task
owns its reward (alive + a Gaussian of the heading-rate error - the mean squared applied
torque; no constraint term) and its termination (a lean beyond 1 rad). Nothing else is
needed: ``@register_task`` registers ``cmd_env/SpinTest-v0`` (single, batched, MuJoCo
aliases), and the fused compiled step is generated from these four kernels.
"""

import math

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


@jit(inline=True)
def reward(s, w, rec, R, j):
    """``1 + exp(-(e / 0.5)^2) - 0.1 mean(tau / tau_max)^2 - 5 [terminated]``."""
    e = w.err[j, 0] / 0.5
    eff = 0.0
    for i in range(s.nw):
        a = w.tau_act[j, i] / s.tau_max
        eff += a * a
    terms = rec.reward_terms
    terms[j, 0] = 1.0
    terms[j, 1] = math.exp(-e * e)
    terms[j, 2] = -0.1 * eff / s.nw
    terms[j, 3] = 0.0
    terms[j, 4] = -5.0 if rec.terminated[j] else 0.0
    return terms[j, 0] + terms[j, 1] + terms[j, 2] + terms[j, 3] + terms[j, 4]


@jit(inline=True)
def lean_beyond_one_radian(s, w, R, j):
    return abs(w.S[0, j, 3]) > 1.0


@register_task
class SpinTestTask(Task):
    """Track a heading-rate step (0 -> 0.5 rad/s at t = 1 s)."""

    name = "SpinTest"
    defaults = {"episode_seconds": 3.0}
    obs_spec = (("phi_dot_ref", "rad/s", -10.0, 10.0), ("e_phi_dot", "rad/s", -400.0, 400.0))
    error_spec = (("e_phi_dot", "rad/s"),)
    info_columns = (("reference", 0, 1, "f"),)
    kernel = observe_error
    update_kernel = update
    reward_kernel = reward
    termination_kernel = lean_beyond_one_radian

    def __init__(self, n_envs, options, dt, horizon):
        super().__init__(n_envs, options, dt, horizon)
        self.R = np.zeros((self.n, 1))
