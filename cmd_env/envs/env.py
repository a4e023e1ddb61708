"""The single Gymnasium environment shared by every task (``N = 1`` of :class:`CMDCore`)."""

from __future__ import annotations

import os

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from cmd_env.envs import rng
from cmd_env.envs.config import make_config
from cmd_env.envs.core import PRIVILEGED_SPEC, SENSOR_SPEC, CMDCore


def _has_display() -> bool:
    return bool(os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY"))


RENDER_MODES = ["rgb_array"] + (["human"] if _has_display() else [])
RENDER_FPS = 50


def _fmt(x) -> str:
    if x == np.pi:
        return "pi"
    if x == -np.pi:
        return "-pi"
    return f"{x:g}"


def observation_table(task_cls, privileged: bool = False, fmt: str = "rst") -> str:
    """The observation table (index, name, SI unit, bounds) of a task."""
    rows = list(SENSOR_SPEC) + list(task_cls.obs_spec) + (list(PRIVILEGED_SPEC) if privileged else [])
    lines = []
    if fmt == "md":
        lines.append("| index | name | unit | low | high |")
        lines.append("|---:|---|---|---:|---:|")
        for i, (n, u, lo, hi) in enumerate(rows):
            lines.append(f"| {i} | `{n}` | {u} | {_fmt(lo)} | {_fmt(hi)} |")
    else:
        lines.append("    ======  ==================  =======  ========  ========")
        lines.append("    index   name                unit     low       high")
        lines.append("    ======  ==================  =======  ========  ========")
        for i, (n, u, lo, hi) in enumerate(rows):
            lines.append(f"    {i:<6}  {n:<18}  {u:<7}  {_fmt(lo):<8}  {_fmt(hi):<8}")
        lines.append("    ======  ==================  =======  ========  ========")
    return "\n".join(lines)


_COMMON_DOC = """
    Observation (float32; measured values with the configured sensor noise/bias, clipped to
    the bounds): indices 0-4 are what a real CMD measures (IMU pitch and pitch rate, wheel
    odometry body velocities, yaw rate); then the task's reference and tracking error; with
    ``privileged=True`` the true full state is appended (privileged part below).

{table}

    Privileged part (``privileged=True``), appended:

{ptable}

    Action (float32 Box [-1, 1]^m; values outside are clipped, ``info["action_clipped"]``):
    ``action_mode="torque"`` (default) m = n_w, ``tau = a * tau_max``; ``"u"`` m = 3 body
    forces ``u = a * u_scale``; ``"w"`` m = 3 PFL inputs ``w = a * w_scale``. Demanded torques
    beyond ``tau_max`` are clipped per wheel (``info["tau_saturated"]``).

    Termination: the task's (``Task.termination_kernel``; the built-in tasks: ``|theta_p| >
    fall_threshold`` (1.2 rad), on MuJoCo a roll over, ``info["tipped"]``), or numerical
    divergence (``info["diverged"]``). Truncation: after
    ``episode_seconds`` (task yaml), i.e. ``max_episode_steps = round(episode_seconds / dt)``
    steps at any control period (the env itself truncates; ``gymnasium.make(id,
    max_episode_steps=n)`` adds a ``TimeLimit`` that can only cut it shorter). ``info`` also
    carries ``t`` [s], the constraint values and violations (``env.unwrapped.constraint_spec``
    has the bounds), ``cost``, the tracking error (SI) and the reward terms.
"""


class CMDEnv(gym.Env):
    """Base single environment; subclasses set ``task_cls``."""

    metadata = {"render_modes": RENDER_MODES, "render_fps": RENDER_FPS}
    task_cls = None

    def __init_subclass__(cls, **kw):
        super().__init_subclass__(**kw)
        if cls.task_cls is not None:
            table = observation_table(cls.task_cls)
            pt = "\n".join(
                f"    {len(SENSOR_SPEC) + len(cls.task_cls.obs_spec) + i:<6}  {n:<18}  {u:<7}  {_fmt(lo):<8}  {_fmt(hi):<8}"
                for i, (n, u, lo, hi) in enumerate(PRIVILEGED_SPEC)
            )
            cls.__doc__ = (cls.__doc__ or "") + _COMMON_DOC.format(table=table, ptable=pt)

    def __init__(self, render_mode: str | None = None, **kwargs):
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            from cmd_env.errors import ParameterError

            raise ParameterError("render_mode", render_mode, f"None or one of {self.metadata['render_modes']}")
        self.render_mode = render_mode
        self.config = make_config(self.task_cls, kwargs)
        self.core = CMDCore(self.task_cls, self.config, n_envs=1)
        self.observation_space = spaces.Box(self.core.obs_low, self.core.obs_high, dtype=np.float32)
        self.action_space = spaces.Box(-1.0, 1.0, shape=(self.core.action_dim,), dtype=np.float32)
        self._shape = self.action_space.shape
        self.metadata = dict(self.metadata, render_fps=int(round(1.0 / self.config.dt)))
        self._base_key = None
        self._episode = 0
        self._viewer = None

    # ------------------------------------------------------------------ API
    def reset(self, *, seed: int | None = None, options: dict | None = None):
        """Reset; ``options={"p": p0, "v": v0}`` sets the initial state (else sampled),
        ``options={"reference": [[t_start, r_0, r_1, r_2], ...]}`` an explicit piecewise-constant
        reference schedule (velocity and position tasks; else drawn from the seed)."""
        super().reset(seed=seed)
        if seed is not None or self._base_key is None:
            self._base_key = rng.key_from_generator(self.np_random)
            self._episode = 0
        else:
            self._episode += 1
        key = np.array([rng.episode_key1(self._base_key, self._episode)], dtype=np.uint64)
        opts = options or {}
        if not isinstance(opts, dict):
            from cmd_env.errors import ParameterError

            raise ParameterError("options", opts, "None or a dict with keys 'p', 'v' and/or 'reference'")
        unknown = set(opts) - {"p", "v", "reference"}
        if unknown:
            from cmd_env.errors import ParameterError

            raise ParameterError(f"options.{sorted(unknown)[0]}", opts[sorted(unknown)[0]],
                                 "reset options 'p', 'v' (initial state, shape (4,)) and 'reference'")
        obs = self.core.reset(np.array([0]), key, opts.get("p"), opts.get("v"), opts.get("reference"))
        if self.render_mode == "human":
            self.render()
        return obs[0].copy(), {"t": 0.0}

    @property
    def constraint_spec(self):
        """The env's :class:`~cmd_env.envs.constraints.ConstraintSpec` (the active bounds)."""
        return self.core.constraint_spec

    @property
    def max_episode_steps(self) -> int:
        """``round(episode_seconds / dt)``: the env truncates after this many steps."""
        return self.core.max_steps

    def step(self, action):
        a = np.asarray(action)
        if a.shape != self._shape:
            from cmd_env.errors import StateShapeError

            if a.dtype.kind not in "fiu":
                raise StateShapeError(f"action must be a real array; got dtype {a.dtype}")
            raise StateShapeError(f"action must have shape {self.action_space.shape} ({self.config.action_mode} "
                                  f"mode); got shape {a.shape}")
        out = self.core.step_one(a.reshape(1, -1))
        if self.render_mode == "human":
            self.render()
        return out

    def render(self):
        if self.render_mode is None:
            gym.logger.warn("render() called without a render_mode; pass render_mode='rgb_array'")
            return None
        frame = self.core.backend.render_pose(0, self.config.render_width, self.config.render_height)
        if self.render_mode == "rgb_array":
            return frame
        self._show(frame)
        return None

    def _show(self, frame):  # pragma: no cover - needs a display
        import matplotlib.pyplot as plt

        if self._viewer is None:
            plt.ion()
            fig, ax = plt.subplots()
            ax.axis("off")
            self._viewer = (fig, ax.imshow(frame))
        else:
            self._viewer[1].set_data(frame)
        self._viewer[0].canvas.draw_idle()
        self._viewer[0].canvas.flush_events()

    def close(self):
        if getattr(self, "core", None) is not None:
            self.core.backend.close()
        if self._viewer is not None:  # pragma: no cover
            import matplotlib.pyplot as plt

            plt.close(self._viewer[0])
            self._viewer = None


def env_class(task_cls):
    """The single-env class ``<name>Env`` of a task (defined in the task's module by
    :func:`cmd_env.envs.tasks.register_task`)."""
    name = f"{task_cls.name}Env"
    doc = (task_cls.__doc__ or task_cls.name).strip() + "\n"
    return type(name, (CMDEnv,), {"task_cls": task_cls, "__doc__": doc, "__module__": task_cls.__module__,
                                  "__qualname__": name})


def episode_key(base: np.ndarray, episode: np.ndarray) -> np.ndarray:
    """Key of episode ``episode`` of an env whose seed gave ``base`` (vectorised)."""
    return rng.episode_keys(base, episode)
