"""Environment configuration: dataclasses with validation, YAML defaults per task.

Every keyword argument of a cmd_env environment is a field of :class:`EnvConfig` (nested
sections are passed as dicts, e.g. ``reward={"w_effort": 0.01}``). Unknown keys and
out-of-range values raise :class:`cmd_env.errors.ParameterError` naming the argument (with the
closest valid key) and the allowed range.

Defaults: the common defaults are the dataclass defaults below; task-specific values (reward
weights and scales, reference ranges, episode length) live in ``configs/envs/<task>.yaml`` and
override them. User keyword arguments override both.
"""

from __future__ import annotations

import dataclasses
import difflib
import math
from dataclasses import dataclass, field, fields
from pathlib import Path
from typing import Any

import numpy as np

from cmd_env.envs import constraints as _lim
from cmd_env.errors import ParameterError

BACKENDS = ("analytic", "mujoco")
ACTION_MODES = ("torque", "u", "w")
ACCEL_MODES = ("total", "forced")
#: forms of the reward's tracking term (RewardConfig.track_form; index = the kernel's code)
TRACK_FORMS = ("gauss", "l1")
PARAM_FIELDS_RANDOMISABLE = (
    "m_p", "m_w", "h", "I_p", "I_wx", "I_wyz", "r_w", "k_vw", "k_vr", "k_rw",
)
SENSOR_CHANNELS = ("theta_p", "theta_p_dot", "v_x", "v_y", "phi_dot", "pose")


def _closest(key: str, allowed) -> str:
    m = difflib.get_close_matches(key, list(allowed), n=1)
    return f"did you mean {m[0]!r}?" if m else ""


def _check_range(name, val, lo=None, hi=None, lo_open=False, integer=False):
    if isinstance(val, (bool, np.bool_)):
        raise ParameterError(name, val, "a number, not a bool")
    try:
        fval = float(val)
    except (TypeError, ValueError):
        raise ParameterError(name, val, "a real number") from None
    if integer and (fval != int(fval)):
        raise ParameterError(name, val, "an integer")
    ok = math.isfinite(fval)
    if ok and lo is not None:
        ok = fval > lo if lo_open else fval >= lo
    if ok and hi is not None:
        ok = fval <= hi
    if not ok:
        lo_s = "-inf" if lo is None else f"{lo}"
        hi_s = "inf" if hi is None else f"{hi}"
        br = "(" if lo_open or lo is None else "["
        raise ParameterError(name, val, f"finite, in {br}{lo_s}, {hi_s}]")
    return int(fval) if integer else fval


def _bool(name, val):
    """A real bool (``bool("no")`` is True: strings and numbers are refused)."""
    if not isinstance(val, (bool, np.bool_)):
        raise ParameterError(name, val, "True or False (a YAML/JSON bool)")
    return bool(val)


def _pair(name, val, lo=None, hi=None):
    """A (low, high) pair with low <= high."""
    try:
        a, b = val
    except (TypeError, ValueError):
        raise ParameterError(name, val, "a pair [low, high]") from None
    a = _check_range(f"{name}[0]", a, lo, hi)
    b = _check_range(f"{name}[1]", b, lo, hi)
    if a > b:
        raise ParameterError(name, val, "low <= high")
    return (a, b)


def _vector(name, val, n, lo=None, hi=None, lo_open=False):
    try:
        seq = list(val)
    except TypeError:
        raise ParameterError(name, val, f"a sequence of {n} numbers") from None
    if len(seq) != n:
        raise ParameterError(name, val, f"a sequence of {n} numbers")
    return tuple(_check_range(f"{name}[{i}]", x, lo, hi, lo_open) for i, x in enumerate(seq))


class _Section:
    """Mixin: build from a dict with unknown-key errors, then validate."""

    @classmethod
    def from_dict(cls, data: dict | None, prefix: str):
        if data is None:
            data = {}
        if isinstance(data, cls):
            return data
        if not isinstance(data, dict):
            raise ParameterError(prefix, data, f"a dict with keys {sorted(f.name for f in fields(cls))}")
        names = {f.name for f in fields(cls)}
        for k in data:
            if k not in names:
                raise ParameterError(
                    f"{prefix}.{k}" if prefix else k, data[k],
                    f"a known key ({', '.join(sorted(names))})", _closest(k, names),
                )
        obj = cls(**data)
        obj.validate(prefix)
        return obj

    def merged(self, data: dict | None, prefix: str):
        """A copy with the keys of ``data`` replaced (validated)."""
        if not data:
            return self
        base = dataclasses.asdict(self)
        base.update(data)
        return type(self).from_dict(base, prefix)

    def validate(self, prefix: str):  # pragma: no cover - overridden
        pass


@dataclass
class ConstraintConfig(_Section):
    """The paper's bounds, reported every step (section V; Fig. 5 values). The defaults are
    those of :mod:`cmd_env.envs.constraints`; the env exposes the active ones as
    ``env.unwrapped.constraint_spec`` (:class:`~cmd_env.envs.constraints.ConstraintSpec`)."""

    theta_bar_p: float = _lim.THETA_P
    """Lean-angle bound |theta_p| <= theta_bar_p [rad] (Fig. 5: 0.6)."""
    w_bar_1: float = _lim.V_X_DOT
    """Body acceleration bound |v_x_dot| <= w_bar_1 [m/s^2] (Fig. 5: 2)."""
    w_bar_2: float = _lim.PHI_DDOT
    """Yaw acceleration bound |phi_ddot| <= w_bar_2 [rad/s^2] (Fig. 5: 4)."""
    accel_mode: str = "total"
    """"total": constrain v_x_dot (eq 81); "forced": constrain v_x_dot - v_y phi_dot (eq 94),
    the inertial acceleration of B along b_x (without the rotating-frame term)."""
    tau_limit: float | None = None
    """Wheel torque limit [N m]; None -> params.tau_max."""
    roll_max: float = _lim.ROLL
    """MuJoCo only: roll bound |roll| <= roll_max [rad]."""
    normal_force_min: float = _lim.NORMAL_FORCE_MIN
    """MuJoCo only: lift-off when a wheel's normal force is <= normal_force_min [N]."""

    def validate(self, prefix):
        p = prefix + "."
        self.theta_bar_p = _check_range(p + "theta_bar_p", self.theta_bar_p, 0.0, math.pi / 2, lo_open=True)
        self.w_bar_1 = _check_range(p + "w_bar_1", self.w_bar_1, 0.0, None, lo_open=True)
        self.w_bar_2 = _check_range(p + "w_bar_2", self.w_bar_2, 0.0, None, lo_open=True)
        if self.accel_mode not in ACCEL_MODES:
            raise ParameterError(p + "accel_mode", self.accel_mode, f"one of {ACCEL_MODES}")
        if self.tau_limit is not None:
            self.tau_limit = _check_range(p + "tau_limit", self.tau_limit, 0.0, None, lo_open=True)
        self.roll_max = _check_range(p + "roll_max", self.roll_max, 0.0, math.pi / 2, lo_open=True)
        self.normal_force_min = _check_range(p + "normal_force_min", self.normal_force_min, 0.0, None)


@dataclass
class RewardConfig(_Section):
    """Reward of one step (every term is reported in ``info["reward_terms"]``)::

        r = w_alive                                    alive
          + w_track exp(-sum_j (e_j / s_j)^2)          tracking, in [0, w_track] (track_form "gauss";
                                                       "l1": w_track / (1 + sum_j |e_j / s_j|))
          - w_effort mean_i (tau_i / tau_max)^2        effort, in [-w_effort, 0]
          - w_constraint mean_c min(1, excess_c)       constraint, in [-w_constraint, 0]
          - w_fall [terminated: fall or divergence]    fall

    ``excess_c = max(0, |c| / c_bar - 1)`` for each active constraint (4 on the analytic
    backend, 6 on MuJoCo; ``lift_off`` counts 1 when violated), averaged so the term's range
    does not depend on the backend. With ``w_alive >= w_effort + w_constraint`` (the defaults:
    1 >= 0.05 + 0.5) every step before termination earns ``r >= 0``, so a fall -- which ends
    the episode and costs ``w_fall`` -- is never better than staying up
    (tests/envs/test_rewards.py)."""

    w_alive: float = 1.0
    w_track: float = 1.0
    w_effort: float = 0.05
    w_constraint: float = 0.5
    w_fall: float = 10.0
    track_scale: tuple = ()
    """Scales s_j of the task's tracking errors, in the units of the errors (task yaml)."""
    track_form: str = "gauss"
    """The tracking term: "gauss" ``exp(-sum_j (e_j / s_j)^2)`` (the default) or "l1" ``1 / (1 +
    sum_j |e_j / s_j|)``. Both lie in [0, 1] and peak at e = 0; the Gaussian's gradient vanishes a
    few scales away from the target, the l1 form's decays only as ``1 / d^2`` -- measured on
    Position: PPO on the Gaussian term learned to stay up and circle the waypoints (tracking term
    ~0 for the whole episode, heading RMS 7-16 rad). A training choice: the harness scores
    tracking RMS whatever the reward."""

    def validate(self, prefix):
        p = prefix + "."
        for n in ("w_alive", "w_track", "w_effort", "w_constraint", "w_fall"):
            setattr(self, n, _check_range(p + n, getattr(self, n), 0.0, None))
        try:
            ts = tuple(self.track_scale)
        except TypeError:
            raise ParameterError(p + "track_scale", self.track_scale, "a sequence of numbers > 0") from None
        self.track_scale = tuple(
            _check_range(f"{p}track_scale[{i}]", s, 0.0, None, lo_open=True) for i, s in enumerate(ts)
        )
        if self.track_form not in TRACK_FORMS:
            raise ParameterError(p + "track_form", self.track_form, f"one of {TRACK_FORMS}")


@dataclass
class PushConfig(_Section):
    """Push disturbances: impulsive changes of the body velocities at random times."""

    enabled: bool = False
    interval: tuple = (2.0, 4.0)
    """Time between pushes [s], uniform in [low, high]."""
    dv_max: tuple = (0.3, 0.3, 1.0)
    """Largest |change| of (v_x [m/s], v_y [m/s], theta_p_dot [rad/s]) of one push; each
    component uniform in [-max, max]."""

    def validate(self, prefix):
        p = prefix + "."
        self.enabled = _bool(p + "enabled", self.enabled)
        self.interval = _pair(p + "interval", self.interval, 0.0)
        if self.interval[0] <= 0:
            raise ParameterError(p + "interval", self.interval, "low > 0")
        self.dv_max = _vector(p + "dv_max", self.dv_max, 3, 0.0)


@dataclass
class RobustnessConfig(_Section):
    """Seeded robustness options (all off by default except where a task yaml enables them)."""

    param_randomization: dict = field(default_factory=dict)
    """{parameter: fraction}: each episode, parameter *= U(1 - f, 1 + f). Keys among
    m_p, m_w, h, I_p, I_wx, I_wyz, r_w, k_vw, k_vr, k_rw; 0 <= f < 1."""
    roller_friction_scale: tuple | None = None
    """(low, high): each episode k_vr *= U(low, high) (roller-friction change)."""
    sensor_noise: dict = field(default_factory=dict)
    """{channel: std} white Gaussian noise per step on theta_p [rad], theta_p_dot [rad/s],
    v_x, v_y [m/s], phi_dot [rad/s], pose (x, y [m], phi [rad])."""
    sensor_bias: dict = field(default_factory=dict)
    """{channel: std}: a constant bias per episode, Gaussian with this std (same channels)."""
    action_delay: float = 0.0
    """Actuator delay [s]: the torque applied is the one commanded ``action_delay`` earlier. The
    delay line works in control periods: ``round(action_delay / dt)`` of them
    (``EnvConfig.delay_steps``; a delay that is not a whole number of periods is rounded to the
    nearest); 0 <= action_delay <= 1 s and shorter than the episode."""
    actuator_lag: float = 0.0
    """First-order actuator lag time constant [s] (0 = none); exact discretisation per period."""
    push: Any = None

    def validate(self, prefix):
        p = prefix + "."
        if not isinstance(self.param_randomization, dict):
            raise ParameterError(p + "param_randomization", self.param_randomization, "a dict {param: fraction}")
        pr = {}
        for k, f in self.param_randomization.items():
            if k not in PARAM_FIELDS_RANDOMISABLE:
                raise ParameterError(f"{p}param_randomization.{k}", f,
                                     f"a key among {PARAM_FIELDS_RANDOMISABLE}",
                                     _closest(k, PARAM_FIELDS_RANDOMISABLE))
            hi = 0.99
            pr[k] = _check_range(f"{p}param_randomization.{k}", f, 0.0, hi)
        self.param_randomization = pr
        if self.roller_friction_scale is not None:
            self.roller_friction_scale = _pair(p + "roller_friction_scale", self.roller_friction_scale, 0.0)
        for name in ("sensor_noise", "sensor_bias"):
            d = getattr(self, name)
            if not isinstance(d, dict):
                raise ParameterError(p + name, d, "a dict {channel: std}")
            out = {}
            for k, s in d.items():
                if k not in SENSOR_CHANNELS:
                    raise ParameterError(f"{p}{name}.{k}", s, f"a channel among {SENSOR_CHANNELS}",
                                         _closest(k, SENSOR_CHANNELS))
                out[k] = _check_range(f"{p}{name}.{k}", s, 0.0)
            setattr(self, name, out)
        self.action_delay = _check_range(p + "action_delay", self.action_delay, 0.0, 1.0)
        self.actuator_lag = _check_range(p + "actuator_lag", self.actuator_lag, 0.0, 10.0)
        self.push = PushConfig.from_dict(
            dataclasses.asdict(self.push) if isinstance(self.push, PushConfig) else self.push, p + "push"
        )


@dataclass
class EnvConfig(_Section):
    """All options of a cmd_env environment (keyword arguments of the env constructors)."""

    backend: str = "analytic"
    """"analytic" (cmd_env.model, RK4) or "mujoco" (cmd_env.mujoco, rollers in contact)."""
    params: Any = "paper"
    """A CMDParams or a preset name ("paper", "prototype")."""
    action_mode: str = "torque"
    """"torque": a in [-1,1]^n_w, tau = a tau_max; "u": a in [-1,1]^3, u = a * u_scale,
    tau = Lambda^+ u; "w": a in [-1,1]^3, w = a * w_scale through the PFL (eqs 51-54)."""
    dt: float = 0.01
    """Control period [s] (100 Hz)."""
    substeps: int = 2
    """Physics substeps per control period (analytic RK4 step dt/substeps = 5 ms)."""
    episode_seconds: float = 10.0
    """Episode length [s] (task yaml): every env truncates after
    ``max_episode_steps = round(episode_seconds / dt)`` control periods, and references are
    generated for this horizon, so one seed gives the same scenario at any ``dt``."""
    fall_threshold: float = 1.2
    """Termination when |theta_p| > fall_threshold [rad] (<= 1.8 rad: the PFL input transform
    is singular where cos(theta_p) = -i, ~2.1 rad for the paper's parameters)."""
    privileged: bool = False
    """Append the true full state to the observation."""
    init_theta_p: float = 0.05
    """Initial lean angle uniform in [-init, init] [rad]."""
    init_velocity: float = 0.05
    """Initial v_x, v_y [m/s], phi_dot, theta_p_dot [rad/s] uniform in [-init, init]."""
    w_scale: tuple = (4.0, 8.0, 40.0)
    """w = a * w_scale: (v_x_dot [m/s^2], phi_ddot [rad/s^2], theta_p_ddot [rad/s^2])."""
    u_scale: tuple | None = None
    """u = a * u_scale [N, N, N m]; None -> the largest |u_j| with |tau_i| <= tau_max."""
    constraints: Any = None
    reward: Any = None
    robustness: Any = None
    task: Any = None
    """Task-specific options (reference ranges, path types): see each task's docstring."""
    mujoco: Any = None
    """Extra keyword arguments for cmd_env.mujoco.sim.MujocoCMD (e.g. n_rollers)."""
    render_width: int = 480
    render_height: int = 360
    render_quality: str = "fast"
    """"fast" (no shadows/multisampling/reflections, ~17 ms a frame with software GL) or
    "full" (the MuJoCo model's own visual settings, ~260 ms)."""

    def validate(self, prefix=""):
        p = prefix + "." if prefix else ""
        if self.backend not in BACKENDS:
            raise ParameterError(p + "backend", self.backend, f"one of {BACKENDS}", _closest(str(self.backend), BACKENDS))
        if self.action_mode not in ACTION_MODES:
            raise ParameterError(p + "action_mode", self.action_mode, f"one of {ACTION_MODES}",
                                 _closest(str(self.action_mode), ACTION_MODES))
        self.dt = _check_range(p + "dt", self.dt, 0.0, 0.1, lo_open=True)
        self.substeps = _check_range(p + "substeps", self.substeps, 1, 1000, integer=True)
        self.episode_seconds = _check_range(p + "episode_seconds", self.episode_seconds, 0.0, 1e6, lo_open=True)
        if self.max_episode_steps < 1:
            raise ParameterError(p + "episode_seconds", self.episode_seconds, f">= dt = {self.dt} s (one period)")
        self.fall_threshold = _check_range(p + "fall_threshold", self.fall_threshold, 0.0, 1.8, lo_open=True)
        if not isinstance(self.privileged, (bool, np.bool_)):
            raise ParameterError(p + "privileged", self.privileged, "True or False")
        self.privileged = bool(self.privileged)
        self.init_theta_p = _check_range(p + "init_theta_p", self.init_theta_p, 0.0, 0.5)
        self.init_velocity = _check_range(p + "init_velocity", self.init_velocity, 0.0, 2.0)
        self.w_scale = _vector(p + "w_scale", self.w_scale, 3, 0.0, None, lo_open=True)
        if self.u_scale is not None:
            self.u_scale = _vector(p + "u_scale", self.u_scale, 3, 0.0, None, lo_open=True)
        self.constraints = ConstraintConfig.from_dict(_as_dict(self.constraints), p + "constraints")
        self.reward = RewardConfig.from_dict(_as_dict(self.reward), p + "reward")
        self.robustness = RobustnessConfig.from_dict(_as_dict(self.robustness), p + "robustness")
        if self.task is None:
            self.task = {}
        if not isinstance(self.task, dict):
            raise ParameterError(p + "task", self.task, "a dict of task options")
        if self.mujoco is None:
            self.mujoco = {}
        if not isinstance(self.mujoco, dict):
            raise ParameterError(p + "mujoco", self.mujoco, "a dict of MujocoCMD keyword arguments")
        self.render_width = _check_range(p + "render_width", self.render_width, 16, 4096, integer=True)
        self.render_height = _check_range(p + "render_height", self.render_height, 16, 4096, integer=True)
        if self.render_quality not in ("fast", "full"):
            raise ParameterError(p + "render_quality", self.render_quality, "'fast' or 'full'")
        if self.delay_steps >= self.max_episode_steps:
            raise ParameterError(p + "robustness.action_delay", self.robustness.action_delay,
                                 f"< the episode's {self.episode_seconds} s ({self.max_episode_steps} control "
                                 f"periods of {self.dt} s), else no action ever acts")
        if self.constraints.theta_bar_p >= self.fall_threshold:
            raise ParameterError(p + "constraints.theta_bar_p", self.constraints.theta_bar_p,
                                 f"< fall_threshold = {self.fall_threshold}")


def _max_steps(self) -> int:
    """``round(episode_seconds / dt)``: the episode length in control periods."""
    return int(round(self.episode_seconds / self.dt))


def _delay_steps(self) -> int:
    """``round(robustness.action_delay / dt)``: the actuator delay in control periods."""
    return int(round(self.robustness.action_delay / self.dt))


EnvConfig.max_episode_steps = property(_max_steps)
EnvConfig.delay_steps = property(_delay_steps)


def _as_dict(x):
    if x is None:
        return {}
    if dataclasses.is_dataclass(x):
        return dataclasses.asdict(x)
    return x


def _deep_merge(base: dict, over: dict) -> dict:
    out = dict(base)
    for k, v in over.items():
        if isinstance(v, dict) and isinstance(out.get(k), dict) and k not in ("params",):
            out[k] = _deep_merge(out[k], v)
        else:
            out[k] = v
    return out


def task_yaml_path(task_name: str) -> Path:
    from cmd_env import configs_dir

    return configs_dir() / "envs" / f"{task_name}.yaml"


def load_task_defaults(task) -> dict:
    """A task's defaults: its class's ``defaults`` overridden by its YAML
    (``configs/envs/<config_name>.yaml``, optional for a task whose class has defaults).
    ``task``: a Task class or a config name (then the YAML is required)."""
    import yaml

    base = {}
    if isinstance(task, type):
        base, task = dict(task.defaults), task.config_name
        path = task_yaml_path(task)
        if not path.is_file():
            return base
    path = task_yaml_path(task)
    if not path.is_file():
        raise FileNotFoundError(
            f"task defaults {path} not found: cmd_env envs read their reward weights and reference "
            "ranges from configs/envs/ (set CMD_BENCH_CONFIGS to the configs directory)"
        )
    try:
        with open(path) as f:
            data = yaml.safe_load(f) or {}
    except yaml.YAMLError as e:
        raise ParameterError(str(path), "<unparsable YAML>", "a valid YAML mapping of EnvConfig fields",
                             str(e).replace("\n", " ")) from None
    if not isinstance(data, dict):
        raise ParameterError(str(path), data, "a YAML mapping")
    return _deep_merge(base, data)


def make_config(task_name, kwargs: dict) -> EnvConfig:
    """Task defaults (:func:`load_task_defaults`; ``task_name`` a Task class or a config
    name), overridden by ``kwargs`` (nested dicts merged), validated."""
    names = {f.name for f in fields(EnvConfig)}
    for k in kwargs:
        if k == "max_episode_steps":
            raise ParameterError(k, kwargs[k], "no such env option: the episode length is episode_seconds [s] "
                                 "(max_episode_steps = round(episode_seconds / dt))",
                                 "gymnasium.make(id, max_episode_steps=n) and the batched envs' "
                                 "max_episode_steps= only cut an episode shorter")
        if k not in names:
            raise ParameterError(k, kwargs[k], "a known keyword argument", _closest(k, names))
    data = _deep_merge(load_task_defaults(task_name), {k: _as_dict(v) if k != "params" else v
                                                       for k, v in kwargs.items()})
    return EnvConfig.from_dict(data, "")
