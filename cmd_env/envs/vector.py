"""Batched analytic environments: all N envs stepped in one compiled call (``cmd_env.envs.core``).

* :class:`CMDVectorEnv` -- a Gymnasium ``VectorEnv`` (``gymnasium.make_vec(id, num_envs=N,
  vectorization_mode="vector_entry_point")``), autoreset mode ``next_step`` (Gymnasium's
  default, as ``SyncVectorEnv``) or ``same_step`` (``final_obs`` / ``final_info`` in ``info``).
* :class:`CMDSB3VecEnv` -- a Stable-Baselines3 ``VecEnv`` (auto-reset in the same step,
  ``info["terminal_observation"]`` and ``info["TimeLimit.truncated"]`` as ``DummyVecEnv``).

Seeding follows the libraries being imitated, so that env ``i`` of a batched env equals a single
env seeded the same way: Gymnasium ``reset(seed=s)`` seeds env ``i`` with ``s + i`` (a list
gives one seed per env); SB3 ``seed(s)`` then ``reset()`` does the same. Unseeded resets
continue each env's episode sequence. Both are tested against ``SyncVectorEnv`` /
``DummyVecEnv`` of single envs (``tests/envs/test_vector.py``).

``backend="mujoco"``: the same classes over :class:`cmd_env.mujoco.batch.MujocoBatch` (N MuJoCo
models stepped in native threads; env ``i`` equals a single MuJoCo env seeded the same way).
"""

from __future__ import annotations


import numpy as np
from gymnasium import spaces
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space

from cmd_env.envs import rng
from cmd_env.envs.config import make_config
from cmd_env.envs.core import CMDCore
from cmd_env.envs.env import RENDER_MODES, episode_key
from cmd_env.errors import CMDError, ParameterError, StateShapeError


class ResetNeeded(CMDError, RuntimeError):
    """A batched env stepped before its first ``reset`` (as Gymnasium's ``ResetNeeded``)."""


def check_batched_action(actions, n, m, mode):
    """``actions`` as given if it has shape ``(n, m)`` and a real dtype, else a StateShapeError
    naming ``action`` (a transposed ``(m, n)`` or flat array is refused, never reshaped)."""
    a = np.asarray(actions)
    if a.shape != (n, m) or a.dtype.kind not in "fiu":
        what = f"dtype {a.dtype}" if a.dtype.kind not in "fiu" else f"shape {a.shape}"
        raise StateShapeError(f"action must be a real array of shape ({n}, {m}) (num_envs, {mode} action "
                              f"dimension); got {what}")
    return a


def reset_state_options(options, allowed):
    """The ``p``/``v`` start states of a reset's ``options`` (a ParameterError for other keys)."""
    if options is None:
        return None, None
    if not isinstance(options, dict):
        raise ParameterError("options", options, f"None or a dict with keys among {allowed}")
    for k in options:
        if k not in allowed:
            raise ParameterError(f"options.{k}", options[k], f"reset options among {allowed}")
    return options.get("p"), options.get("v")


class _Seeder:
    """Per-env base keys and episode counters (Gymnasium seeding semantics)."""

    def __init__(self, n):
        self.n = n
        self.base = np.zeros(n, dtype=np.uint64)
        self.episode = np.zeros(n, dtype=np.int64)
        self.seeded = np.zeros(n, dtype=bool)

    def keys_for_reset(self, idx, seeds):
        """Episode keys for a reset of ``idx`` with per-env ``seeds`` (None entries allowed)."""
        for j, i in enumerate(idx):  # seeding only: one Generator per explicitly seeded env
            s = seeds[j]
            if s is not None or not self.seeded[i]:
                self.base[i] = np.uint64(rng.key_from_seed(s))
                self.episode[i] = 0
                self.seeded[i] = True
            else:
                self.episode[i] += 1
        return episode_key(self.base[idx], self.episode[idx])

    def keys_for_autoreset(self, idx):
        self.episode[idx] += 1
        return episode_key(self.base[idx], self.episode[idx])


def _seed_list(seed, n):
    if seed is None:
        return [None] * n
    if isinstance(seed, (int, np.integer)):
        return [int(seed) + i for i in range(n)]
    seeds = list(seed)
    if len(seeds) != n:
        raise ParameterError("seed", seed, f"None, an int or a list of {n} seeds")
    return seeds


def _mask_info(info: dict, mask: np.ndarray, out: dict | None = None) -> dict:
    """Gymnasium vector info: every key ``k`` gets a boolean mask ``_k``. All keys share one
    read-only mask array (one copy per step instead of one per key; writing into it raises)."""
    out = {} if out is None else out
    mask = mask.copy()
    mask.flags.writeable = False
    _fill_masks(info, mask, out)
    return out


def _fill_masks(info, mask, out):
    for k, v in info.items():
        if type(v) is dict:
            out[k] = sub = {}
            _fill_masks(v, mask, sub)
        else:
            out[k] = v
        out["_" + k] = mask


_AUTORESET_ALIASES = {"next_step": AutoresetMode.NEXT_STEP, "same_step": AutoresetMode.SAME_STEP}


class CMDVectorEnv(VectorEnv):
    """Gymnasium vector env over the batched analytic core; subclasses set ``task_cls``."""

    task_cls = None
    metadata = {"render_modes": RENDER_MODES, "autoreset_mode": AutoresetMode.NEXT_STEP}

    def __init__(self, num_envs: int = 1, autoreset_mode: str | AutoresetMode = AutoresetMode.NEXT_STEP,
                 render_mode: str | None = None, max_episode_steps: int | None = None, **kwargs):
        if isinstance(num_envs, bool) or not isinstance(num_envs, (int, np.integer)) or num_envs < 1:
            raise ParameterError("num_envs", num_envs, "an integer >= 1")
        mode = _AUTORESET_ALIASES.get(autoreset_mode, autoreset_mode) if isinstance(autoreset_mode, str) else autoreset_mode
        try:
            mode = AutoresetMode(mode)
        except ValueError:
            raise ParameterError("autoreset_mode", autoreset_mode, "'next_step' or 'same_step'") from None
        if mode not in (AutoresetMode.NEXT_STEP, AutoresetMode.SAME_STEP):
            raise ParameterError("autoreset_mode", autoreset_mode, "'next_step' or 'same_step'")
        if render_mode is not None and render_mode not in RENDER_MODES:
            raise ParameterError("render_mode", render_mode, f"None or one of {RENDER_MODES}")
        self.config = make_config(self.task_cls, kwargs)
        self.num_envs = int(num_envs)
        if max_episode_steps is not None:
            from cmd_env.envs.config import _check_range

            max_episode_steps = _check_range("max_episode_steps", max_episode_steps, 1, 10**9, integer=True)
        self.core = CMDCore(self.task_cls, self.config, self.num_envs, max_steps=max_episode_steps)
        self.constraint_spec = self.core.constraint_spec
        self._needs_reset = True
        self.autoreset_mode = mode
        self.metadata = dict(self.metadata, autoreset_mode=mode, render_fps=int(round(1 / self.config.dt)))
        self.render_mode = render_mode
        self.single_observation_space = spaces.Box(self.core.obs_low, self.core.obs_high, dtype=np.float32)
        self.single_action_space = spaces.Box(-1.0, 1.0, shape=(self.core.action_dim,), dtype=np.float32)
        self.observation_space = batch_space(self.single_observation_space, self.num_envs)
        self.action_space = batch_space(self.single_action_space, self.num_envs)
        self._seeder = _Seeder(self.num_envs)
        self._autoreset = np.zeros(self.num_envs, dtype=bool)
        self._obs = np.zeros((self.num_envs, self.core.obs_dim), dtype=np.float32)

    def reset(self, *, seed=None, options: dict | None = None):
        super().reset(seed=seed if isinstance(seed, (int, type(None))) else None)
        seeds = _seed_list(seed, self.num_envs)
        mask = np.ones(self.num_envs, dtype=bool)
        p0, v0 = reset_state_options(options, ("reset_mask", "p", "v"))
        if options is not None and "reset_mask" in options:
            mask = np.asarray(options["reset_mask"])
            if mask.shape != (self.num_envs,) or mask.dtype != np.bool_ or not mask.any():
                raise ParameterError("options['reset_mask']", mask, f"a bool array of shape ({self.num_envs},) with a True")
        idx = np.nonzero(mask)[0]
        if self._needs_reset and idx.size < self.num_envs:
            raise ResetNeeded("the first reset of a vector env resets every env (no options['reset_mask'])")
        keys = self._seeder.keys_for_reset(idx, [seeds[i] for i in idx])
        self._obs[idx] = self.core.reset(idx, keys, p0, v0)
        self._needs_reset = False
        self._autoreset[idx] = False
        info = {"t": np.zeros(self.num_envs), "_t": mask.copy()}
        return self._obs.copy(), info

    def step(self, actions):
        if self._needs_reset:
            raise ResetNeeded("step() before reset(): call reset() first")
        a = check_batched_action(actions, self.num_envs, self.core.action_dim, self.config.action_mode)
        n = self.num_envs
        if self.autoreset_mode == AutoresetMode.NEXT_STEP:
            self.core.advance(a)
            stepped = ~self._autoreset
            stepped.flags.writeable = False  # (every info mask is this one array: see _mask_info)
            obs, rew, term, trunc, out_info = self.core.vector_result(stepped)
            if not stepped.all():
                idx = np.flatnonzero(self._autoreset)
                obs[idx] = self.core.reset(idx, self._seeder.keys_for_autoreset(idx))
                rew[idx] = 0.0
                term[idx] = False
                trunc[idx] = False
                out_info["t"] = np.where(stepped, out_info["t"], 0.0)
                out_info["_t"] = np.ones(n, dtype=bool)
            self._autoreset = term | trunc
        else:  # SAME_STEP
            obs, rew, term, trunc, info = self.core.step(a)
            done = term | trunc
            idx = np.nonzero(done)[0]
            out_info = _mask_info(info, ~done)
            if idx.size:
                final_obs = np.full(n, None, dtype=object)
                for i in idx:  # only the envs that finished this step
                    final_obs[i] = obs[i].copy()
                out_info["final_obs"] = final_obs
                out_info["_final_obs"] = done.copy()
                out_info["final_info"] = _mask_info(info, done)
                out_info["_final_info"] = done.copy()
                obs[idx] = self.core.reset(idx, self._seeder.keys_for_autoreset(idx))
                out_info["t"] = np.where(done, 0.0, info["t"])
                out_info["_t"] = np.ones(n, dtype=bool)
        self._obs = obs
        return obs.copy(), rew, term, trunc, out_info  # (rew, term, trunc: fresh copies from result())

    def render(self):
        if self.render_mode is None:
            return None
        return (self.core.backend.render_pose(0, self.config.render_width, self.config.render_height),)

    def close_extras(self, **kwargs):
        self.core.backend.close()


def resolve_task(task):
    """``(task_cls, kwargs)`` from a task class, a task name or a registered env ID."""
    from cmd_env.envs.registration import TASKS

    TASKS = dict(TASKS)  # (the built-in tasks imported, and any registered since)
    if isinstance(task, type):
        return task, {}
    if isinstance(task, str):
        if task in TASKS:
            return TASKS[task], {}
        import gymnasium

        from cmd_env.envs.registration import register_envs

        register_envs()
        spec = gymnasium.spec(task)  # raises with a "Did you mean" suggestion
        kwargs = dict(spec.kwargs)
        name = spec.name.split("-")[0]
        return TASKS[name], kwargs
    raise ParameterError("task", task, f"a task class, one of {sorted(TASKS)} or a cmd_env/... env ID")


def vector_class(task_cls):
    """The batched class ``<name>VectorEnv`` of a task (defined in the task's module by
    :func:`cmd_env.envs.tasks.register_task`)."""
    name = f"{task_cls.name}VectorEnv"
    doc = (f"Batched ``{task_cls.name}`` (analytic backend): a Gymnasium ``VectorEnv``; the "
           f"observation and action spaces are those of the single env, batched.")
    return type(name, (CMDVectorEnv,), {"task_cls": task_cls, "__doc__": doc, "__module__": task_cls.__module__,
                                        "__qualname__": name})
