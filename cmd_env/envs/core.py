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
        return CMDParams.preset(preset, **d)
    raise ParameterError("params", params, "a CMDParams, a preset name or a dict {preset:, field: value}")


class CMDCore:
    """``N`` environments of one task on one backend, stepped together."""

    def __init__(self, task_cls, cfg: EnvConfig, n_envs: int = 1, time_limit: bool = True):
        self.cfg = cfg
        self.time_limit = bool(time_limit)
        self.n = int(n_envs)
        self.params = resolve_params(cfg.params)
        self.tau_max = float(cfg.constraints.tau_limit or self.params.tau_max)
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
        if not np.all(np.isfinite(a)):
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
        a = self.check_action(action)
        ac = np.clip(a, -1.0, 1.0)
        clipped = np.any(ac != a, axis=1)
        p0, v0 = self.backend.get_state()
        with np.errstate(all="ignore"):
            tau_cmd = self.demanded_torque(ac, p0, v0)
        tau_ok = np.isfinite(tau_cmd).all(axis=1)
        tau_cmd = np.where(tau_ok[:, None], tau_cmd, 0.0)
        tau_sat = np.clip(tau_cmd, -self.tau_max, self.tau_max)
        saturated = np.any(np.abs(tau_cmd) > self.tau_max * (1 + 1e-9), axis=1)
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

        push = np.zeros((self.n, 3))
        if self._push is not None:
            due = np.nonzero(self.t >= self.next_push - 1e-9)[0]
            if due.size:
                k = self.key[due]
                u = rng.uniform(k, rng.STREAM_PUSH, self.push_count[due] + np.uint64(1), 4)
                dv = (2 * u[:, :3] - 1) * np.asarray(self._push.dv_max)
                push[due] = dv
                v0[due, 0] += dv[:, 0]
                v0[due, 1] += dv[:, 1]
                v0[due, 3] += dv[:, 2]
                self.backend.set_state(due, p0[due], v0[due])
                lo, hi = self._push.interval
                self.next_push[due] += lo + (hi - lo) * u[:, 3]
                self.push_count[due] += np.uint64(1)

        p, v = self.backend.step(self.tau_act)
        p = p.copy()
        v = v.copy()
        self.t += self.dt
        self.steps += 1

        with np.errstate(all="ignore"):
            finite = np.isfinite(p).all(axis=1) & np.isfinite(v).all(axis=1)
            diverged = ~finite | (np.abs(v[:, :2]) > V_LIMIT).any(axis=1) | (np.abs(v[:, 2:]) > W_LIMIT).any(axis=1)
            diverged |= ~tau_ok
            ps = np.where(diverged[:, None], p0, p)  # finite stand-in for diverged envs
            vs = np.where(diverged[:, None], v0, v)
            ps = np.where(np.isfinite(ps), ps, 0.0)
            vs = np.where(np.isfinite(vs), vs, 0.0)

            # ---- constraints (values and violations)
            cc = self.cfg.constraints
            vx_dot = (vs[:, 0] - v0[:, 0]) / self.dt
            if cc.accel_mode == "forced":
                vx_dot = vx_dot - 0.5 * (v0[:, 1] * v0[:, 2] + vs[:, 1] * vs[:, 2])
            phi_ddot = (vs[:, 2] - v0[:, 2]) / self.dt
            tau_dem = np.max(np.abs(tau_cmd), axis=1)
            cvals = np.stack([np.abs(ps[:, 3]), np.abs(vx_dot), np.abs(phi_ddot), tau_dem], axis=1)
            bounds = np.array([cc.theta_bar_p, cc.w_bar_1, cc.w_bar_2, self.tau_max])
            viol = cvals > bounds * (1 + 1e-9)
            excess = np.minimum(1.0, np.maximum(0.0, cvals / bounds - 1.0))
            excess = np.where(np.isfinite(excess), excess, 1.0)
        fell = (np.abs(ps[:, 3]) > self.cfg.fall_threshold) & ~diverged
        terminated = fell | diverged
        # Gymnasium's TimeLimit rule (truncated may coincide with terminated); the single env
        # leaves this to the TimeLimit wrapper of gymnasium.make (time_limit=False)
        if self.time_limit:
            truncated = self.steps >= self.cfg.max_episode_steps
        else:
            truncated = np.zeros(self.n, dtype=bool)

        # ---- observation, reward
        self.task.update(self.t)
        obs = self._observe(ps, vs)
        obs = np.where(diverged[:, None], self.last_obs, obs)
        self.last_obs = obs
        err = self.task.error(ps, vs)
        rw = self.cfg.reward
        scale = np.asarray(rw.track_scale, float) if rw.track_scale else np.ones(err.shape[1])
        with np.errstate(all="ignore"):
            track = np.exp(-np.sum((err / scale) ** 2, axis=1))
        track = np.where(np.isfinite(track), track, 0.0)
        effort = np.mean((self.tau_act / self.tau_max) ** 2, axis=1)
        cpen = excess.sum(axis=1)
        terms = {
            "alive": np.full(self.n, rw.w_alive),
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
            "constraint_values": {n: cvals[:, i] for i, n in enumerate(CONSTRAINT_NAMES)},
            "violations": {n: viol[:, i] for i, n in enumerate(CONSTRAINT_NAMES)},
            "cost": viol.sum(axis=1).astype(np.float64),
            "reward_terms": terms,
            "tau": self.tau_act.copy(),
            "tau_demanded": tau_cmd,
            "tau_saturated": saturated,
            "action_clipped": clipped,
            "fell": fell,
            "diverged": diverged,
            "push": push,
            "p": ps,
            "v": vs,
        }
        info.update(self.task.reference_info())
        return obs, reward, terminated, truncated, info

    # ------------------------------------------------------------------ observation
    def _observe(self, p, v, sel=slice(None)):
        """Observations of envs ``sel`` from their true state ``p``, ``v`` (len(sel), 4)."""
        if self._noisy or self._biased:
            meas = np.concatenate([p[:, 3:4], v[:, 3:4], v[:, 0:3], p[:, 0:3]], axis=1) + self.bias[sel]
            if self._noisy:
                meas = meas + rng.normal(self.key[sel], rng.STREAM_NOISE, self.steps[sel].astype(np.uint64), 8) * self._noise_std
            pm = np.stack([meas[:, 5], meas[:, 6], meas[:, 7], meas[:, 0]], axis=1)
            vm = np.stack([meas[:, 2], meas[:, 3], meas[:, 4], meas[:, 1]], axis=1)
        else:
            pm, vm = p, v
        parts = [pm[:, 3:4], vm[:, 3:4], vm[:, 0:3], self.task.observe(pm, vm, sel)]
        if self.cfg.privileged:
            parts.append(np.stack([p[:, 0], p[:, 1], np.sin(p[:, 2]), np.cos(p[:, 2]), p[:, 3],
                                   v[:, 0], v[:, 1], v[:, 2], v[:, 3]], axis=1))
        obs = np.concatenate(parts, axis=1)
        with np.errstate(invalid="ignore"):
            obs = np.clip(obs, self.obs_low, self.obs_high)
        obs = np.where(np.isfinite(obs), obs, 0.0)
        return obs.astype(np.float32)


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
