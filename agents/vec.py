"""Training envs for SB3: the batched analytic VecEnv where possible, a Gymnasium-vector adapter.

* :func:`make_train_env` -- the env ``cmd-bench train`` learns on: the batched analytic SB3
  ``VecEnv`` (:func:`cmd_env.envs.make_sb3_vec_env`, all N envs in one compiled call) for IDs
  with a vector entry point on the analytic backend; SB3's ``DummyVecEnv`` of single envs
  otherwise (MuJoCo). Both get ``VecMonitor`` (episode return / length in the logs).
* :class:`GymnasiumVecEnv` -- an SB3 ``VecEnv`` over a Gymnasium ``VectorEnv`` in ``same_step``
  autoreset mode (``final_obs`` -> ``info["terminal_observation"]``), with per-env info dicts
  built from Gymnasium's masked vector info. Unlike the SB3 ``VecEnv`` API, the Gymnasium one
  can reset a subset of envs (``options={"reset_mask": m}``), which the residual wrapper needs
  to end one env's episode when its base controller fails (:mod:`agents.residual`).
* :func:`episode_counters` / :func:`restart_episodes` -- the minimal hook for stepping a batched
  env in inner steps where one env's episode may end at an inner step (:mod:`agents.residual`):
  the batched env steps all its envs in one compiled call and cannot step a subset, so an env
  that finished keeps being stepped (its results discarded) and is then put back at the start
  of its next episode, exactly as the env's own autoreset would have left it.
"""

from __future__ import annotations

from typing import Any

import gymnasium
import numpy as np
from stable_baselines3.common.vec_env import DummyVecEnv, VecEnv, VecMonitor

from cmd_env.errors import ParameterError


def _spec(env_id: str):
    import cmd_env.envs  # noqa: F401 - registers the IDs

    return gymnasium.spec(env_id)  # raises NameNotFound with "Did you mean" for a typo


def is_batched(env_id: str, env_kwargs: dict | None = None) -> bool:
    """True when ``env_id`` with ``env_kwargs`` runs on the batched analytic env."""
    spec = _spec(env_id)
    backend = (env_kwargs or {}).get("backend", spec.kwargs.get("backend", "analytic"))
    return spec.vector_entry_point is not None and backend == "analytic"


def env_dt(env_id: str, env_kwargs: dict | None = None) -> float:
    """The control period [s] of ``env_id`` with ``env_kwargs`` (from its resolved config)."""
    from cmd_env.envs.config import make_config
    from cmd_env.envs.vector import resolve_task

    task_cls, kwargs = resolve_task(env_id)
    kwargs.update(env_kwargs or {})
    kwargs.pop("max_episode_steps", None)
    return float(make_config(task_cls.config_name, kwargs).dt)


def make_base_venv(env_id: str, n_envs: int, seed: int | None, env_kwargs: dict | None = None) -> VecEnv:
    """The SB3 VecEnv of ``env_id`` (batched when possible), without monitor or normaliser."""
    env_kwargs = dict(env_kwargs or {})
    if is_batched(env_id, env_kwargs):
        from cmd_env.envs import make_sb3_vec_env

        return make_sb3_vec_env(env_id, n_envs, seed=seed, **env_kwargs)
    from stable_baselines3.common.env_util import make_vec_env

    return make_vec_env(env_id, n_envs=n_envs, seed=seed, env_kwargs=env_kwargs, vec_env_cls=DummyVecEnv)


def make_gym_vector_env(env_id: str, n_envs: int, env_kwargs: dict | None = None):
    """A Gymnasium ``VectorEnv`` of ``env_id`` in ``same_step`` autoreset mode (the batched
    analytic env where possible, else ``SyncVectorEnv``)."""
    env_kwargs = dict(env_kwargs or {})
    mode = "vector_entry_point" if is_batched(env_id, env_kwargs) else "sync"
    kw = {"autoreset_mode": "same_step"} if mode == "vector_entry_point" else {
        "vector_kwargs": {"autoreset_mode": gymnasium.vector.AutoresetMode.SAME_STEP}}
    return gymnasium.make_vec(env_id, num_envs=n_envs, vectorization_mode=mode, **kw, **env_kwargs)


def final_step_infos(info: dict, rows, term, trunc, infos: list) -> None:
    """SB3's info of each env in ``rows`` whose episode ended at this step (in place in
    ``infos``): its row of Gymnasium's ``final_info``, ``terminal_observation`` (Gymnasium's
    ``final_obs``) and ``TimeLimit.truncated`` (truncated and not terminated)."""
    final_info = info.get("final_info", {})
    for i in rows:
        d = _row(final_info, i, {})
        d["terminal_observation"] = info["final_obs"][i]
        d["TimeLimit.truncated"] = bool(trunc[i] and not term[i])
        infos[i] = d


def _row(info: dict, i: int, out: dict) -> dict:
    """Env ``i``'s entries of a Gymnasium masked vector info (nested dicts kept)."""
    for k, v in info.items():
        if k.startswith("_"):
            continue
        mask = info.get("_" + k)
        if isinstance(v, dict):
            out[k] = _row(v, i, {})
        elif mask is None or bool(mask[i]):
            out[k] = v[i] if isinstance(v, np.ndarray) and v.ndim >= 1 and len(v) > i else v
    return out


def _core_and_seeder(vector_env):
    u = getattr(vector_env, "unwrapped", vector_env)
    core, seeder = getattr(u, "core", None), getattr(u, "_seeder", None)
    if core is None or seeder is None or not hasattr(core, "key"):
        raise ParameterError("vector_env", type(u).__name__, "the batched analytic env (cmd_env.envs CMDVectorEnv: "
                             "make_gym_vector_env on an analytic ID) -- inner steps need its per-env episode restart")
    return core, seeder


def episode_counters(vector_env) -> np.ndarray:
    """A copy of the episode number of every env of a batched analytic ``CMDVectorEnv``."""
    return _core_and_seeder(vector_env)[1].episode.copy()


def restart_episodes(vector_env, idx: np.ndarray, episodes: np.ndarray) -> np.ndarray:
    """Put envs ``idx`` of a batched analytic ``CMDVectorEnv`` at the start of episode
    ``episodes[j]`` of their seed sequence (whatever was stepped since); returns their
    observations (len(idx), obs_dim).

    An episode's start is a function of its key alone (the env's ``core.reset(idx, keys)``,
    the same call as the env's own autoreset, which resets every per-env state: plant, time,
    step counter, delay and lag buffers, sensor bias and noise counter, pushes, the task's
    reference schedule), so an env restarted here continues exactly as one that autoreset into
    that episode and was never stepped since (tested, tests/agents/test_residual_inner.py).
    The env's episode counter is set to ``episodes`` (its next unseeded episode follows on).
    Reads the env's private ``core`` and ``_seeder``: the envs API has no subset step yet."""
    from cmd_env.envs.env import episode_key

    core, seeder = _core_and_seeder(vector_env)
    idx = np.asarray(idx, dtype=np.int64)
    episodes = np.asarray(episodes, dtype=np.int64)
    seeder.episode[idx] = episodes
    obs = core.reset(idx, episode_key(seeder.base[idx], seeder.episode[idx]))
    u = getattr(vector_env, "unwrapped", vector_env)
    if hasattr(u, "_obs"):
        u._obs[idx] = obs
    return obs


class GymnasiumVecEnv(VecEnv):
    """SB3 ``VecEnv`` over a Gymnasium ``VectorEnv`` whose autoreset mode is ``same_step``.

    ``seed(s)`` then ``reset()`` seeds env ``i`` with ``s + i`` (Gymnasium's ``reset(seed=s)``).
    Each info dict holds env ``i``'s entries of the vector info named in ``info_keys`` (default
    ``("cost",)``, what training reads -- building every key for every env each step costs more
    than the step itself; ``None``: all keys); a finished env's dict is its whole final info plus
    ``terminal_observation`` and ``TimeLimit.truncated``.
    """

    def __init__(self, vector_env, info_keys: tuple[str, ...] | None = ("cost",)):
        mode = vector_env.metadata.get("autoreset_mode")
        if getattr(mode, "value", mode) != "SameStep" and mode != gymnasium.vector.AutoresetMode.SAME_STEP:
            raise ParameterError("autoreset_mode", mode, "same_step (make the vector env with autoreset_mode='same_step')")
        self.vector_env = vector_env
        super().__init__(vector_env.num_envs, vector_env.single_observation_space, vector_env.single_action_space)
        self._actions = None
        self.render_mode = None
        self.info_keys = info_keys

    def reset(self):
        seed = self._seeds[0] if self._seeds and self._seeds[0] is not None else None
        obs, info = self.vector_env.reset(seed=seed)
        self.reset_infos = [_row(info, i, {}) for i in range(self.num_envs)]
        self._reset_seeds()
        self._reset_options()
        return obs

    def reset_subset(self, mask: np.ndarray) -> np.ndarray:
        """Reset the envs where ``mask`` is True (their next episode); returns all observations."""
        obs, _ = self.vector_env.reset(options={"reset_mask": np.asarray(mask, dtype=bool)})
        return obs

    def step_async(self, actions):
        self._actions = actions

    def step_wait(self):
        obs, rew, term, trunc, info = self.vector_env.step(self._actions)
        done = np.logical_or(term, trunc)
        if self.info_keys is None:
            infos = [_row(info, i, {}) for i in range(self.num_envs)]
        else:
            cols = [(k, info[k].tolist()) for k in self.info_keys if k in info]
            infos = [{k: col[i] for k, col in cols} for i in range(self.num_envs)]
        if done.any():
            final_step_infos(info, np.nonzero(done)[0], term, trunc, infos)
        return obs, np.asarray(rew, dtype=np.float32), done, infos

    def close(self):
        self.vector_env.close()

    def get_attr(self, attr_name: str, indices=None) -> list[Any]:
        n = len(self._get_indices(indices))
        if attr_name == "render_mode":
            return [None] * n
        for obj in (self, self.vector_env, getattr(self.vector_env, "unwrapped", None)):
            if obj is not None and hasattr(obj, attr_name):
                return [getattr(obj, attr_name)] * n
        raise AttributeError(attr_name)

    def set_attr(self, attr_name: str, value: Any, indices=None) -> None:
        raise AttributeError(f"GymnasiumVecEnv attributes are fixed ({attr_name})")

    def env_method(self, method_name: str, *method_args, indices=None, **method_kwargs) -> list[Any]:
        raise AttributeError(f"GymnasiumVecEnv has no per-env method {method_name!r}")

    def env_is_wrapped(self, wrapper_class, indices=None) -> list[bool]:
        return [False] * len(self._get_indices(indices))

    def get_images(self):
        return []
