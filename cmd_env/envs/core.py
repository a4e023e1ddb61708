"""The batched step shared by the single env, the Gymnasium vector env and the SB3 VecEnv.

``CMDCore`` holds ``N`` environments of one task over one backend and advances all of them with
one backend call per control period (no Python loop over environments). The single env is
``N = 1`` of the same code.

Step, in order (all per env, vectorised):

1. check the action (shape, finite; else a typed error naming ``action``); clip it to the
   action space [-1, 1] (documented; ``info["action_clipped"]``);
2. map it to demanded wheel torques: ``torque``: ``tau = a tau_max``; ``u``: ``u = a u_scale``,
   ``tau = Lambda^+ u``; ``w``: ``w = a w_scale`` through the PFL input transform (eqs 51-54),
   ``u = (G_r)^-1 (w - f_r)`` from :func:`cmd_env.model.drift_and_input` (rows v_x, phi_dot,
   theta_p_dot of ``v_dot = f + G u``), ``tau = Lambda^+ u``;
3. saturate: ``tau = clip(tau, -tau_max, tau_max)`` per wheel (``info["tau_saturated"]``; the
   demanded torque is reported and counts as a torque-limit violation);
4. actuator delay (k periods) and first-order lag;
5. a push, if one is due: an instantaneous change of ``(v_x, v_y, theta_p_dot)``;
6. backend step (zero-order hold over the control period);
7. constraints, divergence (non-finite or |v_x|,|v_y| > 50 m/s, |phi_dot|,|theta_p_dot| > 200
   rad/s: terminated with ``info["diverged"]``, the observation is the last finite one), fall
   (|theta_p| > fall_threshold: terminated), truncation (step count);
8. observation from the measured state (bias + white noise), reward.
"""

from __future__ import annotations

import dataclasses
import difflib

import math

import numpy as np

from cmd_env.envs import rng
from cmd_env.envs.backends import batched_matvec, make_backend
from cmd_env.envs.config import EnvConfig
from cmd_env.errors import ParameterError, StateShapeError
from cmd_env.model import CMDParams

V_LIMIT = 50.0  # m/s: divergence threshold and observation bound of v_x, v_y
W_LIMIT = 200.0  # rad/s: divergence threshold and observation bound of phi_dot, theta_p_dot
POS_LIMIT = 100.0  # m: observation bound of the privileged position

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
CONSTRAINT_NAMES = ("theta_p", "v_x_dot", "phi_ddot", "tau")
# sensor channel -> index in the 8-vector (theta_p, theta_p_dot, v_x, v_y, phi_dot, x, y, phi)
# numpy reductions as ufunc methods: the functions np.sum / np.any / np.max call these after a
# Python-level dispatch that costs more than the reduction itself on small arrays
_SUM, _ANY, _ALL, _MAXR = np.add.reduce, np.logical_or.reduce, np.logical_and.reduce, np.maximum.reduce
_MIN, _MAX = np.minimum, np.maximum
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


class CMDCore:
    """``N`` environments of one task on one backend, stepped together."""

    def __init__(self, task_cls, cfg: EnvConfig, n_envs: int = 1, time_limit: bool = True):
        self.cfg = cfg
        self.time_limit = bool(time_limit)
        self.n = int(n_envs)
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
        horizon = cfg.max_episode_steps * cfg.dt
        opts = task_cls.Options.from_dict(cfg.task, "task")
        ts = cfg.reward.track_scale
        if ts and len(ts) != len(task_cls.error_spec):
            raise ParameterError("reward.track_scale", ts, f"{len(task_cls.error_spec)} scales, one per tracking "
                                 f"error {tuple(e[0] for e in task_cls.error_spec)}")
        self.task = task_cls(self.n, opts, cfg.dt, horizon)
        self.action_dim = self.n_w if cfg.action_mode == "torque" else 3
        lam = self.params.Lambda
        if cfg.u_scale is None:
            self.u_scale = self.tau_max * np.abs(lam).sum(axis=1)
        else:
            self.u_scale = np.asarray(cfg.u_scale, float)
        self.w_scale = np.asarray(cfg.w_scale, float)
        self.lam_pinv = np.broadcast_to(self.params.Lambda_pinv, (self.n, self.n_w, 3)).copy()

        # ---- observation layout
        spec = list(SENSOR_SPEC) + list(task_cls.obs_spec)
        if cfg.privileged:
            spec += list(PRIVILEGED_SPEC)
        self.obs_spec = tuple(spec)
        self.obs_low = np.array([s[2] for s in spec], dtype=np.float32)
        self.obs_high = np.array([s[3] for s in spec], dtype=np.float32)
        self.obs_dim = len(spec)
        self._n_task_obs = len(task_cls.obs_spec)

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
        self._randomise = bool(rb.param_randomization) or rb.roller_friction_scale is not None
        self._delay = rb.action_delay
        self._lag = 1.0 - math.exp(-cfg.dt / rb.actuator_lag) if rb.actuator_lag > 0 else 1.0
        self._push = rb.push if rb.push.enabled else None
        self._push_dv = np.asarray(self._push.dv_max, float) if self._push is not None else None

        # ---- per-step constants (hot path)
        cc = cfg.constraints
        self._mode = cfg.action_mode
        self._forced = cc.accel_mode == "forced"
        self._sat_thr = self.tau_max * (1 + 1e-9)
        self._bounds = np.array([cc.theta_bar_p, cc.w_bar_1, cc.w_bar_2, self.tau_max])
        self._viol_thr = self._bounds * (1 + 1e-9)
        self._v_lim = np.array([V_LIMIT, V_LIMIT, W_LIMIT, W_LIMIT])
        self._track_scale = np.asarray(cfg.reward.track_scale, float) if cfg.reward.track_scale else None

        # ---- per-env state
        n = self.n
        self.t = np.zeros(n)
        self.steps = np.zeros(n, dtype=np.int64)
        self.key = np.zeros(n, dtype=np.uint64)
        self.tau_act = np.zeros((n, self.n_w))
        self.delay_buf = np.zeros((n, max(self._delay, 1), self.n_w))
        self.bias = np.zeros((n, 8))
        self.next_push = np.full(n, np.inf)
        self.push_count = np.zeros(n, dtype=np.uint64)
        self.last_obs = np.zeros((n, self.obs_dim), dtype=np.float32)
        self.done = np.ones(n, dtype=bool)

    # ------------------------------------------------------------------ reset
    def reset(self, idx: np.ndarray, keys: np.ndarray, p0=None, v0=None):
        """Reset envs ``idx`` with episode keys ``keys`` (uint64, one per env); returns their obs.

        ``p0``, ``v0`` (len(idx), 4) override the sampled initial state (scenario starts)."""
        idx = np.asarray(idx, dtype=np.int64)
        keys = np.asarray(keys, dtype=np.uint64)
        m = len(idx)
        self.key[idx] = keys
        if self._randomise:
            self.backend.set_params(idx, self._sample_params(keys))
            self.lam_pinv[idx] = np.array([self.backend.params_of(i).Lambda_pinv for i in idx])
        u = rng.uniform(keys, rng.STREAM_RESET, 0, 5)
        ps = np.zeros((m, 4))
        vs = np.zeros((m, 4))
        ps[:, 3] = (2 * u[:, 0] - 1) * self.cfg.init_theta_p
        vs[:, :] = (2 * u[:, 1:5] - 1) * self.cfg.init_velocity
        if p0 is not None:
            ps = _state_arg(p0, m, "options['p']")
        if v0 is not None:
            vs = _state_arg(v0, m, "options['v']")
        self.backend.reset_state(idx, ps, vs)
        self.t[idx] = 0.0
        self.steps[idx] = 0
        self.tau_act[idx] = 0.0
        self.delay_buf[idx] = 0.0
        self.bias[idx] = rng.normal(keys, rng.STREAM_BIAS, 0, 8) * self._bias_std if self._biased else 0.0
        self.push_count[idx] = 0
        if self._push is not None:
            lo, hi = self._push.interval
            self.next_push[idx] = lo + (hi - lo) * rng.uniform(keys, rng.STREAM_PUSH, 0, 1)[:, 0]
        self.task.reset(idx, keys)
        self.done[idx] = False
        p, v = self.backend.get_state()
        self.task.update(self.t, idx)
        with np.errstate(all="ignore"):
            obs = self._observe(p[idx], v[idx], idx)
        self.last_obs[idx] = obs
        return obs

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
    def check_action(self, action) -> np.ndarray:
        a = np.asarray(action)
        if a.dtype.kind not in "fiu":
            raise StateShapeError(f"action must be a real array; got dtype {a.dtype}")
        a = a.astype(np.float64, copy=False)
        if a.shape != (self.n, self.action_dim):
            raise StateShapeError(
                f"action must have shape {(self.n, self.action_dim) if self.n > 1 else (self.action_dim,)}"
                f" ({self.cfg.action_mode} mode); got shape {np.shape(action)}"
            )
        if not np.isfinite(a).all():
            bad = np.argwhere(~np.isfinite(a))[0]
            raise StateShapeError(f"action contains NaN or inf (at index {tuple(int(i) for i in bad)})")
        return a

    def demanded_torque(self, a: np.ndarray, p, v) -> np.ndarray:
        mode = self.cfg.action_mode
        if mode == "torque":
            return a * self.tau_max
        if mode == "u":
            u = a * self.u_scale
        else:
            u = pfl_body_inputs(p, v, a * self.w_scale, self.backend.model_params(), self.cfg.fall_threshold)
        return batched_matvec(self.lam_pinv if self._randomise else self.lam_pinv[0], u)

    def step(self, action):
        """Step all envs; returns (obs, reward, terminated, truncated, info) with arrays (N, ...)."""
        with np.errstate(all="ignore"):  # one context for the step: divergence is detected, never hidden
            return self._step(action)

    def _step(self, action):
        """The body of :meth:`step`.

        Hot path: the robustness branches run only when their option is on, per-episode
        constants are precomputed in ``__init__``, and numpy reductions are called as ufunc
        methods (``np.add.reduce`` is what ``np.sum`` / ``np.mean`` call, so results are the
        same bits). The batched env equals N single envs bit for bit (tests/envs/test_vector.py).
        """
        n = self.n
        a = self.check_action(action)
        ac = _MIN(_MAX(a, -1.0), 1.0)  # == np.clip(a, -1, 1) for finite a (checked above)
        clipped = _ANY(ac != a, axis=1)
        p0, v0 = self.backend.get_state()
        mode = self._mode
        if mode == "torque":
            # |a| <= 1 so |a tau_max| <= tau_max exactly (rounding is monotonic): no saturation
            tau_cmd = ac * self.tau_max
            tau_dem = _MAXR(np.abs(tau_cmd), axis=1)
            tau_sat = tau_cmd
            saturated = np.zeros(n, dtype=bool)
            tau_ok = None
        else:
            tau_cmd = self.demanded_torque(ac, p0, v0)
            # the PFL transform (w) or a huge u_scale (u) can overflow
            tau_ok = _ALL(np.isfinite(tau_cmd), axis=1)
            if tau_ok.all():
                tau_ok = None
            else:
                tau_cmd = np.where(tau_ok[:, None], tau_cmd, 0.0)
            abs_cmd = np.abs(tau_cmd)
            tau_dem = _MAXR(abs_cmd, axis=1)
            saturated = _ANY(abs_cmd > self._sat_thr, axis=1)
            tau_sat = _MIN(_MAX(tau_cmd, -self.tau_max), self.tau_max)
        if self._delay > 0:
            applied = self.delay_buf[:, 0].copy()
            self.delay_buf[:, :-1] = self.delay_buf[:, 1:]
            self.delay_buf[:, -1] = tau_sat
        else:
            applied = tau_sat
        if self._lag < 1.0:
            self.tau_act += self._lag * (applied - self.tau_act)
        else:
            self.tau_act = applied.copy()

        push = np.zeros((n, 3))
        if self._push is not None:
            due = np.nonzero(self.t >= self.next_push - 1e-9)[0]
            if due.size:
                k = self.key[due]
                u = rng.uniform(k, rng.STREAM_PUSH, self.push_count[due] + np.uint64(1), 4)
                dv = (2 * u[:, :3] - 1) * self._push_dv
                push[due] = dv
                v0[due, 0] += dv[:, 0]
                v0[due, 1] += dv[:, 1]
                v0[due, 3] += dv[:, 2]
                self.backend.set_state(due, p0[due], v0[due])
                lo, hi = self._push.interval
                self.next_push[due] += lo + (hi - lo) * u[:, 3]
                self.push_count[due] += np.uint64(1)

        # fresh arrays: the backends never write into the state arrays they return
        p, v = self.backend.step(self.tau_act)
        self.t += self.dt
        self.steps += 1

        # |v| <= limit is False for NaN and inf: one test for "finite and within limits"
        ok = _ALL(np.abs(v) <= self._v_lim, axis=1) & _ALL(np.isfinite(p), axis=1)
        diverged = ~ok
        if tau_ok is not None:
            diverged |= ~tau_ok
        any_div = bool(diverged.any())
        if any_div:
            ps = np.where(diverged[:, None], p0, p)  # finite stand-in for diverged envs
            vs = np.where(diverged[:, None], v0, v)
            ps = np.where(np.isfinite(ps), ps, 0.0)
            vs = np.where(np.isfinite(vs), vs, 0.0)
        else:
            ps, vs = p, v

        # ---- constraints (values and violations)
        cvals = np.empty((n, 4))
        np.abs(ps[:, 3], out=cvals[:, 0])
        if self._forced:
            vx_dot = (vs[:, 0] - v0[:, 0]) / self.dt
            vx_dot = vx_dot - 0.5 * (v0[:, 1] * v0[:, 2] + vs[:, 1] * vs[:, 2])
            np.abs(vx_dot, out=cvals[:, 1])
            phi_ddot = (vs[:, 2] - v0[:, 2]) / self.dt
            np.abs(phi_ddot, out=cvals[:, 2])
        else:  # (v_x_dot, phi_ddot) as finite differences of columns 0 and 2 in one go
            d = vs[:, 0:3:2] - v0[:, 0:3:2]
            d /= self.dt
            np.abs(d, out=cvals[:, 1:3])
        cvals[:, 3] = tau_dem
        viol = cvals > self._viol_thr
        excess = cvals / self._bounds
        excess -= 1.0
        _MAX(excess, 0.0, out=excess)  # NaN stays NaN ...
        np.fmin(excess, 1.0, out=excess)  # ... and becomes 1 here (fmin ignores NaN): min(1, max(0, x)), NaN -> 1
        fell = cvals[:, 0] > self.cfg.fall_threshold  # cvals[:, 0] = |theta_p|
        tipped = self._tipped()
        if tipped is not None:
            fell |= tipped  # MuJoCo only: rolled over about b_y (the analytic model has no roll)
        if any_div:
            fell &= ~diverged
            terminated = fell | diverged
        else:
            terminated = fell.copy()
        # Gymnasium's TimeLimit rule (truncated may coincide with terminated); the single env
        # leaves this to the TimeLimit wrapper of gymnasium.make (time_limit=False)
        if self.time_limit:
            truncated = self.steps >= self.cfg.max_episode_steps
        else:
            truncated = np.zeros(n, dtype=bool)

        # ---- observation, reward
        self.task.update(self.t)
        obs = self._observe(ps, vs)
        if any_div:
            obs = np.where(diverged[:, None], self.last_obs, obs)
        self.last_obs = obs
        err = self.task.error(ps, vs)
        rw = self.cfg.reward
        e = err / self._track_scale if self._track_scale is not None else err
        track = np.exp(-_SUM(e * e, axis=1))  # in [0, 1] or NaN
        np.fmax(track, 0.0, out=track)  # NaN -> 0
        ta = self.tau_act / self.tau_max
        effort = _SUM(ta * ta, axis=1) / self.n_w  # == np.mean(ta ** 2, axis=1)
        cpen = _SUM(excess, axis=1)
        terms = {
            "alive": np.full(n, rw.w_alive),
            "tracking": rw.w_track * track,
            "effort": -rw.w_effort * effort,
            "constraint": -rw.w_constraint * cpen,
            "fall": np.where(terminated, -rw.w_fall, 0.0),
        }
        reward = terms["alive"] + terms["tracking"] + terms["effort"] + terms["constraint"] + terms["fall"]
        self.done = terminated | truncated
        info = {
            "t": self.t.copy(),
            "tracking_error": np.where(np.isfinite(err), err, 0.0),
            "constraint_values": {"theta_p": cvals[:, 0], "v_x_dot": cvals[:, 1], "phi_ddot": cvals[:, 2],
                                  "tau": cvals[:, 3]},
            "violations": {"theta_p": viol[:, 0], "v_x_dot": viol[:, 1], "phi_ddot": viol[:, 2], "tau": viol[:, 3]},
            "cost": _SUM(viol, axis=1, dtype=np.float64),
            "reward_terms": terms,
            "tau": self.tau_act.copy(),
            "tau_demanded": tau_cmd,
            "tau_saturated": saturated,
            "action_clipped": clipped,
            "fell": fell,
            "tipped": tipped if tipped is not None else np.zeros(n, dtype=bool),
            "diverged": diverged,
            "push": push,
            "p": ps,
            "v": vs,
        }
        info.update(self.task.reference_info())
        return obs, reward, terminated, truncated, info

    def _tipped(self):
        f = getattr(self.backend, "tipped", None)
        return None if f is None else f()

    # ------------------------------------------------------------------ observation
    def _observe(self, p, v, sel=slice(None)):
        """Observations of envs ``sel`` from their true state ``p``, ``v`` (len(sel), 4).

        Written straight into a float32 array and clipped there: clipping commutes with the
        (monotonic, round-to-nearest) float64 -> float32 cast because the bounds are float32
        numbers, so this equals clipping in float64 and casting after."""
        if self._noisy or self._biased:
            meas = np.concatenate([p[:, 3:4], v[:, 3:4], v[:, 0:3], p[:, 0:3]], axis=1) + self.bias[sel]
            if self._noisy:
                meas = meas + rng.normal(self.key[sel], rng.STREAM_NOISE, self.steps[sel].astype(np.uint64), 8) * self._noise_std
            pm = np.stack([meas[:, 5], meas[:, 6], meas[:, 7], meas[:, 0]], axis=1)
            vm = np.stack([meas[:, 2], meas[:, 3], meas[:, 4], meas[:, 1]], axis=1)
        else:
            pm, vm = p, v
        obs = np.empty((len(p), self.obs_dim), dtype=np.float32)
        obs[:, 0] = pm[:, 3]
        obs[:, 1] = vm[:, 3]
        obs[:, 2:5] = vm[:, 0:3]
        k = self._n_task_obs
        obs[:, 5:5 + k] = self.task.observe(pm, vm, sel)
        if self.cfg.privileged:
            j = 5 + k
            obs[:, j:j + 2] = p[:, 0:2]
            obs[:, j + 2] = np.sin(p[:, 2])
            obs[:, j + 3] = np.cos(p[:, 2])
            obs[:, j + 4] = p[:, 3]
            obs[:, j + 5:j + 9] = v
        _MIN(_MAX(obs, self.obs_low, out=obs), self.obs_high, out=obs)
        nan = np.isnan(obs)  # after clipping only NaN is non-finite
        if _ANY(nan, axis=None):
            obs[nan] = 0.0
        return obs


def _state_arg(x, m, name):
    a = np.asarray(x, dtype=float)
    if a.shape == (4,):
        a = np.broadcast_to(a, (m, 4))
    if a.shape != (m, 4):
        raise StateShapeError(f"{name} must have shape (4,) or ({m}, 4); got {np.shape(x)}")
    if not np.all(np.isfinite(a)):
        raise StateShapeError(f"{name} contains NaN or inf")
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
