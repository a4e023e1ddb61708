"""The step of the built-in tasks as two compiled calls (the kernels of :mod:`_kernels` composed).

Each kernel call from Python costs about 0.1 us per argument (numba's argument typing), which
on one env is more than the arithmetic. For the five built-in tasks (their kernels have the
same signature, selected here by ``kind``) :func:`tail` runs :func:`_kernels.post_step`, the
task's observation/error kernel and :func:`_kernels.finish` in one call, and on the analytic
backend :func:`step` runs :func:`_kernels.command`, the RK4 period and :func:`tail` in one call. Composition
only: no arithmetic is written here, so the fused step and the separate calls (which run for
any other task or backend) give the same bits (``tests/envs/test_vector.py``).
"""

from __future__ import annotations

import numpy as np

from cmd_env.envs import _kernels as _k
from cmd_env.envs import balance, body_velocity, inertial_velocity, position, trajectory
from cmd_env.model import _fast
from cmd_env.model._fast import jit

#: the built-in tasks in ``kind`` order
TASKS = (balance.BalanceTask, body_velocity.BodyVelocityTask, inertial_velocity.InertialVelocityTask,
         position.PositionTask, trajectory.TrajectoryTask)
_K0, _K1, _K2, _K3, _K4 = (t.kernel for t in TASKS)


def kind_of(task_cls) -> int:
    """The ``kind`` of a built-in task class (its own kernel unchanged), else -1."""
    for i, t in enumerate(TASKS):
        if task_cls.kernel is t.kernel:
            return i
    return -1


@jit
def _task(kind, R, S, tobs, err):
    sel = np.zeros(0, dtype=np.int64)
    if kind == 0:
        _K0(R, sel, S, tobs, err)
    elif kind == 1:
        _K1(R, sel, S, tobs, err)
    elif kind == 2:
        _K2(R, sel, S, tobs, err)
    elif kind == 3:
        _K3(R, sel, S, tobs, err)
    else:
        _K4(R, sel, S, tobs, err)


@jit
def tail(kind, R, p0, v0, p, v, t, steps, C, I, tipped, offset, S, tobs, err, tau_act, low, high, last_obs, obs,
         F, B):
    """:func:`_kernels.post_step`, the task kernel, :func:`_kernels.finish`."""
    _k.post_step(p0, v0, p, v, t, steps, C, I, tipped, offset, S, F, B)
    _task(kind, R, S, tobs, err)
    _k.finish(S, tobs, err, tau_act, C, I, low, high, last_obs, obs, F, B)


@jit
def step(kind, x, clip, C, I, scale, lam_pinv, delay_buf, tau_act, X, LAM, K, Xout, R, t, steps, tipped, offset, S,
         tobs, err, low, high, last_obs, obs, F, B):
    """The whole step on the analytic backend: :func:`_kernels.command`, the RK4 period from
    ``X`` into ``Xout`` (:func:`cmd_env.model._fast.rk4_tau_into`), then :func:`tail`. Returns
    command's bad-action index (nothing is stepped then) or -1."""
    bad = _k.command(x, clip, C, I, scale, lam_pinv, delay_buf, tau_act, F, B)
    if bad >= 0:
        return bad
    _fast.rk4_tau_into(X, tau_act, LAM, K, C[_k.C_H], I[_k.I_SUBSTEPS], Xout)
    tail(kind, R, X[:, :4], X[:, 4:], Xout[:, :4], Xout[:, 4:], t, steps, C, I, tipped, offset, S, tobs, err, tau_act,
         low, high, last_obs, obs, F, B)
    return -1
