"""Gymnasium environments of the Collinear Mecanum Drive over the analytic and MuJoCo backends.

Importing this package registers the IDs (``cmd_env/<Task>-v0``, ``-Analytic-v0``,
``-MuJoCo-v0``; see :mod:`cmd_env.envs.registration`) so that
``gymnasium.make("cmd_env/BodyVelocity-v0")`` works after ``import cmd_env.envs`` (or after
``import cmd_env`` once gymnasium is imported). The registration is cheap: the env classes
below are imported on first access (they import numba).

Batched analytic envs: ``gymnasium.make_vec(id, num_envs=N, vectorization_mode=
"vector_entry_point")`` (:mod:`cmd_env.envs.vector`) and the SB3 ``VecEnv``
:func:`cmd_env.envs.sb3.make_sb3_vec_env` (imports SB3 lazily). Every env exposes its
constraint bounds as ``constraint_spec`` (:mod:`cmd_env.envs.constraints`). Documentation:
docs/envs.md.
"""

from __future__ import annotations

import importlib

from cmd_env.envs.registration import env_ids, register_envs

register_envs()

_LAZY = {
    "BalanceEnv": "balance", "BalanceTask": "balance",
    "BodyVelocityEnv": "body_velocity", "BodyVelocityTask": "body_velocity",
    "InertialVelocityEnv": "inertial_velocity", "InertialVelocityTask": "inertial_velocity",
    "PositionEnv": "position", "PositionTask": "position",
    "TrajectoryEnv": "trajectory", "TrajectoryTask": "trajectory",
    "EnvConfig": "config", "make_config": "config",
    "CMDCore": "core", "CMDEnv": "env", "observation_table": "env",
    "ConstraintSpec": "constraints", "TASKS": "registration",
}


def __getattr__(name):
    if name in _LAZY:
        return getattr(importlib.import_module(f"cmd_env.envs.{_LAZY[name]}"), name)
    raise AttributeError(f"module 'cmd_env.envs' has no attribute {name!r}")


def make_sb3_vec_env(env_id: str, n_envs: int, seed: int | None = None, **kwargs):
    """The batched SB3 VecEnv of an analytic ID (see :mod:`cmd_env.envs.sb3`)."""
    from cmd_env.envs.sb3 import make_sb3_vec_env as _make

    return _make(env_id, n_envs, seed=seed, **kwargs)


__all__ = sorted(_LAZY) + ["env_ids", "make_sb3_vec_env", "register_envs"]
