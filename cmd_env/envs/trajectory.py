"""Trajectory: follow time-parametrised paths that use the lateral freedom of the CMD."""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from cmd_env.envs import rng
from cmd_env.envs import trajectories as trj
from cmd_env.envs.config import _Section, _check_range, _closest, _pair
from cmd_env.envs.tasks import POS_LIMIT, Task, V_LIMIT, W_LIMIT, pose_error, register_task, world_to_body
from cmd_env.envs.rewards import fall_or_roll_over, tracking_reward
from cmd_env.model._fast import jit
from cmd_env.errors import ParameterError

POS_MAX, VMAX, WMAX = POS_LIMIT, V_LIMIT, W_LIMIT


def _default_ranges():
    return {
        # name: ((A lo, hi), (period lo, hi) [s], (W lo, hi))
        "sideways": [[0.3, 0.8], [6.0, 10.0], [0.0, 0.0]],
        "circle": [[0.3, 0.8], [8.0, 12.0], [0.0, 0.0]],
        "figure8": [[0.4, 0.8], [10.0, 14.0], [0.0, 0.0]],
        "pirouette": [[0.2, 0.5], [8.0, 12.0], [1.0, 3.0]],
        "gap": [[0.2, 0.4], [10.0, 12.0], [1.0, 2.0]],
    }


@dataclass
class TrajectoryOptions(_Section):
    """``paths``: path types sampled uniformly per episode (see
    :mod:`cmd_env.envs.trajectories`); ``ranges[path] = [[A lo, hi], [period lo, hi],
    [W lo, hi]]`` (amplitude [m] or speed [m/s] for gap; period [s]; spin rate [rad/s] for
    pirouette, turn duration [s] for gap); ``ramp``: smooth-start time [s]."""

    paths: tuple = trj.PATHS
    ranges: dict = field(default_factory=_default_ranges)
    ramp: float = 2.0

    def validate(self, prefix):
        p = prefix + "."
        paths = tuple(self.paths) if not isinstance(self.paths, str) else (self.paths,)
        if not paths:
            raise ParameterError(p + "paths", self.paths, f"a non-empty subset of {trj.PATHS}")
        for name in paths:
            if name not in trj.PATHS:
                raise ParameterError(p + "paths", name, f"one of {trj.PATHS}", _closest(name, trj.PATHS))
        self.paths = paths
        rng_all = _default_ranges()
        for k, v in dict(self.ranges).items():
            if k not in trj.PATHS:
                raise ParameterError(f"{p}ranges.{k}", v, f"one of {trj.PATHS}", _closest(k, trj.PATHS))
            try:
                a, per, w = v
            except (TypeError, ValueError):
                raise ParameterError(f"{p}ranges.{k}", v, "[[A lo, hi], [period lo, hi], [W lo, hi]]") from None
            a = _pair(f"{p}ranges.{k}[0]", a, 0.0)
            per = _pair(f"{p}ranges.{k}[1]", per, 0.0)
            if per[0] <= 0:
                raise ParameterError(f"{p}ranges.{k}[1]", per, "period > 0 [s]")
            w = _pair(f"{p}ranges.{k}[2]", w, 0.0)
            if k == "gap" and (w[0] <= 0 or w[1] >= 0.25 * per[0]):
                raise ParameterError(f"{p}ranges.gap[2]", w, f"turn duration in (0, period/4 = {0.25 * per[0]}) [s]")
            rng_all[k] = [list(a), list(per), list(w)]
        self.ranges = rng_all
        self.ramp = _check_range(p + "ramp", self.ramp, 0.0, 100.0)


class TrajectoryTask(Task):
    """Follow ``(x_r(t), y_r(t), phi_r(t))`` from :mod:`cmd_env.envs.trajectories`.

    Follow a time-parametrised path (sideways, circle, figure-8, pirouette, gap passing; see
    :mod:`cmd_env.envs.trajectories`). Tracking error ``(x_r - x, y_r - y, wrap(phi_r - phi))``.
    """

    name = "Trajectory"
    config_name = "trajectory"
    Options = TrajectoryOptions
    obs_spec = (
        ("e_x_body", "m", -POS_MAX, POS_MAX),
        ("e_y_body", "m", -POS_MAX, POS_MAX),
        ("e_phi", "rad", -np.pi, np.pi),
        ("x_dot_ref_body", "m/s", -VMAX, VMAX),
        ("y_dot_ref_body", "m/s", -VMAX, VMAX),
        ("phi_dot_ref", "rad/s", -WMAX, WMAX),
        ("x_ddot_ref_body", "m/s^2", -100.0, 100.0),
        ("y_ddot_ref_body", "m/s^2", -100.0, 100.0),
        ("phi_ddot_ref", "rad/s^2", -100.0, 100.0),
    )
    error_spec = (("e_x", "m"), ("e_y", "m"), ("e_phi", "rad"))
    # reward: alive + tracking (errors scaled by reward.track_scale) - effort - constraint - fall;
    # terminated on a fall (|theta_p| > fall_threshold) or a roll-over (cmd_env.envs.rewards)
    reward_kernel = tracking_reward
    termination_kernel = fall_or_roll_over

    def __init__(self, n_envs, options, dt, horizon):
        super().__init__(n_envs, options, dt, horizon)
        # the kernels' rows R: pos | vel | acc | the path as evaluated: code, A, w, W, ramp (the
        # sign mirrors the path: x -> sign x for the lateral paths, spin direction; the gap's W
        # is a turn duration and keeps its sign)
        self.R = np.zeros((self.n, 14))
        self.R[:, 11] = 1.0
        self.R[:, 13] = options.ramp
        paths = options.paths
        self._codes = np.array([trj.PATH_CODES[p] for p in paths], dtype=np.int64)
        rg = np.array([options.ranges[p] for p in paths], dtype=float)  # (P, 3, 2)
        self._lo = rg[:, :, 0]
        self._hi = rg[:, :, 1]

    def reset(self, idx, key):
        _draw_paths(np.asarray(key, dtype=np.uint64), np.asarray(idx, dtype=np.int64), self._codes, self._lo,
                    self._hi, self.R)

    info_columns = (("reference", 0, 3, "f"), ("reference_velocity", 3, 6, "f"), ("path", 9, 10, "i"))


@jit
def _draw_paths(key, idx, codes, lo, hi, R):
    """Episode paths of envs ``idx`` from draw 0 of the reference stream (5 numbers ``u``): path
    ``codes[floor(u_0 P)]``, (A, period, W) uniform in the path's ranges (``u_1..3``), mirrored
    (sign -1) if ``u_4 < 0.5``; written as the kernels' columns 9-12 of ``R``."""
    P = codes.shape[0]
    for q in range(key.shape[0]):
        j = idx[q]
        c = min(int(rng.uniform1(key[q], rng.STREAM_REFERENCE, 0, 5, 0) * P), P - 1)
        val = np.empty(3)
        for i in range(3):
            val[i] = lo[c, i] + (hi[c, i] - lo[c, i]) * rng.uniform1(key[q], rng.STREAM_REFERENCE, 0, 5, 1 + i)
        sign = -1.0 if rng.uniform1(key[q], rng.STREAM_REFERENCE, 0, 5, 4) < 0.5 else 1.0
        R[j, 9] = codes[c]
        R[j, 10] = val[0] * sign
        R[j, 11] = 2 * math.pi / val[1]
        R[j, 12] = val[2] if codes[c] == trj.PATH_CODES_GAP else sign * val[2]


@jit(inline=True)
def update(R, sel, t):
    ramp = R[0, 13] if R.shape[0] > 0 else 0.0
    trj.evaluate_into(R[:, 9], R[:, 10], R[:, 11], R[:, 12], t, ramp, sel, R[:, 0:3], R[:, 3:6], R[:, 6:9])


@jit(inline=True)
def observe_error(R, sel, S, tobs, err):
    ps, pm = S[0], S[2]
    pos, vel, acc = R[:, 0:3], R[:, 3:6], R[:, 6:9]
    for q in range(ps.shape[0]):
        j = q if sel.shape[0] == 0 else sel[q]
        ex, ey, ephi = pose_error(pm, pos, q, j)
        phi = pm[q, 2]
        tobs[q, 0], tobs[q, 1] = world_to_body(phi, ex, ey)
        tobs[q, 2] = ephi
        tobs[q, 3], tobs[q, 4] = world_to_body(phi, vel[j, 0], vel[j, 1])
        tobs[q, 5] = vel[j, 2]
        tobs[q, 6], tobs[q, 7] = world_to_body(phi, acc[j, 0], acc[j, 1])
        tobs[q, 8] = acc[j, 2]
        err[q, 0], err[q, 1], err[q, 2] = pose_error(ps, pos, q, j)


TrajectoryTask.kernel = observe_error
TrajectoryTask.update_kernel = update

register_task(TrajectoryTask)  # defines TrajectoryEnv, TrajectoryVectorEnv; registers cmd_env/Trajectory-v0
