"""Gymnasium registration of every task x backend (versioned IDs in the ``cmd_env`` namespace).

IDs (all ``-v0``):

* ``cmd_env/<Task>-v0`` -- backend chosen by the ``backend`` kwarg (default ``"analytic"``);
  has a ``vector_entry_point`` (batched analytic env) for ``gymnasium.make_vec``.
* ``cmd_env/<Task>-Analytic-v0`` -- explicit alias with ``backend="analytic"`` (also batched).
* ``cmd_env/<Task>-MuJoCo-v0`` -- explicit alias with ``backend="mujoco"`` (single, or batched through ``make_vec``).

``<Task>`` is one of Balance, BodyVelocity, InertialVelocity, Position, Trajectory. A wrong ID
raises Gymnasium's ``NameNotFound`` / ``VersionNotFound`` with the closest ID ("Did you mean").

The IDs are registered without ``max_episode_steps``: every env truncates itself after
``episode_seconds`` (task YAML), i.e. ``round(episode_seconds / dt)`` steps at whatever ``dt``
is passed. ``gymnasium.make(id, max_episode_steps=n)`` still adds a ``TimeLimit`` (and
``make_vec`` passes ``max_episode_steps=n`` to the batched env), which can only cut an episode
shorter.

The built-in tasks are listed once, in ``_MODULES`` (name -> module: what registration needs
without importing them); a task module outside the package registers its IDs itself when
imported (``@register_task``, :mod:`cmd_env.envs.tasks`).

``register_envs()`` is idempotent and cheap (it imports neither the task modules nor numba,
and reads no YAML); it runs on ``import cmd_env.envs``, on ``import cmd_env`` when gymnasium is
already imported (rl-zoo3's ``--gym-packages cmd_env``), and through the ``gymnasium.envs``
entry point ``cmd_env = "cmd_env.envs.registration:register_envs"``.
"""

from __future__ import annotations

NAMESPACE = "cmd_env"
VERSION = 0
#: the built-in tasks: name -> module (each module defines ``<name>Task`` and ``<name>Env``)
_MODULES = {
    "Balance": "cmd_env.envs.balance",
    "BodyVelocity": "cmd_env.envs.body_velocity",
    "InertialVelocity": "cmd_env.envs.inertial_velocity",
    "Position": "cmd_env.envs.position",
    "Trajectory": "cmd_env.envs.trajectory",
}
BACKEND_ALIASES = {"Analytic": "analytic", "MuJoCo": "mujoco"}


_EXTRA: dict = {}  # tasks registered from outside the package: name -> module


def builtin_tasks() -> dict:
    """The package's tasks, name -> class (their modules imported on first use: numba)."""
    import importlib

    for m in _MODULES.values():
        importlib.import_module(m)
    from cmd_env.envs.tasks import TASKS

    return {n: TASKS[n] for n in _MODULES}


def __getattr__(name):
    if name == "TASKS":  # every registered task (the built-in ones imported on first use)
        builtin_tasks()
        from cmd_env.envs.tasks import TASKS

        return TASKS
    raise AttributeError(name)


def env_ids(backend: str | None = "all") -> list[str]:
    """Registered IDs: ``backend="all"`` (3 per task), ``None`` (the kwarg-selected IDs), or
    ``"analytic"`` / ``"mujoco"`` (IDs that run that backend by default)."""
    out = []
    for name in list(_MODULES) + list(_EXTRA):
        if backend in ("all", None, "analytic"):
            out.append(f"{NAMESPACE}/{name}-v{VERSION}")
        for alias, be in BACKEND_ALIASES.items():
            if backend == "all" or backend == be:
                out.append(f"{NAMESPACE}/{name}-{alias}-v{VERSION}")
    return out


def register_envs() -> list[str]:
    """Register every cmd_env ID with Gymnasium (idempotent); returns the IDs."""
    from gymnasium.envs.registration import register, registry

    ids = []
    for name, mod in list(_MODULES.items()) + list(_EXTRA.items()):
        entry = f"{mod}:{name}Env"
        vec = f"{mod}:{name}VectorEnv"
        variants = [(f"{NAMESPACE}/{name}-v{VERSION}", {}, vec)]
        for alias, be in BACKEND_ALIASES.items():
            variants.append((f"{NAMESPACE}/{name}-{alias}-v{VERSION}", {"backend": be}, vec))
        for env_id, kwargs, vep in variants:
            ids.append(env_id)
            if env_id in registry:
                continue
            register(id=env_id, entry_point=entry, vector_entry_point=vep, kwargs=kwargs,
                     max_episode_steps=None, nondeterministic=False, disable_env_checker=False)
    return ids


def register_task_ids(name: str, module: str) -> list[str]:
    """Register the IDs of a task defined outside the built-in list (by ``register_task``)."""
    if name not in _MODULES:
        _EXTRA[name] = module
    return [i for i in register_envs() if i.split("/")[1].rsplit("-", 1)[0].split("-")[0] == name]
