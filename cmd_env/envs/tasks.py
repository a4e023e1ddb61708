"""The common base of the tasks, and the task registry (one file per task).

A task is one module (plus, optionally, ``configs/envs/<config_name>.yaml``) that declares a
:class:`Task` subclass decorated with :func:`register_task`: its observation and tracking-error
spec, its reference data ``R`` and schedule (``reset``: draw at reset; ``update_kernel``: the
compiled per-step update), its compiled observation/error kernel (``kernel``), its reward and
termination (``reward_kernel``, ``termination_kernel``: compiled kernels, e.g. those of
:mod:`cmd_env.envs.rewards`), its ``info`` columns and its defaults (``defaults``: any
:class:`~cmd_env.envs.config.EnvConfig` fields -- episode length, reward weights and scales,
task options; the YAML, if present, overrides them). Registration defines ``<name>Env`` and
``<name>VectorEnv`` in the task's module, registers ``cmd_env/<name>-v0`` (and
``-Analytic-v0``, ``-MuJoCo-v0``) with Gymnasium, and the fused compiled step -- the one step
path of every env -- is generated from the four kernels (:mod:`cmd_env.envs._fused`). Nothing
else has to be edited (tests/envs/test_task_registry.py registers ``tests/data/tasks/spin_task.py``).

A task is vectorised over ``N`` environments (arrays with a leading axis ``N``); the single env
is ``N = 1``. The task sees only the state ``(p, v)`` (true, for rewards and scoring) and the
measured state (with sensor noise and bias, for observations), never the backend.

References are drawn at reset (numpy, counter-based random streams); the per-step work -- the
reference update, the observation/error, termination and reward -- runs in small compiled
kernels (:func:`cmd_env.model._fast.jit`) that loop over the envs, one set per task module.
"""

from __future__ import annotations

import math
import re
import sys
from dataclasses import dataclass

import numpy as np

from cmd_env.envs import _kernels, rng
from cmd_env.errors import ParameterError
from cmd_env.envs.config import _Section, _check_range, _pair
from cmd_env.model._fast import jit
from cmd_env.model.kinematics import body_to_inertial, inertial_to_body

ALL = slice(None)  # "every env" selector (CMDCore._offset)

# the limits of the state, one definition: observation bounds of the sensors and references,
# and the divergence thresholds of the core
V_LIMIT = 50.0  # m/s: v_x, v_y
W_LIMIT = 200.0  # rad/s: phi_dot, theta_p_dot
POS_LIMIT = 100.0  # m: positions
NO_INDEX = np.zeros(0, dtype=np.int64)  # the kernels' "every env" selector


@jit
def wrap_angle(a):
    """Angle wrapped to [-pi, pi) (scalars in the kernels, or numpy arrays)."""
    return (a + math.pi) % (2 * math.pi) - math.pi


# the model's kinematics (numpy functions of scalars or arrays), compiled for the task kernels
world_to_body = jit(inertial_to_body)
body_to_inertial = jit(body_to_inertial)


@jit(inline=True)
def pose_error(p, ref, q, j):
    """``(x_r - x, y_r - y, wrap(phi_r - phi))`` of state row ``q`` of ``p`` against reference
    row ``j`` of ``ref`` (columns x, y, phi): the Position and Trajectory tasks' error."""
    return ref[j, 0] - p[q, 0], ref[j, 1] - p[q, 1], wrap_angle(ref[j, 2] - p[q, 2])


@dataclass
class NoOptions(_Section):
    """This task has no options."""

    def validate(self, prefix):
        pass


#: the task registry: name -> Task subclass (filled by :func:`register_task`)
TASKS: dict = {}


def _snake(name: str) -> str:
    return re.sub(r"(?<!^)(?=[A-Z])", "_", name).lower()


def register_task(cls=None, *, gym_ids: bool = True):
    """Class decorator: add a :class:`Task` subclass to :data:`TASKS`, define ``<name>Env``
    and ``<name>VectorEnv`` in its module (importable, so envs pickle) and, with
    ``gym_ids``, register its Gymnasium IDs. Returns the class."""
    if cls is None:
        return lambda c: register_task(c, gym_ids=gym_ids)
    if not (isinstance(cls, type) and issubclass(cls, Task)) or cls is Task:
        raise TypeError(f"register_task decorates a Task subclass; got {cls!r}")
    if not isinstance(cls.name, str) or not re.fullmatch(r"[A-Z][A-Za-z0-9]*", cls.name):
        raise ParameterError(f"{cls.__qualname__}.name", cls.name, "a CamelCase identifier (the env ID's name)")
    if "config_name" not in cls.__dict__:
        cls.config_name = _snake(cls.name)
    check_task_class(cls)
    old = TASKS.get(cls.name)
    if old is not None and (old.__module__, old.__qualname__) != (cls.__module__, cls.__qualname__):
        raise ParameterError(f"{cls.__qualname__}.name", cls.name, f"a name not taken (by {old.__module__})")
    TASKS[cls.name] = cls
    from cmd_env.envs.env import env_class
    from cmd_env.envs.vector import vector_class

    mod = sys.modules[cls.__module__]
    for make in (env_class, vector_class):
        c = make(cls)
        setattr(mod, c.__name__, c)
    if gym_ids:
        from cmd_env.envs.registration import register_task_ids

        register_task_ids(cls.name, cls.__module__)
    return cls


def check_task_class(task_cls):
    """A TypeError for a task class the core cannot run: an ``obs_spec`` / ``error_spec`` /
    ``info_columns`` of the wrong form, or a kernel that is missing or not importable by name
    (:func:`cmd_env.envs._fused.check_kernels`)."""
    for attr, width in (("obs_spec", 4), ("error_spec", 2), ("info_columns", 4)):
        spec = getattr(task_cls, attr)
        if not isinstance(spec, tuple) or any(not isinstance(s, tuple) or len(s) != width for s in spec):
            raise TypeError(f"{task_cls.__name__}.{attr} must be a tuple of {width}-tuples")
    if "update" in vars(task_cls) or "observe_error" in vars(task_cls):
        raise TypeError(f"{task_cls.__name__} overrides update/observe_error: the per-step work of a task is its "
                        "compiled kernels (update_kernel, kernel), which the fused step runs")
    from cmd_env.envs._fused import check_kernels

    check_kernels(task_cls)


class Task:
    """Base class: subclasses set the class attributes and the kernels."""

    name = "Task"
    config_name = "task"
    #: defaults of the task's env options (EnvConfig fields; the task YAML overrides them)
    defaults: dict = {}
    Options = NoOptions
    #: (name, SI unit, low, high) of the task's part of the observation
    obs_spec: tuple = ()
    #: (name, SI unit) of the tracking error used for the reward and reported in info
    error_spec: tuple = ()

    def __init__(self, n_envs: int, options, dt: float, horizon: float):
        self.n = int(n_envs)
        self.opt = options
        self.dt = float(dt)
        self.horizon = float(horizon)
        self.R = np.zeros((self.n, 0))  # reference data read by the kernels (set by subclasses)

    def reset(self, idx: np.ndarray, key: np.ndarray) -> None:
        """Sample new references for envs ``idx`` (``key`` their episode keys)."""

    #: the compiled reference update ``update_kernel(R, sel, t)``: evaluate the rows ``R`` of
    #: envs ``sel`` (indices; empty = every env) at times ``t`` (after each step's time
    #: advance, and at reset)
    update_kernel = _kernels.no_update

    #: the compiled observation/error kernel ``kernel(R, sel, S, tobs, err)``: for the envs
    #: ``sel`` (indices; empty = every env) write the task observation ``tobs`` (len, k) from
    #: the measured state ``S[2]``, ``S[3]`` (p, v) and the tracking error ``err`` (len, e), SI
    #: units, from the true state ``S[0]``, ``S[1]`` (the state rows are those envs');
    #: ``R`` the reference data. The base class has none (zero-width ``tobs`` and ``err``).
    kernel = _kernels.no_observe

    #: the task's compiled reward ``reward_kernel(s, w, rec, R, j) -> float`` and termination
    #: ``termination_kernel(s, w, R, j) -> bool`` (signatures: :mod:`cmd_env.envs.rewards`).
    #: Every task declares both (the base class: None, refused by :func:`register_task`).
    reward_kernel = None
    termination_kernel = None

    #: the task's entries of ``info``: ``(key, start, stop, kind)`` -- columns ``start:stop`` of
    #: ``R`` (copied into the step record by the kernels), ``kind`` "f" (a float array) or "i"
    #: (one column, an integer code)
    info_columns: tuple = ()


# ----------------------------------------------------------------------------- piecewise-constant
@jit
def draw_segments(key, idx, n_u, lo, hi, scale, zero_prob, starts, values):
    """Segment schedules of envs ``idx`` (episode keys ``key``): segment ``c`` uses draw
    number ``c + 1`` (``n_u`` numbers ``u``) of the reference stream, so the first segments do
    not depend on the horizon. Duration ``lo + (hi - lo) u_0``; starts are the running sums
    (the first is 0); value ``i`` is ``(2 u_{1+i} - 1) scale_i``, or 0 for all three if
    ``u_4 < zero_prob`` (``n_u = 5``)."""
    K = starts.shape[1]
    for q in range(key.shape[0]):
        j = idx[q]
        acc = 0.0
        for c in range(K):
            starts[j, c] = acc
            d = lo + (hi - lo) * rng.uniform1(key[q], rng.STREAM_REFERENCE, c + 1, n_u, 0)
            acc = d if c == 0 else acc + d
            zero = n_u > 4 and rng.uniform1(key[q], rng.STREAM_REFERENCE, c + 1, n_u, 4) < zero_prob
            for i in range(3):
                u = rng.uniform1(key[q], rng.STREAM_REFERENCE, c + 1, n_u, 1 + i)
                values[j, c, i] = 0.0 if zero else (2 * u - 1) * scale[i]


@dataclass
class PiecewiseOptions(_Section):
    """Options of a piecewise-constant reference: segments of random duration, values uniform
    in [-max, max] per component, a segment is zero with probability ``zero_prob``."""

    segment_duration: tuple = (2.0, 4.0)
    ref_max: tuple = (0.5, 0.5, 2.0)
    zero_prob: float = 0.1

    def validate(self, prefix):
        p = prefix + "."
        self.segment_duration = _pair(p + "segment_duration", self.segment_duration, 0.0)
        if self.segment_duration[0] <= 0:
            raise ParameterError(p + "segment_duration", self.segment_duration, "low > 0 [s]")
        try:
            rm = tuple(self.ref_max)
        except TypeError:
            rm = ()
        if len(rm) != 3:
            raise ParameterError(p + "ref_max", self.ref_max, "three numbers >= 0")
        self.ref_max = tuple(_check_range(f"{p}ref_max[{i}]", x, 0.0) for i, x in enumerate(rm))
        self.zero_prob = _check_range(p + "zero_prob", self.zero_prob, 0.0, 1.0)


class SegmentedTask(Task):
    """A task whose reference is a piecewise-constant 3-vector: segments of random duration
    (shared by the velocity tasks and Position)."""

    update_kernel = _kernels.segment_update

    def _init_segments(self, min_duration: float):
        K = self.K = int(math.ceil(self.horizon / min_duration)) + 1
        # the rows of R (cmd_env.envs._kernels.segment_update): [ref, next start, starts, values]
        self.R = np.zeros((self.n, 4 + 4 * K))
        self._bind_views()

    def _bind_views(self):
        K = self.K
        self.ref = self.R[:, 0:3]
        self.starts = self.R[:, 4:4 + K]
        self.values = self.R[:, 4 + K:].reshape(self.n, K, 3)
        assert np.shares_memory(self.values, self.R)

    def _grow(self, K: int) -> None:
        """Room for ``K`` segments per env (an explicit schedule longer than the drawn ones);
        the other envs' schedules are kept (their unused starts are +inf)."""
        old_R, old_K = self.R, self.K
        self.K = K
        self.R = np.zeros((self.n, 4 + 4 * K))
        self.R[:, 0:4] = old_R[:, 0:4]
        self.R[:, 4:4 + K] = np.inf
        self.R[:, 4:4 + old_K] = old_R[:, 4:4 + old_K]
        self._bind_views()
        self.values[:, :old_K] = old_R[:, 4 + old_K:].reshape(self.n, old_K, 3)

    def __getstate__(self):
        d = self.__dict__.copy()
        for k in ("ref", "starts", "values"):  # (views of R: bound again to the unpickled R)
            d.pop(k, None)
        return d

    def __setstate__(self, d):
        self.__dict__.update(d)
        self._bind_views()

    def _draw_segments(self, idx, key, n_u: int, duration, scale, zero_prob: float = -1.0):
        """Draw the schedule of the envs ``idx`` (:func:`draw_segments`)."""
        draw_segments(np.asarray(key, dtype=np.uint64), np.asarray(idx, dtype=np.int64), n_u, float(duration[0]),
                      float(duration[1]), np.asarray(scale, dtype=float), float(zero_prob), self.starts, self.values)

    info_columns = (("reference", 0, 3, "f"),)

    def set_schedule(self, j: int, rows) -> None:
        """Replace env ``j``'s drawn schedule by an explicit one (reset option ``reference``):
        ``rows`` = ``[[t_start, r_0, r_1, r_2], ...]``, the first start 0, starts increasing [s];
        each value is held from its start until the next start (the last until the end). Values
        must lie within the task observation's bounds of the reference entries."""
        from cmd_env.errors import ParameterError

        try:
            a = np.array(rows, dtype=float)
        except (TypeError, ValueError):
            raise ParameterError("options.reference", rows, "rows [t_start, r_0, r_1, r_2] of numbers") from None
        if a.ndim == 1 and a.shape == (4,):
            a = a[None]
        if a.ndim != 2 or a.shape[1] != 4 or len(a) == 0:
            raise ParameterError("options.reference", rows, "a non-empty list of rows [t_start, r_0, r_1, r_2]")
        if not np.isfinite(a).all():
            raise ParameterError("options.reference", rows, "finite numbers")
        if a[0, 0] != 0.0 or np.any(np.diff(a[:, 0]) <= 0):
            raise ParameterError("options.reference[:, 0]", a[:, 0].tolist(), "starts 0 then strictly increasing [s]")
        if len(a) > self.K:
            self._grow(len(a))
        for i, (name, unit, lo, hi) in enumerate(self.obs_spec[:3]):
            bad = (a[:, 1 + i] < lo) | (a[:, 1 + i] > hi)
            if bad.any():
                raise ParameterError(f"options.reference[:, {1 + i}] ({name})", float(a[bad, 1 + i][0]),
                                     f"[{lo:g}, {hi:g}] {unit} (the observation bounds)")
        self.starts[j, :] = np.inf
        self.starts[j, :len(a)] = a[:, 0]
        self.values[j, :, :] = 0.0
        self.values[j, :len(a)] = a[:, 1:]


class PiecewiseConstantTask(SegmentedTask):
    """A task whose reference is a piecewise-constant 3-vector (velocity tasks)."""

    Options = PiecewiseOptions

    def __init__(self, n_envs, options, dt, horizon):
        super().__init__(n_envs, options, dt, horizon)
        for i, m in enumerate(options.ref_max):  # the references are observations 5-7: not clipped
            name, unit, _, hi = self.obs_spec[i]
            if m > hi:
                raise ParameterError(f"task.ref_max[{i}]", m, f"<= {hi:g} {unit}, the bound of the observation "
                                     f"{name!r} (a larger reference would be clipped in the observation)")
        self._init_segments(max(options.segment_duration[0], dt))

    def reset(self, idx, key):
        self._draw_segments(idx, key, 5, self.opt.segment_duration, self.opt.ref_max, self.opt.zero_prob)
