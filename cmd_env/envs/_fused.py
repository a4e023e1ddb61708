"""The step of the built-in tasks as one compiled call (the kernels of :mod:`_kernels` composed).

Each kernel call from Python costs about 0.1 us per argument (numba's argument typing), which
on one env is more than the arithmetic. For the five built-in tasks (their kernels have the
same signature, selected here by ``kind``) :func:`tail` runs :func:`_kernels.post_step`, the
task's reference update and observation/error kernels and :func:`_kernels.finish` in one call,
and on the analytic backend :func:`step` runs :func:`_kernels.command`, the RK4 period and the
tail in one call. Composition
only: no arithmetic is written here, so the fused step and the separate calls (which run for
any other task or backend) give the same bits (``tests/envs/test_kernels.py``).
"""

from __future__ import annotations

import numpy as np

from cmd_env.envs import _kernels as _k
from cmd_env.envs import balance, body_velocity, inertial_velocity, position, trajectory
from cmd_env.envs.tasks import NO_INDEX
from cmd_env.model import _fast
from cmd_env.model._fast import jit

#: the built-in tasks in ``kind`` order
TASKS = (balance.BalanceTask, body_velocity.BodyVelocityTask, inertial_velocity.InertialVelocityTask,
         position.PositionTask, trajectory.TrajectoryTask)
_K0, _K1, _K2, _K3, _K4 = (t.kernel for t in TASKS)
_U0, _U1, _U2, _U3, _U4 = (t.update_kernel for t in TASKS)
_ALL = NO_INDEX  # the kernels' "every env" selector (a constant of the compiled code)


def kind_of(task_cls) -> int:
    """The ``kind`` of a built-in task class or a subclass that changes neither its kernels
    nor the methods that call them (``update``, ``observe_error``), else -1 (the separate path
    runs the subclass's own code)."""
    for i, t in enumerate(TASKS):
        if (task_cls.kernel is t.kernel and task_cls.update_kernel is t.update_kernel
                and task_cls.update is t.update and task_cls.observe_error is t.observe_error
                and len(task_cls.obs_spec) == len(t.obs_spec) and len(task_cls.error_spec) == len(t.error_spec)):
            return i
    return -1


@jit(inline=True)
def _task(kind, R, sel, t, S, tobs, err):
    """The task's reference update of envs ``sel`` at the times ``t``, then its
    observation/error (the state rows of ``S`` are those envs')."""
    if kind == 0:
        _U0(R, sel, t)
        _K0(R, sel, S, tobs, err)
    elif kind == 1:
        _U1(R, sel, t)
        _K1(R, sel, S, tobs, err)
    elif kind == 2:
        _U2(R, sel, t)
        _K2(R, sel, S, tobs, err)
    elif kind == 3:
        _U3(R, sel, t)
        _K3(R, sel, S, tobs, err)
    else:
        _U4(R, sel, t)
        _K4(R, sel, S, tobs, err)


@jit(inline=True)
def _tail(kind, R, p0, v0, p, v, D, E, C, J, t, steps, tipped, offset, S, tobs, err, tau_act, low, high, last_obs, obs,
          F, B, rcols):
    _k.post_step(p0, v0, p, v, D, E, t, steps, C, J, tipped, offset, S, F, B)
    _task(kind, R, _ALL, t, S, tobs, err)
    _k.finish(S, tobs, err, tau_act, C, J, low, high, last_obs, obs, F, B, R, rcols)


@jit
def tail(W, J, R, p0, v0, p, v, D, E, obs, F, B):
    """After the backend step: :func:`_kernels.post_step`, the task kernel, :func:`_kernels.finish`
    on the workspace ``W``, ``J`` (:func:`_kernels.views`)."""
    C, scale, lam_pinv, delay_buf, tau_act, t, S, tobs, err, offset, low, high, last_obs, steps, tipped, rcols = (
        _k.views(W, J))
    _tail(J[_k.I_KIND], R, p0, v0, p, v, D, E, C, J, t, steps, tipped, offset, S, tobs, err, tau_act, low, high,
          last_obs, obs, F, B, rcols)


@jit
def step(x, W, J, X, LAM, K, R, Xout, obs, F, B):
    """The whole step on the analytic backend: :func:`_kernels.command`, the RK4 period from
    ``X`` into ``Xout`` (:func:`cmd_env.model._fast.rk4_tau_into`), the state derivative at
    the end (:func:`cmd_env.model._fast.vdot_tau_into`), then the tail. Returns
    command's bad-action index (nothing is stepped then) or -1."""
    C, scale, lam_pinv, delay_buf, tau_act, t, S, tobs, err, offset, low, high, last_obs, steps, tipped, rcols = (
        _k.views(W, J))
    bad = _k.command(x, J[_k.I_CLIP] != 0, C, J, scale, lam_pinv, delay_buf, tau_act, F, B)
    if bad >= 0:
        return bad
    _fast.rk4_tau_into(X, tau_act, LAM, K, C[_k.C_H], J[_k.I_SUBSTEPS], Xout)
    D = np.empty((X.shape[0], 4))
    _fast.vdot_tau_into(Xout, tau_act, LAM, K, D)  # the state derivative at the end of the step
    _tail(J[_k.I_KIND], R, X[:, :4], X[:, 4:], Xout[:, :4], Xout[:, 4:], D, D, C, J, t, steps, tipped, offset, S, tobs,
          err, tau_act, low, high, last_obs, obs, F, B, rcols)
    return -1


@jit
def reset_observe(W, J, R, idx, P, V, obs):
    """The first observation of envs ``idx`` after a reset to states ``P``, ``V`` (len(idx), 4):
    the measured state (with the offsets the caller put in the workspace), the task's
    reference update and observation kernels on ``idx``, :func:`_kernels.observe`; the
    observations go to ``obs`` and the workspace's ``last_obs``."""
    C, scale, lam_pinv, delay_buf, tau_act, t, S, tobs, err, offset, low, high, last_obs, steps, tipped, rcols = (
        _k.views(W, J))
    m = idx.shape[0]
    Sm = np.empty((4, m, 4))
    off = np.empty((m, 8))
    for q in range(m):
        for i in range(4):
            Sm[0, q, i] = P[q, i]
            Sm[1, q, i] = V[q, i]
        for i in range(8):
            off[q, i] = offset[idx[q], i]
    _k.measure(Sm, J, off)
    tm = np.zeros((m, tobs.shape[1]))
    em = np.empty((m, err.shape[1]))
    _task(J[_k.I_KIND], R, idx, t, Sm, tm, em)
    _k.observe(Sm, tm, J, low, high, obs)
    for q in range(m):
        for i in range(obs.shape[1]):
            last_obs[idx[q], i] = obs[q, i]
