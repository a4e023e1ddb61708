"""The Stable-Baselines3 ``VecEnv`` over the batched analytic core (imports SB3 and torch).

Auto-reset in the same step with ``info["terminal_observation"]`` and
``info["TimeLimit.truncated"]`` exactly as SB3's ``DummyVecEnv`` of single envs (tested against
it); ``seed(s)`` then ``reset()`` seeds env ``i`` with ``s + i``. Each info also carries the
step's constraint ``cost`` (and ``fell`` / ``diverged`` at the end of an episode).
``backend="mujoco"`` runs it over :class:`cmd_env.mujoco.batch.MujocoBatch`.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from gymnasium import spaces
from stable_baselines3.common.vec_env import VecEnv

from cmd_env.envs.config import make_config
from cmd_env.envs.core import CMDCore
from cmd_env.envs.env import RENDER_MODES
from cmd_env.envs.vector import ResetNeeded, _Seeder, check_batched_action, resolve_task
from cmd_env.errors import ParameterError


class CMDSB3VecEnv(VecEnv):
    """Stable-Baselines3 ``VecEnv`` over the batched analytic core.

    ``CMDSB3VecEnv(task, num_envs, **env_kwargs)`` with ``task`` a task class, a task name
    ("BodyVelocity") or a registered ID ("cmd_env/BodyVelocity-v0"); see :func:`make_sb3_vec_env`.
    """

    def __init__(self, task, /, num_envs: int = 1, render_mode: str | None = None, max_episode_steps: int | None = None,
                 **kwargs):
        task_cls, spec_kwargs = resolve_task(task)
        spec_kwargs.update(kwargs)
        self.task_cls = task_cls
        self.config = make_config(task_cls, spec_kwargs)
        if render_mode is not None and render_mode not in RENDER_MODES:
            raise ParameterError("render_mode", render_mode, f"None or one of {RENDER_MODES}")
        self._render_mode = render_mode
        if isinstance(num_envs, bool) or not isinstance(num_envs, (int, np.integer)) or num_envs < 1:
            raise ParameterError("num_envs", num_envs, "an integer >= 1")
        n = int(num_envs)
        if max_episode_steps is not None:
            from cmd_env.envs.config import _check_range

            max_episode_steps = _check_range("max_episode_steps", max_episode_steps, 1, 10**9, integer=True)
        self.core = CMDCore(task_cls, self.config, n, max_steps=max_episode_steps)
        self.constraint_spec = self.core.constraint_spec
        self._needs_reset = True
        obs_space = spaces.Box(self.core.obs_low, self.core.obs_high, dtype=np.float32)
        act_space = spaces.Box(-1.0, 1.0, shape=(self.core.action_dim,), dtype=np.float32)
        self._seeder = _Seeder(n)
        self._actions = None
        super().__init__(n, obs_space, act_space)

    # SB3 reads render_mode through get_attr in VecEnv.__init__
    def get_attr(self, attr_name: str, indices=None) -> list[Any]:
        n = len(self._indices(indices))
        if attr_name == "render_mode":
            return [self._render_mode] * n
        for obj in (self, self.config, self.core):
            if hasattr(obj, attr_name):
                return [getattr(obj, attr_name)] * n
        raise AttributeError(attr_name)

    def set_attr(self, attr_name: str, value: Any, indices=None) -> None:
        raise AttributeError(f"CMDSB3VecEnv attributes are fixed at construction ({attr_name})")

    def env_method(self, method_name: str, *method_args, indices=None, **method_kwargs) -> list[Any]:
        if method_name == "render":
            return [self.render()] * len(self._indices(indices))
        raise AttributeError(f"CMDSB3VecEnv has no per-env method {method_name!r}")

    def env_is_wrapped(self, wrapper_class, indices=None) -> list[bool]:
        return [False] * len(self._indices(indices))

    def _indices(self, indices):
        if indices is None:
            return range(self.num_envs)
        if isinstance(indices, int):
            return [indices]
        return indices

    def reset(self):
        idx = np.arange(self.num_envs)
        keys = self._seeder.keys_for_reset(idx, list(self._seeds))
        obs = self.core.reset(idx, keys)
        self._needs_reset = False
        self.reset_infos = [{"t": 0.0} for _ in range(self.num_envs)]
        self._reset_seeds()
        self._reset_options()
        return obs

    def step_async(self, actions):
        if self._needs_reset:
            raise ResetNeeded("step() before reset(): call reset() first")
        self._actions = check_batched_action(actions, self.num_envs, self.core.action_dim, self.config.action_mode)

    def step_wait(self):
        obs, rew, term, trunc, info = self.core.step(self._actions)
        done = term | trunc
        tl = (trunc & ~term).tolist()
        infos = [{"TimeLimit.truncated": t, "cost": c} for t, c in zip(tl, info["cost"].tolist())]
        idx = np.nonzero(done)[0]
        if idx.size:
            for i in idx:  # only the envs that finished this step
                infos[i]["terminal_observation"] = obs[i].copy()
                infos[i]["fell"] = bool(info["fell"][i])
                infos[i]["diverged"] = bool(info["diverged"][i])
            obs[idx] = self.core.reset(idx, self._seeder.keys_for_autoreset(idx))
            for i in idx:
                self.reset_infos[i] = {"t": 0.0}
        return obs, rew.astype(np.float32), done, infos

    def get_images(self):
        return [self.core.backend.render_pose(0, self.config.render_width, self.config.render_height)]

    def render(self, mode: str | None = None):
        return self.core.backend.render_pose(0, self.config.render_width, self.config.render_height)

    def close(self):
        self.core.backend.close()


def make_sb3_vec_env(env_id: str, n_envs: int, seed: int | None = None, **kwargs) -> CMDSB3VecEnv:
    """The batched SB3 ``VecEnv`` for a registered analytic env ID (``seed`` as ``VecEnv.seed``)."""
    venv = CMDSB3VecEnv(env_id, n_envs, **kwargs)
    if seed is not None:
        venv.seed(seed)
    return venv
