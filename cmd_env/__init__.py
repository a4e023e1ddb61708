"""cmd-bench: an RL + model-based-control benchmark for the Collinear Mecanum Drive.

Importing ``cmd_env`` is cheap: it must not import sympy, mujoco, torch or gymnasium (a test
checks this). Heavy subpackages are imported by their users (``cmd_env.model``,
``cmd_env.envs``, ...).

Repository paths
----------------
``configs/`` and ``results/`` are top-level directories of the repository, not package data.
The supported install is editable (``pip install -e .``, what ``make venv`` does), so the
repository root is the parent of this package directory. Set ``CMD_BENCH_ROOT`` to point the
helpers below at another checkout, or ``CMD_BENCH_CONFIGS`` for just the configs directory.
"""

from __future__ import annotations

import os
from pathlib import Path

__version__ = "0.1.0"

__all__ = ["__version__", "repo_root", "configs_dir", "results_dir"]


def repo_root() -> Path:
    """The repository root (``$CMD_BENCH_ROOT`` if set, else the parent of this package)."""
    env = os.environ.get("CMD_BENCH_ROOT")
    if env:
        return Path(env).expanduser().resolve()
    return Path(__file__).resolve().parent.parent


def configs_dir() -> Path:
    """The YAML configs directory (``$CMD_BENCH_CONFIGS`` if set, else ``<root>/configs``)."""
    env = os.environ.get("CMD_BENCH_CONFIGS")
    if env:
        return Path(env).expanduser().resolve()
    return repo_root() / "configs"


def results_dir() -> Path:
    """The results directory, ``<root>/results``."""
    return repo_root() / "results"


# --------------------------------------------------------------------------------------------
# Gymnasium registration. ``import cmd_env`` never imports gymnasium itself (it stays cheap), but
# when gymnasium is already imported -- rl-zoo3's ``--gym-packages cmd_env``, or any script that
# imports gymnasium first -- it registers the env IDs now (cheap: string entry points, no task
# module, numba or YAML). Otherwise ``import cmd_env.envs`` registers them, as does gymnasium's
# module-prefixed form ``gymnasium.make("cmd_env.envs:cmd_env/<Task>-v0")``.
# --------------------------------------------------------------------------------------------
if "gymnasium" in __import__("sys").modules:
    from cmd_env.envs.registration import register_envs as _register_envs

    _register_envs()
    del _register_envs
