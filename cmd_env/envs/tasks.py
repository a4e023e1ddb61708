"""The common base of the tasks: reference generation, task observation, tracking error.

A task is vectorised over ``N`` environments (arrays with a leading axis ``N``); the single env
is ``N = 1``. The task sees only the state ``(p, v)`` (true, for rewards and scoring) and the
measured state (with sensor noise and bias, for observations), never the backend.

References are drawn at reset (numpy, counter-based random streams); the per-step work -- the
reference update and :meth:`Task.observe_error` -- runs in small compiled kernels
(:func:`cmd_env.model._fast.jit`) that loop over the envs, one per task module.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from cmd_env.envs import _kernels, rng
from cmd_env.errors import ParameterError
from cmd_env.envs.config import _Section, _check_range, _pair
from cmd_env.model._fast import jit
from cmd_env.model.kinematics import body_to_inertial, inertial_to_body

ALL = slice(None)  # "every env" selector for Task.update / Task.observe_error
NO_INDEX = np.zeros(0, dtype=np.int64)  # the kernels' "every env" selector


@jit
def wrap_angle(a):
    """Angle wrapped to [-pi, pi) (scalars in the kernels, or numpy arrays)."""
    return (a + math.pi) % (2 * math.pi) - math.pi


# the model's kinematics (numpy functions of scalars or arrays), compiled for the task kernels
world_to_body = jit(inertial_to_body)
body_to_inertial = jit(body_to_inertial)


def kernel_index(sel) -> np.ndarray:
    """``sel`` (``ALL`` or indices) as the kernels take it (an empty array means every env)."""
    return NO_INDEX if sel is ALL else np.asarray(sel, dtype=np.int64)


@dataclass
class NoOptions(_Section):
    """This task has no options."""

    def validate(self, prefix):
        pass


class Task:
    """Base class. Subclasses set the class attributes and implement the four methods."""

    name = "Task"
    config_name = "task"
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
        self.R = np.zeros((self.n, 0))  # reference data read by the kernel (set by subclasses)

    # -- to implement ---------------------------------------------------------------------------
    def reset(self, idx: np.ndarray, key: np.ndarray) -> None:
        """Sample new references for envs ``idx`` (``key`` their episode keys)."""

    def update(self, t: np.ndarray, sel=ALL, ahead: float = 0.0) -> None:
        """Evaluate the reference data ``R`` of envs ``sel`` (an index array or ``ALL``) at times
        ``t[sel] + ahead`` (``t`` has shape (N,); a step evaluates the end of the period,
        ``ahead = dt``, before the kernels advance ``t`` by the same addition)."""

    #: the task's compiled observation/error kernel ``kernel(R, sel, S, tobs, err)``: for the
    #: envs ``sel`` (kernel index) write the task observation ``tobs`` (len, k) from the measured
    #: state ``S[2]``, ``S[3]`` (p, v) and the tracking error ``err`` (len, e), SI units, from the
    #: true state ``S[0]``, ``S[1]`` (the state rows are those envs'); ``R`` the reference data
    kernel = None

    def observe_error(self, S, tobs, err, sel=ALL) -> None:
        """Run :attr:`kernel` on this task's reference data ``R``."""
        type(self).kernel(self.R, kernel_index(sel), S, tobs, err)

    def reference_info(self) -> dict:
        """The current reference (arrays with leading axis N), for ``info``."""
        return {}

    # -- helpers -------------------------------------------------------------------------------
    @staticmethod
    def _uniform(key, n, counter=0):
        return rng.uniform(key, rng.STREAM_REFERENCE, counter, n)

    @staticmethod
    def _segments(key, K, n):
        """(len(key), K, n) uniforms; segment j uses draw number j, so the first segments do
        not depend on K (the horizon)."""
        key = np.asarray(key, dtype=np.uint64)
        # one call for all K draws: a number depends only on (key, stream, counter, index), so
        # this equals stacking uniform(key, STREAM_REFERENCE, j + 1, n) over j bit for bit
        ctr = np.tile(np.arange(1, K + 1, dtype=np.uint64), len(key))
        return rng.uniform(np.repeat(key, K), rng.STREAM_REFERENCE, ctr, n).reshape(len(key), K, n)


# ----------------------------------------------------------------------------- piecewise-constant
def segment_update(task, t, sel=ALL, ahead=0.0):
    """``task.ref[sel] = task.values[sel, seg]`` with ``seg`` the last segment whose start
    ``task.starts`` (N, K), increasing along K, is ``<= t + 1e-9``
    (:func:`cmd_env.envs._kernels.segment_update`). A reset (``sel`` an index array) evaluates the
    segment of ``sel``; a step (``sel = ALL``, times only growing since the reset) re-evaluates
    only the envs whose next segment start ``task._next`` has been reached. Times ``t + ahead``."""
    _kernels.segment_update(t, ahead, kernel_index(sel), task.starts, task.values, task.ref, task._next)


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

    def _init_segments(self, min_duration: float):
        self.K = int(math.ceil(self.horizon / min_duration)) + 1
        self.starts = np.zeros((self.n, self.K))
        self.values = np.zeros((self.n, self.K, 3))
        self.ref = self.R = np.zeros((self.n, 3))
        self._next = np.zeros(self.n)  # start of each env's next segment (see segment_update)

    def _draw_segments(self, idx, key, n_u: int, duration, scale):
        """Draw the schedule of the envs ``idx``: durations uniform in ``duration``, values
        uniform in ``[-scale, scale]``; returns the uniforms ``u`` and the values (to adjust)."""
        u = self._segments(key, self.K, n_u)
        lo, hi = duration
        dur = lo + (hi - lo) * u[:, :, 0]
        self.starts[idx] = np.concatenate([np.zeros((len(idx), 1)), np.cumsum(dur[:, :-1], axis=1)], axis=1)
        return u, (2 * u[:, :, 1:4] - 1) * np.asarray(scale)

    def update(self, t, sel=ALL, ahead=0.0):
        segment_update(self, t, sel, ahead)

    def reference_info(self):
        return {"reference": self.ref.copy()}


class PiecewiseConstantTask(SegmentedTask):
    """A task whose reference is a piecewise-constant 3-vector (velocity tasks)."""

    Options = PiecewiseOptions

    def __init__(self, n_envs, options, dt, horizon):
        super().__init__(n_envs, options, dt, horizon)
        self._init_segments(max(options.segment_duration[0], dt))

    def reset(self, idx, key):
        u, vals = self._draw_segments(idx, key, 5, self.opt.segment_duration, self.opt.ref_max)
        vals[u[:, :, 4] < self.opt.zero_prob] = 0.0
        self.values[idx] = vals
