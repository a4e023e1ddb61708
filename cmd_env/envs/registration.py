"""Gymnasium registration of every task x backend (versioned IDs in the ``cmd_env`` namespace).

IDs (all ``-v0``):

* ``cmd_env/<Task>-v0`` -- backend chosen by the ``backend`` kwarg (default ``"analytic"``);
  has a ``vector_entry_point`` (batched analytic env) for ``gymnasium.make_vec``.
* ``cmd_env/<Task>-Analytic-v0`` -- explicit alias with ``backend="analytic"`` (also batched).
* ``cmd_env/<Task>-MuJoCo-v0`` -- explicit alias with ``backend="mujoco"`` (single env only).

``<Task>`` is one of Balance, BodyVelocity, InertialVelocity, Position, Trajectory. A wrong ID
raises Gymnasium's ``NameNotFound`` / ``VersionNotFound`` with the closest ID ("Did you mean").

``max_episode_steps`` of each ID is the task YAML's (configs/envs/<task>.yaml); single envs
get Gymnasium's ``TimeLimit``, the batched envs receive it as a keyword argument.

``register_envs()`` is idempotent; it runs on ``import cmd_env.envs`` and through the
``gymnasium.envs`` entry point ``cmd_env = "cmd_env.envs.registration:register_envs"``.
"""

from __future__ import annotations

from cmd_env.envs.balance import BalanceTask
from cmd_env.envs.body_velocity import BodyVelocityTask
from cmd_env.envs.inertial_velocity import InertialVelocityTask
from cmd_env.envs.position import PositionTask
from cmd_env.envs.trajectory import TrajectoryTask

NAMESPACE = "cmd_env"
VERSION = 0
TASKS = {t.name: t for t in (BalanceTask, BodyVelocityTask, InertialVelocityTask, PositionTask, TrajectoryTask)}
_MODULES = {
    "Balance": "balance",
    "BodyVelocity": "body_velocity",
    "InertialVelocity": "inertial_velocity",
    "Position": "position",
    "Trajectory": "trajectory",
}
BACKEND_ALIASES = {"Analytic": "analytic", "MuJoCo": "mujoco"}


def env_ids(backend: str | None = "all") -> list[str]:
    """Registered IDs: ``backend="all"`` (15), ``None`` (the 5 kwarg-selected IDs), or
    ``"analytic"`` / ``"mujoco"`` (IDs that run that backend by default)."""
    out = []
    for name in TASKS:
        if backend in ("all", None, "analytic"):
            out.append(f"{NAMESPACE}/{name}-v{VERSION}")
        for alias, be in BACKEND_ALIASES.items():
            if backend == "all" or backend == be:
                out.append(f"{NAMESPACE}/{name}-{alias}-v{VERSION}")
    return out


def register_envs() -> list[str]:
    """Register every cmd_env ID with Gymnasium (idempotent); returns the IDs."""
    from gymnasium.envs.registration import register, registry

    from cmd_env.envs.config import load_task_defaults

    ids = []
    for name, mod in _MODULES.items():
        steps = int(load_task_defaults(TASKS[name].config_name).get("max_episode_steps", 1000))
        entry = f"cmd_env.envs.{mod}:{name}Env"
        vec = f"cmd_env.envs.vector:{name}VectorEnv"
        variants = [(f"{NAMESPACE}/{name}-v{VERSION}", {}, vec)]
        for alias, be in BACKEND_ALIASES.items():
            variants.append((f"{NAMESPACE}/{name}-{alias}-v{VERSION}", {"backend": be}, vec if be == "analytic" else None))
        for env_id, kwargs, vep in variants:
            ids.append(env_id)
            if env_id in registry:
                continue
            register(id=env_id, entry_point=entry, vector_entry_point=vep, kwargs=kwargs,
                     max_episode_steps=steps, nondeterministic=False, disable_env_checker=False)
    return ids
