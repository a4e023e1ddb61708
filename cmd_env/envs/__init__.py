"""Gymnasium environments of the Collinear Mecanum Drive over the analytic and MuJoCo backends.

Importing this package registers the IDs (``cmd_env/<Task>-v0``, ``-Analytic-v0``,
``-MuJoCo-v0``; see :mod:`cmd_env.envs.registration`) so that
``gymnasium.make("cmd_env/BodyVelocity-v0")`` works after ``import cmd_env.envs``.

Batched analytic envs: ``gymnasium.make_vec(id, num_envs=N, vectorization_mode=
"vector_entry_point")`` (:mod:`cmd_env.envs.vector`) and the SB3 ``VecEnv``
:func:`cmd_env.envs.sb3.make_sb3_vec_env` (imports SB3 lazily). Documentation: docs/envs.md.
"""

from cmd_env.envs.balance import BalanceEnv, BalanceTask
from cmd_env.envs.body_velocity import BodyVelocityEnv, BodyVelocityTask
from cmd_env.envs.config import EnvConfig, make_config
from cmd_env.envs.core import CMDCore
from cmd_env.envs.env import CMDEnv, observation_table
from cmd_env.envs.inertial_velocity import InertialVelocityEnv, InertialVelocityTask
from cmd_env.envs.position import PositionEnv, PositionTask
from cmd_env.envs.registration import TASKS, env_ids, register_envs
from cmd_env.envs.trajectory import TrajectoryEnv, TrajectoryTask

register_envs()


def make_sb3_vec_env(env_id: str, n_envs: int, seed: int | None = None, **kwargs):
    """The batched SB3 VecEnv of an analytic ID (see :mod:`cmd_env.envs.sb3`)."""
    from cmd_env.envs.sb3 import make_sb3_vec_env as _make

    return _make(env_id, n_envs, seed=seed, **kwargs)


__all__ = [
    "BalanceEnv", "BalanceTask", "BodyVelocityEnv", "BodyVelocityTask", "CMDCore", "CMDEnv",
    "EnvConfig", "InertialVelocityEnv", "InertialVelocityTask", "PositionEnv", "PositionTask",
    "TASKS", "TrajectoryEnv", "TrajectoryTask", "env_ids", "make_config", "make_sb3_vec_env",
    "observation_table", "register_envs",
]
