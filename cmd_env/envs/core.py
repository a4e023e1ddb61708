"""The batched step shared by the single env, the Gymnasium vector env and the SB3 VecEnv.

``CMDCore`` holds ``N`` environments of one task over one backend and advances all of them with
one backend call per control period (no Python loop over environments). The single env is
``N = 1`` of the same code, and every env of every task takes the same path (:meth:`CMDCore.advance`):
the task's fused step, generated from its kernels (:mod:`cmd_env.envs._fused`), over the core's
named state (:mod:`cmd_env.envs._layout`). The Python here only checks the action and runs the
optional robustness features around that call.

Step, in order (all per env, vectorised):

1. check the action (shape, finite; else a typed error naming ``action``); clip it to the
   action space [-1, 1] (documented; ``info["action_clipped"]``);
2. a push, if one is due: an instantaneous change of ``(v_x, v_y, theta_p_dot)``;
3. map the action to demanded wheel torques: ``torque``: ``tau = a tau_max``; ``u``: ``u = a
   u_scale``, ``tau = Lambda^+ u``; ``w``: ``w = a w_scale`` through the PFL input transform
   (eqs 51-54, at the state before the push), ``u = (G_r)^-1 (w - f_r)`` from
   :func:`cmd_env.model.drift_and_input` (rows v_x, phi_dot, theta_p_dot of ``v_dot = f + G
   u``), ``tau = Lambda^+ u``;
4. saturate: ``tau = clip(tau, -tau_max, tau_max)`` per wheel (``info["tau_saturated"]``; the
   demanded torque is reported and counts as a torque-limit violation);
5. actuator delay (``robustness.action_delay`` [s], a whole number of periods) and
   first-order lag;
6. backend step (zero-order hold over the control period);
7. constraints (:mod:`cmd_env.envs.constraints`; accelerations from the backend's state
   derivative at the end of the step), divergence (non-finite or |v_x|, |v_y| > 50 m/s,
   |phi_dot|, |theta_p_dot| > 200 rad/s: terminated with ``info["diverged"]``, the
   observation is the last finite one), the task's termination (built-in tasks: |theta_p| >
   fall_threshold or a roll-over), truncation (``max_episode_steps = round(episode_seconds /
   dt)`` periods, or fewer with ``max_steps``);
8. observation from the measured state (bias + white noise), the task's reward.
"""

from __future__ import annotations

import dataclasses
import difflib
import functools

import math

import numpy as np

from cmd_env._notice import CompileNotice as _CompileNotice  # (the env core's first reset and step)
from cmd_env.envs import _kernels as _k
from cmd_env.envs import _layout as _L
from cmd_env.envs import rng
from cmd_env.envs.backends import make_backend
from cmd_env.envs.constraints import ConstraintSpec
from cmd_env.envs.config import TRACK_FORMS, EnvConfig
from cmd_env.envs.tasks import ALL, POS_LIMIT, V_LIMIT, W_LIMIT, check_task_class
from cmd_env.errors import ParameterError, StateShapeError
from cmd_env.model import CMDParams, _fast


SENSOR_SPEC = (
    ("theta_p", "rad", -math.pi, math.pi),
    ("theta_p_dot", "rad/s", -W_LIMIT, W_LIMIT),
    ("v_x", "m/s", -V_LIMIT, V_LIMIT),
    ("v_y", "m/s", -V_LIMIT, V_LIMIT),
    ("phi_dot", "rad/s", -W_LIMIT, W_LIMIT),
)
PRIVILEGED_SPEC = (
    ("x", "m", -POS_LIMIT, POS_LIMIT),
    ("y", "m", -POS_LIMIT, POS_LIMIT),
    ("sin_phi", "-", -1.0, 1.0),
    ("cos_phi", "-", -1.0, 1.0),
    ("theta_p_true", "rad", -math.pi, math.pi),
    ("v_x_true", "m/s", -V_LIMIT, V_LIMIT),
    ("v_y_true", "m/s", -V_LIMIT, V_LIMIT),
    ("phi_dot_true", "rad/s", -W_LIMIT, W_LIMIT),
    ("theta_p_dot_true", "rad/s", -W_LIMIT, W_LIMIT),
)
_KERNEL_DTYPES = (np.dtype(np.float64), np.dtype(np.float32))  # native-endian actions the kernels take as they are


def _kernel_ready(a) -> bool:
    """An action the kernels take as it is: float32/float64, C-contiguous, writeable (any other
    layout would make numba compile another specialisation of the step, ~20 s)."""
    f = a.flags
    return a.dtype in _KERNEL_DTYPES and f.c_contiguous and f.writeable


# sensor channel -> index in the 8-vector (theta_p, theta_p_dot, v_x, v_y, phi_dot, x, y, phi)
_CHANNELS = {"theta_p": [0], "theta_p_dot": [1], "v_x": [2], "v_y": [3], "phi_dot": [4], "pose": [5, 6, 7]}


def resolve_params(params) -> CMDParams:
    if isinstance(params, CMDParams):
        return params
    if isinstance(params, str):
        if params not in ("paper", "prototype"):
            raise ParameterError("params", params, "a CMDParams or a preset name ('paper', 'prototype')")
        return CMDParams.preset(params)
    if isinstance(params, dict):
        d = dict(params)
        preset = d.pop("preset", "paper")
        if preset not in ("paper", "prototype"):
            raise ParameterError("params.preset", preset, "'paper' or 'prototype'")
        fields = {f.name for f in dataclasses.fields(CMDParams)} - {"name", "h_zero_ok", "omniwheel_ok"}
        for key in d:
            if key not in fields:
                near = difflib.get_close_matches(key, sorted(fields), n=1)
                raise ParameterError(f"params.{key}", d[key], f"a CMDParams field ({', '.join(sorted(fields))})",
                                     f"did you mean {near[0]!r}?" if near else "")
        return CMDParams.preset(preset, **d)
    raise ParameterError("params", params, "a CMDParams, a preset name or a dict {preset:, field: value}")


def _quiet(f):
    """``f`` under ``np.errstate(all="ignore")`` (divergence is detected, never hidden)."""

    @functools.wraps(f)
    def quiet(*args, **kwargs):
        with np.errstate(all="ignore"):
            return f(*args, **kwargs)

    return quiet


class CMDCore:
    """``N`` environments of one task on one backend, stepped together."""

    def __init__(self, task_cls, cfg: EnvConfig, n_envs: int = 1, max_steps: int | None = None):
        """``max_steps``: truncate after ``min(max_steps, cfg.max_episode_steps)`` periods
        (the batched envs' analogue of Gymnasium's ``TimeLimit``; None: the episode length)."""
        self.cfg = cfg
        self.n = int(n_envs)
        self.max_steps = cfg.max_episode_steps if max_steps is None else min(int(max_steps), cfg.max_episode_steps)
        self.params = resolve_params(cfg.params)
        lim = cfg.constraints.tau_limit
        if lim is not None and lim > self.params.tau_max:
            # the actuators (and MuJoCo's motor ctrlrange) saturate at params.tau_max: a larger
            # limit would make the backends disagree and misreport the applied torque
            raise ParameterError("constraints.tau_limit", lim, f"(0, params.tau_max = {self.params.tau_max}] N m",
                                 "raise params.tau_max to allow larger torques")
        self.tau_max = float(lim or self.params.tau_max)
        self.dt = cfg.dt
        self.backend = make_backend(cfg.backend, self.params, self.n, cfg.dt, cfg.substeps, cfg.mujoco)
        self.backend.render_quality = cfg.render_quality
        self.n_w = self.params.n_w
        horizon = cfg.episode_seconds
        opts = task_cls.Options.from_dict(cfg.task, "task")
        ts = cfg.reward.track_scale
        if ts and len(ts) != len(task_cls.error_spec):
            raise ParameterError("reward.track_scale", ts, f"{len(task_cls.error_spec)} scales, one per tracking "
                                 f"error {tuple(e[0] for e in task_cls.error_spec)}")
        check_task_class(task_cls)
        self.task = task_cls(self.n, opts, cfg.dt, horizon)
        self.action_dim = self.n_w if cfg.action_mode == "torque" else 3
        lam = self.params.Lambda
        if cfg.u_scale is None:
            self.u_scale = self.tau_max * np.abs(lam).sum(axis=1)
        else:
            self.u_scale = np.asarray(cfg.u_scale, float)
        self.w_scale = np.asarray(cfg.w_scale, float)

        # ---- observation layout
        spec = list(SENSOR_SPEC) + list(task_cls.obs_spec)
        if cfg.privileged:
            spec += list(PRIVILEGED_SPEC)
        self.obs_spec = tuple(spec)
        self.obs_low = np.array([s[2] for s in spec], dtype=np.float32)
        self.obs_high = np.array([s[3] for s in spec], dtype=np.float32)
        self.obs_dim = len(spec)
        self._n_task_obs = len(task_cls.obs_spec)
        self._n_err = len(task_cls.error_spec)

        # ---- robustness
        rb = cfg.robustness
        self._noise_std = np.zeros(8)
        self._bias_std = np.zeros(8)
        for ch, s in rb.sensor_noise.items():
            self._noise_std[_CHANNELS[ch]] = s
        for ch, s in rb.sensor_bias.items():
            self._bias_std[_CHANNELS[ch]] = s
        self._noisy = bool(np.any(self._noise_std > 0))
        self._biased = bool(np.any(self._bias_std > 0))
        self._measured = self._noisy or self._biased
        self._randomise = bool(rb.param_randomization) or rb.roller_friction_scale is not None
        #: the actuator delay in control periods: robustness.action_delay [s] / dt, rounded
        self.delay_steps = cfg.delay_steps
        self._lag = 1.0 - math.exp(-cfg.dt / rb.actuator_lag) if rb.actuator_lag > 0 else 1.0
        self._push = rb.push if rb.push.enabled else None
        self._push_dv = np.asarray(self._push.dv_max, float) if self._push is not None else None

        # ---- constraints
        cc = cfg.constraints
        self._mode = cfg.action_mode
        mj = cfg.backend == "mujoco"
        self.constraint_spec = ConstraintSpec(
            theta_p=cc.theta_bar_p, v_x_dot=cc.w_bar_1, phi_ddot=cc.w_bar_2, tau=self.tau_max,
            roll=cc.roll_max if mj else None, normal_force_min=cc.normal_force_min if mj else None,
            accel_mode=cc.accel_mode)
        self._ncon = len(self.constraint_spec.names)
        self._extra = mj  # the backend reports roll and wheel normal forces
        bounds = np.array([cc.theta_bar_p, cc.w_bar_1, cc.w_bar_2, self.tau_max, cc.roll_max, cc.normal_force_min])

        # ---- the named state (cmd_env.envs._layout): settings and per-env state in (W, J)
        rw = cfg.reward
        n = self.n
        rcols = [c for _, a, b, _ in task_cls.info_columns for c in range(a, b)]
        dims = dict(n=n, nw=self.n_w, nd=max(self.delay_steps, 1), nk=len(task_cls.obs_spec),
                    ne=len(task_cls.error_spec), nm=n if self._randomise else 1, no=self.obs_dim, nr=len(rcols))
        self._W, self._J = _L.make_workspace(**dims)
        _L.set_settings(
            self._W, self._J, direct=self._mode == "torque", clip=self._mode != "w", delay=self.delay_steps,
            max_steps=self.max_steps, forced=cc.accel_mode == "forced", measured=self._measured,
            privileged=cfg.privileged, has_ts=bool(rw.track_scale),
            track_form=TRACK_FORMS.index(rw.track_form), substeps=cfg.substeps, ncon=self._ncon,
            dt=cfg.dt, h=cfg.dt / cfg.substeps, tau_max=self.tau_max, sat_thr=self.tau_max * (1 + 1e-9),
            lag=self._lag, fall_threshold=cfg.fall_threshold, w_alive=rw.w_alive, w_track=rw.w_track,
            w_effort=rw.w_effort, w_constraint=rw.w_constraint, w_fall=rw.w_fall)
        ws = self._bind_views()
        ws.bounds[:] = bounds
        ws.viol_thr[:] = bounds * (1 + 1e-9)
        ws.v_lim[:] = (V_LIMIT, V_LIMIT, W_LIMIT, W_LIMIT)
        if rw.track_scale:
            ws.track_scale[:] = rw.track_scale
        ws.scale[:] = self.u_scale if self._mode == "u" else np.ones(3)
        ws.lam_pinv[:] = self.params.Lambda_pinv
        ws.low[:] = self.obs_low
        ws.high[:] = self.obs_high
        ws.rcols[:] = rcols

        # ---- the step record (one float row F, one bool row B per env and step) and info
        self._cols, nf, nb = _L.record_columns(dims)
        self._fshape, self._bshape, self._oshape = (n, nf), (n, nb), (n, self.obs_dim)
        self._ashape = (n, self.action_dim)
        o = self._cols["reference"][1]
        self._ref_info = []  # the task's info entries: (key, kind, first column of F, end)
        for key, a, b, kind in task_cls.info_columns:
            self._ref_info.append((key, kind, o, o + b - a))
            o += b - a
        self._active = {"constraint_values": self.constraint_spec.names, "violations": self.constraint_spec.names}
        self._result_of = _result_of_function(self._cols, self._active, self._ref_info)
        self._vector_result = _vector_result_function(self._cols, self._active, self._ref_info)

        # ---- the one step path: the fused step generated from the task's kernels
        from cmd_env.envs import _fused

        self._fused = _fused.module_for(task_cls)
        self._notice_step = f"step of {task_cls.name}"  # (the compile notice, once per task and process)
        self._notice_reset = f"reset of {task_cls.name}"
        self._notice_tail = f"step of {task_cls.name} after a MuJoCo step"
        self._fused_physics = self.backend.fused_step  # the analytic RK4 runs inside the step

        # ---- per-env state (besides the workspace)
        self.key = np.zeros(n, dtype=np.uint64)
        self.bias = np.zeros((n, 8))
        self.next_push = np.full(n, np.inf)
        self._push_skip = 0
        self.push_count = np.zeros(n, dtype=np.uint64)
        self._F = np.zeros(self._fshape)
        self._B = np.zeros(self._bshape, dtype=bool)
        self._obs = np.zeros(self._oshape, dtype=np.float32)

    # ------------------------------------------------------------------ reset
    def reset(self, idx: np.ndarray, keys: np.ndarray, p0=None, v0=None, reference=None):
        """Reset envs ``idx`` with episode keys ``keys`` (uint64, one per env); returns their obs.

        ``p0``, ``v0`` (len(idx), 4) override the sampled initial state (scenario starts);
        ``reference`` an explicit reference schedule for all of ``idx`` (``Task.set_schedule``)."""
        idx = np.asarray(idx, dtype=np.int64)
        keys = np.asarray(keys, dtype=np.uint64)
        m = len(idx)
        self.key[idx] = keys
        if self._randomise:
            self.backend.set_params(idx, self._sample_params(keys))
            self.lam_pinv[idx] = np.array([self.backend.params_of(i).Lambda_pinv for i in idx])
        ps, vs = np.empty((m, 4)), np.empty((m, 4))
        _k.initial_state(keys, self.cfg.init_theta_p, self.cfg.init_velocity, ps, vs)
        if p0 is not None:
            ps = _state_arg(p0, m, "options['p']", _p_ranges(self.cfg.fall_threshold))
        if v0 is not None:
            vs = _state_arg(v0, m, "options['v']", _V_RANGES)
        self.backend.reset_state(idx, ps, vs)
        _k.reset_rows(idx, self.t, self.steps, self.tau_act, self.delay_buf)
        if self._biased:
            self.bias[idx] = rng.normal(keys, rng.STREAM_BIAS, 0, 8) * self._bias_std
        if self._push is not None:
            self.push_count[idx] = 0
            lo, hi = self._push.interval
            self.next_push[idx] = lo + (hi - lo) * rng.uniform(keys, rng.STREAM_PUSH, 0, 1)[:, 0]
            self._push_skip = 0  # re-evaluated at the next step
        self.task.reset(idx, keys)
        if reference is not None:
            if not hasattr(self.task, "set_schedule"):
                raise ParameterError("options.reference", "given", f"no explicit reference for the {self.task.name} "
                                     "task (BodyVelocity, InertialVelocity and Position take one)")
            for j in idx:
                self.task.set_schedule(int(j), reference)
        if self._fused_physics:
            P, V = ps, vs  # exactly the stored state (the analytic backend copies it)
        else:
            p, v = self.backend.get_state()
            P, V = np.ascontiguousarray(p[idx]), np.ascontiguousarray(v[idx])
        if self._measured:
            self._off[idx] = self._offset(idx, self.steps[idx])
        obs = np.empty((m, self.obs_dim), dtype=np.float32)
        self._compiled(self._notice_reset, self._fused.reset_observe, self._W, self._J, self.task.R, idx, P, V, obs)
        return obs

    def _offset(self, sel, counter):
        """Bias + noise (len(sel), 8) in sensor order; ``counter`` the noise draw numbers."""
        off = self.bias[sel]
        if self._noisy:
            off = off + rng.normal(self.key[sel], rng.STREAM_NOISE, counter.astype(np.uint64), 8) * self._noise_std
        return off

    def _sample_params(self, keys):
        rb = self.cfg.robustness
        names = sorted(rb.param_randomization)
        u = rng.uniform(keys, rng.STREAM_PARAMS, 0, len(names) * 3 + 1)
        out = []
        base = self.params
        for j in range(len(keys)):  # reset-time only (building CMDParams); never in step()
            ch = {}
            for k, name in enumerate(names):
                f = rb.param_randomization[name]
                if name == "I_p":
                    ch[name] = tuple(b * (1 + f * (2 * u[j, 3 * k + i] - 1)) for i, b in enumerate(base.I_p))
                else:
                    ch[name] = getattr(base, name) * (1 + f * (2 * u[j, 3 * k] - 1))
            if rb.roller_friction_scale is not None:
                lo, hi = rb.roller_friction_scale
                s = lo + (hi - lo) * u[j, -1]
                ch["k_vr"] = ch.get("k_vr", base.k_vr) * s
            out.append(base.replace(**ch) if ch else base)
        return out

    # ------------------------------------------------------------------ step
    def check_action(self, action, shown_shape=None) -> np.ndarray:
        """The action as a float64 (N, m) array (a copy unless it is a writeable C-contiguous
        float64 array already), or a StateShapeError naming ``action``; ``shown_shape``: the
        shape to report (the single env's (m,))."""
        a = np.asarray(action)
        if a.dtype.kind not in "fiu":
            raise StateShapeError(f"action must be a real array; got dtype {a.dtype}")
        if a.shape != (self.n, self.action_dim):
            raise StateShapeError(
                f"action must have shape {(self.n, self.action_dim) if self.n > 1 else (self.action_dim,)}"
                f" ({self.cfg.action_mode} mode, {self.action_dim} per env); got shape "
                f"{np.shape(action) if shown_shape is None else shown_shape}"
            )
        if a.dtype == np.float64 and a.flags.c_contiguous and a.flags.writeable:
            pass
        else:  # a copy: a read-only or strided array would make numba compile another step
            a = np.array(a, dtype=np.float64, order="C", copy=True)
        if not np.isfinite(a).all():
            self._non_finite(a, int(np.argmin(np.isfinite(a).ravel())))
        return a

    def _non_finite(self, a, flat):
        bad = np.unravel_index(flat, a.shape)
        raise StateShapeError(f"action contains NaN or inf (at index {tuple(int(i) for i in bad)})")

    def step(self, action):
        """Step all envs; returns (obs, reward, terminated, truncated, info) with arrays (N, ...)."""
        self.advance(action)
        return self.result()

    def step_one(self, action):
        """:meth:`advance` then :meth:`result_of` (0): the single env's step."""
        self.advance(action)
        return self._result_of(self._F, self._B, self._obs, 0)

    def advance(self, action) -> None:
        """Step all envs -- the one step path of the single env, the batched envs and every
        task (the results are read by :meth:`result` or :meth:`result_of`).

        In order: the action check (a typed error, or a float64 copy of an action the kernels
        would have to compile another specialisation for); in the w mode the clip and the PFL
        input transform (numpy); the pushes due (they change the state before the command);
        the sensor offsets; then the task's fused step (:mod:`cmd_env.envs._fused`) -- one
        compiled call on the analytic backend, its ``command`` and ``tail`` around the
        backend's step on MuJoCo. The batched env equals N single envs bit for bit
        (tests/envs/test_vector.py)."""
        a = np.asarray(action)
        if a.shape != self._ashape or not _kernel_ready(a):
            a = self.check_action(a)  # the typed error, or a float64 copy (ints, float16, views, ...)
        F = np.zeros(self._fshape)
        B = np.zeros(self._bshape, dtype=np.bool_)
        x = a
        if self._mode == "w":
            a = self.check_action(a)  # before anything changes
            ac = np.empty_like(a)
            _k.clip_rows(a, ac, B[:, self._cols["action_clipped"][1]])  # (clipped before its PFL transform)
            x = self._pfl_inputs(ac)  # from the state before a push, as the torque is commanded
        if self._push is not None:
            self._apply_pushes(a, F)
        obs = np.empty(self._oshape, dtype=np.float32)
        if self._measured:
            self._off[:] = self._offset(ALL, self.steps + 1)
        # compiled code raises no floating-point warnings: divergence is detected, never hidden
        if self._fused_physics:
            be = self.backend
            Xn = np.empty((self.n, 8))
            lam, K = be.kernel_params()
            if self._notice_step in _CompileNotice.seen:  # (the hot path: no wrapper call)
                bad = self._fused.step(x, self._W, self._J, be.X, lam, K, self.task.R, Xn, obs, F, B)
            else:
                bad = self._compiled(self._notice_step, self._fused.step, x, self._W, self._J, be.X, lam, K,
                                     self.task.R, Xn, obs, F, B)
            if bad >= 0:
                self._non_finite(x, bad)
            be.X = Xn
        else:
            if self._notice_step in _CompileNotice.seen:  # (the hot path: no wrapper call)
                bad = self._fused.command(x, self._W, self._J, F, B)
            else:
                bad = self._compiled(self._notice_step, self._fused.command, x, self._W, self._J, F, B)
            if bad >= 0:
                self._non_finite(x, bad)
            # the state before, the step, the state, v_dot, roll / normal forces and tipped
            # after: one backend call (Backend.step_rows)
            p0, v0, p, v, D, E, self._tipped[:] = self.backend.step_rows(self.tau_act)
            if not self._extra:
                E = D
            if self._notice_tail in _CompileNotice.seen:  # (the hot path: no wrapper call)
                self._fused.tail(self._W, self._J, self.task.R, p0, v0, p, v, D, E, obs, F, B)
            else:
                self._compiled(self._notice_tail, self._fused.tail, self._W, self._J, self.task.R, p0, v0, p, v,
                               D, E, obs, F, B)
        self._F, self._B, self._obs = F, B, obs

    @staticmethod
    def _compiled(notice, f, *args):
        """``f(*args)``, under a compile notice on the first call of ``notice`` in this process."""
        if notice in _CompileNotice.seen:
            return f(*args)
        with _CompileNotice(notice):
            return f(*args)

    @property
    def fused_module(self):
        """The task's generated fused-step module (:mod:`cmd_env.envs._fused`)."""
        return self._fused

    if not _fast.AVAILABLE:  # interpreted kernels compute on numpy scalars, which warn
        advance = _quiet(advance)
        reset = _quiet(reset)

    def _pfl_inputs(self, ac):
        """Body inputs ``u`` (N, 3) for the clipped w-mode action (the PFL, eqs 51-54)."""
        with np.errstate(all="ignore"):  # an overflowing transform is flagged by the step (tau_bad)
            p0, v0 = self.backend.get_state()
            u = pfl_body_inputs(p0, v0, ac * self.w_scale, self.backend.model_params(),
                                self.cfg.fall_threshold)
        return np.ascontiguousarray(u, dtype=np.float64)

    def _apply_pushes(self, a, F):
        """Apply the pushes due at this step (after checking the action ``a``: a push changes
        the state). ``_push_skip`` counts the coming steps at which no env can be due (the
        earliest next push is more than that many periods away, with one period of margin for
        the rounding of ``t``), so most steps skip the exact test."""
        if self._push_skip > 0:
            self._push_skip -= 1
            return
        due = np.nonzero(self.t >= self.next_push - 1e-9)[0]
        if due.size:
            self.check_action(a)
            self._push_now(due, F)
        gap = float(np.min(self.next_push - 1e-9 - self.t))  # > 0: every due push was applied
        self._push_skip = max(0, int(gap / self.dt) - 1)

    def _push_now(self, due, F):
        k = self.key[due]
        u = rng.uniform(k, rng.STREAM_PUSH, self.push_count[due] + np.uint64(1), 4)
        dv = (2 * u[:, :3] - 1) * self._push_dv
        a = self._cols["push"][1]
        F[due, a:a + 3] = dv
        p0, v0 = self.backend.get_state()
        v0[due, 0] += dv[:, 0]
        v0[due, 1] += dv[:, 1]
        v0[due, 3] += dv[:, 2]
        self.backend.set_state(due, p0[due], v0[due])
        lo, hi = self._push.interval
        self.next_push[due] += lo + (hi - lo) * u[:, 3]
        self.push_count[due] += np.uint64(1)

    # ------------------------------------------------------------------ results
    def result(self):
        """``(obs, reward, terminated, truncated, info)`` of the last step, arrays (N, ...); the
        info arrays are column views of that step's records (fresh every step, never written
        again), read through the layout's :data:`~cmd_env.envs._layout.INFO` table."""
        F, B, cols = self._F, self._B, self._cols

        def column(field):
            buf, a, width = cols[field]
            A = F if buf == "F" else B
            return A[:, a] if _L._WIDTH[field] == 1 else A[:, a:a + width]

        info = {}
        for key, field, names in _L.INFO:
            if names is None:
                info[key] = column(field)
            else:
                buf, a, _ = cols[field]
                A = F if buf == "F" else B
                info[key] = {nm: A[:, a + names.index(nm)] for nm in self._active.get(field, names)}
        for key, kind, a, b in self._ref_info:
            info[key] = F[:, a:b] if kind == "f" else F[:, a].astype(np.int64)
        return (self._obs, column("reward").copy(), column("terminated").copy(), column("truncated").copy(), info)

    def result_of(self, i: int):
        """:meth:`result` of env ``i`` with Python scalars (the single env's step return); array
        entries are views of that step's record (fresh every step, never written again). A
        function generated from the same table (:func:`cmd_env.envs._layout.result_of_source`):
        the single env's hot path; ``tests/envs/test_kernels.py`` checks it equals row ``i`` of
        :meth:`result`."""
        return self._result_of(self._F, self._B, self._obs, i)

    def vector_result(self, mask: np.ndarray):
        """:meth:`result` with Gymnasium's vector-env masks: every ``info`` key ``k`` (nested dicts'
        keys too) gets ``mask`` under ``"_" + k`` (the one array, not copied). A function
        generated from the same table (:func:`cmd_env.envs._layout.vector_result_source`): the
        batched env's hot path; ``tests/envs/test_kernels.py`` checks it equals :meth:`result`
        masked by ``cmd_env.envs.vector._mask_info``."""
        return self._vector_result(self._F, self._B, self._obs, mask)

    # ------------------------------------------------------------------ pickling
    def _bind_views(self):
        """The workspace blocks as attributes (numpy views of ``_W``, ``_J``); returns them."""
        ws = _L.views(self._W, self._J)
        for name in _VIEWS:
            setattr(self, _VIEWS[name], getattr(ws, name))
        return ws

    def __getstate__(self):
        d = self.__dict__.copy()
        for k in ("_fused", "_result_of", "_vector_result"):  # (a module and generated functions: made again on unpickling)
            d.pop(k, None)
        for k in _VIEWS.values():  # (views of the workspace: bound again to the unpickled one)
            d.pop(k, None)
        return d

    def __setstate__(self, d):
        from cmd_env.envs import _fused

        self.__dict__.update(d)
        self._fused = _fused.module_for(type(self.task))
        self._result_of = _result_of_function(self._cols, self._active, self._ref_info)
        self._vector_result = _vector_result_function(self._cols, self._active, self._ref_info)
        self._bind_views()


#: workspace blocks bound as core attributes (name in the layout -> attribute)
_VIEWS = {"lam_pinv": "lam_pinv", "delay_buf": "delay_buf", "tau_act": "tau_act", "t": "t", "offset": "_off",
          "last_obs": "last_obs", "steps": "steps", "tipped": "_tipped"}


@functools.lru_cache(maxsize=None)
def _compile_generated(source: str, name: str):
    ns = {"np": np}
    exec(compile(source, f"<cmd_env.envs._layout.{name}>", "exec"), ns)
    return ns[name]


def _result_of_function(cols, active, ref_info):
    return _compile_generated(_L.result_of_source(cols, active, ref_info), "result_of")


def _vector_result_function(cols, active, ref_info):
    return _compile_generated(_L.vector_result_source(cols, active, ref_info), "vector_result")


_V_RANGES = (("v_x", V_LIMIT), ("v_y", V_LIMIT), ("phi_dot", W_LIMIT), ("theta_p_dot", W_LIMIT))


def _p_ranges(fall_threshold):
    return (("x", POS_LIMIT), ("y", POS_LIMIT), ("phi", None), ("theta_p", fall_threshold))


def _state_arg(x, m, name, ranges):
    """A start state (4,) or (m, 4) as a float (m, 4) copy; a StateShapeError for a wrong
    shape or type, a ParameterError naming the entry and its range for a value out of range
    (``|x|, |y| <= 100`` m, phi finite, ``|theta_p| < fall_threshold``, ``|v_x|, |v_y| <= 50``
    m/s, ``|phi_dot|, |theta_p_dot| <= 200`` rad/s: the observation bounds)."""
    try:
        a = np.asarray(x, dtype=float)
    except (TypeError, ValueError):
        raise StateShapeError(f"{name} must be 4 real numbers (x, y, phi, theta_p) or (v_x, v_y, phi_dot, "
                              f"theta_p_dot), shape (4,) or ({m}, 4); got {x!r}") from None
    if a.shape == (4,):
        a = np.broadcast_to(a, (m, 4))
    if a.shape != (m, 4):
        raise StateShapeError(f"{name} must have shape (4,) or ({m}, 4); got {np.shape(x)}")
    if not np.all(np.isfinite(a)):
        raise StateShapeError(f"{name} contains NaN or inf")
    for i, (nm, lim) in enumerate(ranges):
        if lim is None:
            continue
        bad = np.abs(a[:, i]) >= lim if nm == "theta_p" else np.abs(a[:, i]) > lim
        if bad.any():
            allowed = (f"|{nm}| < fall_threshold = {lim} rad" if nm == "theta_p"
                       else f"|{nm}| <= {lim:g} (the observation bound)")
            raise ParameterError(f"{name}[{i}] ({nm})", float(a[bad, i][0]), allowed)
    return a.copy()


def pfl_body_inputs(p, v, w, params, theta_max: float = 1.8):
    """Body inputs ``u`` realising the PFL virtual inputs ``w = (v_x_dot, phi_ddot, theta_p_ddot)``.

    The input transform of eqs (51)-(54), :func:`cmd_env.pfl.pfl_u`: with ``v_dot = f + G u``
    the rows (v_x, phi_dot, theta_p_dot) give ``P(x) u = w - f_r``. Envs past their fall
    threshold ``theta_max`` or with a non-finite state (only ever stepped inside a vector env
    before its autoreset, results discarded) are evaluated at the upright rest state instead, so
    one such env cannot raise the singularity error for the whole batch. (``P`` is singular where
    ``cos(theta_p) = -i``, about 2.1-2.4 rad for realistic parameters; fall_threshold <= 1.8.)
    """
    from cmd_env.pfl import pfl_u

    with np.errstate(invalid="ignore"):
        ok = np.isfinite(p).all(axis=-1) & np.isfinite(v).all(axis=-1) & (np.abs(p[..., 3]) <= theta_max)
    if not ok.all():
        p = np.where(ok[..., None], p, 0.0)
        v = np.where(ok[..., None], v, 0.0)
    return pfl_u(p, v, w, params)
