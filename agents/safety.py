"""A projection safety layer: the action closest to the policy's that the model says keeps the bounds.

Given the observation every entry sees (the sensor part ``theta_p, theta_p_dot, v_x, v_y,
phi_dot``, decoded by name from the env's observation table; no privileged state) and a
torque-mode action ``a`` in ``[-1, 1]^n_w`` (``tau = a tau_max``), :class:`SafetyLayer` returns
the torque closest in least squares to the policy's one subject to the env's constraint spec
(``env.unwrapped.constraint_spec``), ``m`` = ``margin`` (default 0.999) on the lean and
acceleration bounds and ``m_tau`` = ``torque_margin`` (default 1) on the torque limit -- both 0.25:
the entry held to a quarter of every bound of the spec it is scored against::

    min_tau  ||tau - tau_pol||^2
    s.t.     |tau_i| <= m_tau tau_max                              (per wheel; m_tau = torque_margin, default 1)
             |a_x(s, tau)|, |a_x(s+, tau)|           <= m w_bar_1  (v_x_dot; "forced": v_x_dot - v_y phi_dot)
             |phi_ddot(s, tau)|, |phi_ddot(s+, tau)| <= m w_bar_2
             lo_theta(s) <= theta_ddot(s, tau) <= hi_theta(s)      (tilt barrier, below)

At the observed state ``s`` the accelerations are affine in ``tau``: ``v_dot = f(s) + G(s) Lambda
tau`` with ``f, G`` from the model's own input-affine form (:func:`cmd_env.model.drift_and_input`,
the generated equations of motion; exact, since ``v_dot`` is affine in ``u = Lambda tau``). The
env reports the accelerations at the *end* of the period (its state derivative at ``s+``, the
torque held), and ``s+ = RK4(s, tau)`` depends on ``tau`` -- above all through ``theta_p_dot``,
which one period of wheel torque changes by up to ~4 rad/s. So the two acceleration rows are
also imposed at ``s+``, linearised in ``tau`` (Gauss-Newton: the model's RK4 step
:func:`cmd_env.model.rk4_step` and ``drift_and_input`` at ``s+``, Jacobian by forward
differences) at the policy's torque, then re-linearised at the answer (``lookahead`` = 2
linearisations; 0: start-of-period rows only). Measured on BodyVelocity with a random policy:
worst end-of-period acceleration 1.17x / 1.10x the bounds with start-of-period rows only,
1.0000003x with ``lookahead = 2`` (the float32 action rounding; hence ``margin = 0.999``).

The problem is a 4-variable QP with at most 5 two-sided rows and a box, solved by DAQP
(``daqp.solve``) per env; envs whose action already satisfies every row are returned
unchanged (bit for bit) without a solve. The model is the controller's nominal one
(:func:`cmd_env.evaluation.entries.nominal_params`: the env's preset, not a perturbed plant),
as for the baselines.

Tilt barrier (the choice)
-------------------------
``|theta_p| <= theta_bar`` (times ``m``) has relative degree 2 in ``tau``. The layer uses a
discrete-time exponential barrier on ``h2 = p (theta_bar - theta) - theta_dot`` (and its mirror
for the lower bound), ``p`` = ``barrier_rate`` [1/s] (default 10): with ``theta_ddot`` held over
the control period ``dt``, the one-step prediction ``theta+ = theta + dt theta_dot + dt^2/2
theta_ddot``, ``theta_dot+ = theta_dot + dt theta_ddot`` must satisfy ``h2(+) >= (1 - p dt) h2``,
which is affine in ``theta_ddot``::

    theta_ddot <= (p^2 (theta_bar - theta) - 2 p theta_dot) / (1 + p dt / 2)

(the continuous-time exponential CBF ``h_ddot + 2p h_dot + p^2 h >= 0`` divided by ``1 + p dt/2``),
intersected with the plain one-step condition ``|theta+| <= theta_bar``. Keeping ``h2 >= 0`` keeps
``theta_dot <= p (theta_bar - theta)``: the pitch slows down before the bound rather than at it.
Outside the safe set (after a push) the same inequality asks ``h2`` to recover at rate ``p``.
The tilt row is imposed at ``s`` (it already predicts one period ahead).

Fallback (counted): the stage of each env's answer is ``stage[i]`` (also ``info["safety_stage"]``
and :attr:`SafetyLayer.counts`):

* 0 -- the policy's torque satisfies every row: returned unchanged (bit for bit);
* 1 -- the full QP;
* 2 -- the full QP is infeasible (the box and the rows contradict): the tilt barrier is dropped;
* 3 -- still infeasible: least violation -- the torque in the box minimising the squared
  violations of the acceleration rows relative to their bounds (plus ``1e-6 ||tau -
  tau_pol||^2`` to make the answer unique).

The bounds hold *in the nominal model at the measured state*: on the env the plant may differ
(MuJoCo's rollers and contacts, the robustness suite's parameter changes), sensor noise enters
the state the layer sees, and pushes act after the observation. Use sites: :class:`SafetyVecEnv`
(training, an SB3 ``VecEnvWrapper``; ``cmd-bench train --safety project``), :class:`SafePolicy`
(evaluation, and around any ``Policy`` -- a baseline, a residual -- in Python).
"""

from __future__ import annotations

import numpy as np
from stable_baselines3.common.vec_env import VecEnvWrapper

from cmd_env.errors import ConvergenceError, MissingDependencyError, ParameterError, StateShapeError

#: the observation entries the layer reads (the env's sensor part, present in every task)
SENSOR_KEYS = ("theta_p", "theta_p_dot", "v_x", "v_y", "phi_dot")
#: names of the QP's general rows, in order
ROWS = ("v_x_dot", "phi_ddot", "theta_ddot")
#: stage names (index = stage)
STAGES = ("unchanged", "projected", "tilt_dropped", "least_violation")
#: weight of ``||tau - tau_pol||^2`` in the least-violation stage
LV_EPS = 1e-6
#: slack [SI] within which an end-of-period row counts as met (DAQP's default primal tolerance)
PRIMAL_TOL = 1e-6
#: forward-difference step [N m] of the end-of-period rows' Jacobian
FD_STEP = 1e-6
#: the kinds ``cmd-bench train --safety`` accepts
KINDS = ("project",)

_EXIT_OK = (1, 2)  # daqp: optimal, soft optimal
_EXIT_INFEASIBLE = -1


def _daqp():
    try:
        import daqp
    except ImportError:  # pragma: no cover - daqp is a dependency
        raise MissingDependencyError("daqp", purpose="the projection safety layer's QP") from None
    return daqp


def _find_core(env):
    """The ``CMDCore`` behind a cmd_env single env, Gymnasium vector env or SB3 VecEnv (wrappers too)."""
    obj = env
    for _ in range(32):
        if obj is None:
            break
        for cand in (obj, getattr(obj, "unwrapped", None)):
            core = getattr(cand, "core", None) if cand is not None else None
            if core is not None and hasattr(core, "constraint_spec") and hasattr(core, "obs_spec"):
                return core
        envs = getattr(obj, "envs", None)
        if envs:
            obj = envs[0]
            continue
        nxt = None
        for name in ("venv", "vector_env", "env"):
            nxt = getattr(obj, name, None)
            if nxt is not None:
                break
        obj = nxt
    raise ParameterError("env", type(env).__name__, "a cmd_env env (single, Gymnasium vector or SB3 VecEnv)")


def _model_state(s):
    """The model's ``(p, v)`` (n, 4) of decoded sensor states ``s`` (n, 5) = (theta_p, theta_p_dot,
    v_x, v_y, phi_dot): position and heading 0 (the dynamics do not depend on them)."""
    p = np.zeros((s.shape[0], 4))
    p[:, 3] = s[:, 0]
    v = np.stack([s[:, 2], s[:, 3], s[:, 4], s[:, 1]], axis=1)  # (v_x, v_y, phi_dot, theta_p_dot)
    return p, v


def _positive(name, value, what):
    try:
        x = float(value)
    except (TypeError, ValueError):
        raise ParameterError(name, value, what) from None
    if not (np.isfinite(x) and x > 0):
        raise ParameterError(name, value, what)
    return x


class SafetyLayer:
    """Projection of torque-mode actions onto the constraint spec through the model (module doc).

    ``params``: the model (:class:`cmd_env.model.CMDParams`); ``spec``: the env's
    :class:`~cmd_env.envs.constraints.ConstraintSpec` (its ``tau`` is the torque limit and the
    action scale ``tau = a tau``); ``dt``: the control period [s]; ``obs_names``: the env's
    observation names (must contain :data:`SENSOR_KEYS`). Prefer :meth:`from_env`.
    """

    def __init__(self, params, spec, dt: float, obs_names, *, barrier_rate: float = 10.0, margin: float = 0.999,
                 lookahead: int = 2, substeps: int = 2, torque_margin: float = 1.0):
        self.params = params
        self.spec = spec
        self.dt = _positive("dt", dt, "a finite control period > 0 [s]")
        self.barrier_rate = _positive("barrier_rate", barrier_rate, "a finite rate > 0 [1/s]")
        self.margin = _positive("margin", margin, "a factor in (0, 1] on the acceleration bounds")
        if self.margin > 1:
            raise ParameterError("margin", margin, "a factor in (0, 1] on the acceleration bounds")
        if not (isinstance(lookahead, (int, np.integer)) and 0 <= lookahead <= 5):
            raise ParameterError("lookahead", lookahead, "an integer in [0, 5] (linearisations of the end-of-period rows)")
        if not (isinstance(substeps, (int, np.integer)) and substeps >= 1):
            raise ParameterError("substeps", substeps, "an integer >= 1 (RK4 steps per period of the prediction)")
        self.lookahead, self.substeps = int(lookahead), int(substeps)
        if spec.accel_mode not in ("total", "forced"):
            raise ParameterError("accel_mode", spec.accel_mode, "'total' or 'forced'")
        names = tuple(obs_names)
        missing = [k for k in SENSOR_KEYS if k not in names]
        if missing:
            raise StateShapeError(f"the safety layer needs the observation entries {list(SENSOR_KEYS)}; "
                                  f"this observation lacks {missing} (entries {list(names)})")
        self.obs_dim = len(names)
        self.ix = np.array([names.index(k) for k in SENSOR_KEYS])
        self.n_w = int(params.n_w)
        self.tau_max = _positive("spec.tau", spec.tau, "a torque limit > 0 [N m]")
        self.torque_margin = _positive("torque_margin", torque_margin, "a factor in (0, 1] on the torque limit")
        if self.torque_margin > 1:
            raise ParameterError("torque_margin", torque_margin, "a factor in (0, 1] on the torque limit")
        #: the box of the projected torques [N m]: ``torque_margin * tau_max`` (the action scale
        #: stays ``tau_max``: ``tau = a tau_max``)
        self.tau_box = self.torque_margin * self.tau_max
        self.Lambda = np.array(params.Lambda, dtype=float)
        self.counts = np.zeros(len(STAGES), dtype=np.int64)
        self._ws = None  # the solver's reusable arrays (built on first use)

    @classmethod
    def from_env(cls, env, params=None, **kwargs) -> "SafetyLayer":
        """The layer of a cmd_env env (single, Gymnasium vector or SB3 VecEnv, wrapped or not): its
        constraint spec, control period, observation names and nominal model; torque mode only."""
        from cmd_env.evaluation.entries import nominal_params

        core = _find_core(env)
        if core.cfg.action_mode != "torque":
            raise ParameterError("action_mode", core.cfg.action_mode, "'torque' (the safety layer projects wheel "
                                 "torques tau = a tau_max)")
        P = params if params is not None else nominal_params(core.cfg.params)
        kwargs.setdefault("substeps", int(core.cfg.substeps))
        return cls(P, core.constraint_spec, core.cfg.dt, tuple(s[0] for s in core.obs_spec), **kwargs)

    def __getstate__(self):  # picklable / deep-copyable: the solver workspace is rebuilt on use
        state = dict(self.__dict__)
        state["_ws"] = None
        return state

    def fresh(self) -> "SafetyLayer":
        """A copy with its stage counts at zero (e.g. the evaluation twin of a training layer)."""
        import copy

        out = copy.deepcopy(self)
        out.counts[:] = 0
        return out

    @property
    def config(self) -> dict:
        out = {"kind": "project", "barrier_rate": self.barrier_rate, "margin": self.margin,
               "lookahead": self.lookahead, "accel_mode": self.spec.accel_mode}
        if self.torque_margin != 1.0:
            out["torque_margin"] = self.torque_margin
        return out

    # ------------------------------------------------------------------------------------------
    def _obs(self, obs) -> np.ndarray:
        o = np.asarray(obs, dtype=np.float64)
        if o.ndim != 2 or o.shape[1] != self.obs_dim:
            raise StateShapeError(f"observation must have shape (n, {self.obs_dim}) or ({self.obs_dim},); got "
                                  f"{np.shape(obs)}")
        s = o[:, self.ix]
        if not np.all(np.isfinite(s)):
            raise ParameterError("observation", s[~np.isfinite(s).all(axis=1)][0].tolist(),
                                 f"finite values of {list(SENSOR_KEYS)}")
        return s

    def affine(self, obs) -> tuple[np.ndarray, np.ndarray]:
        """``(A (n, 3, n_w), b (n, 3))``: the rows :data:`ROWS` equal ``A tau + b`` at each state
        (the model's ``v_dot = f + G Lambda tau``; "forced": ``b_0 -= v_y phi_dot``)."""
        return self._affine(self._obs(np.atleast_2d(obs)))

    def _affine(self, s):
        from cmd_env.model import drift_and_input

        f, G = drift_and_input(*_model_state(s), self.params)
        sel = [0, 2, 3]
        A = G[:, sel, :] @ self.Lambda
        b = f[:, sel].copy()
        if self.spec.accel_mode == "forced":
            b[:, 0] -= s[:, 3] * s[:, 4]
        return A, b

    def row_bounds(self, obs) -> tuple[np.ndarray, np.ndarray]:
        """``(lo, hi)`` (n, 3) of the rows :data:`ROWS` (accelerations within the margin; the tilt
        barrier's interval for ``theta_ddot``)."""
        return self._bounds(self._obs(np.atleast_2d(obs)))

    def _bounds(self, s):
        th, dth = s[:, 0], s[:, 1]
        tb, p, dt = self.margin * float(self.spec.theta_p), self.barrier_rate, self.dt
        den = 1.0 + 0.5 * p * dt
        hi_cbf = (p * p * (tb - th) - 2 * p * dth) / den
        lo_cbf = (-p * p * (tb + th) - 2 * p * dth) / den
        hi_one = 2.0 * (tb - th - dt * dth) / (dt * dt)  # theta+ <= theta_bar
        lo_one = 2.0 * (-tb - th - dt * dth) / (dt * dt)  # theta+ >= -theta_bar
        n = s.shape[0]
        lo, hi = np.empty((n, 3)), np.empty((n, 3))
        w1, w2 = self.margin * float(self.spec.v_x_dot), self.margin * float(self.spec.phi_ddot)
        lo[:, 0], hi[:, 0] = -w1, w1
        lo[:, 1], hi[:, 1] = -w2, w2
        lo[:, 2], hi[:, 2] = np.maximum(lo_cbf, lo_one), np.minimum(hi_cbf, hi_one)
        return lo, hi

    # ------------------------------------------------------------------------------------------
    def _solve(self, tau_p, A, lo, hi):
        """DAQP on ``min ||tau - tau_p||^2`` s.t. box and ``lo <= A tau <= hi``; (x, exitflag)."""
        n, m = self.n_w, A.shape[0]
        if self._ws is None:
            self._ws = {"daqp": _daqp(), "H": np.eye(n), "sense": {}, "box": np.full(n, self.tau_box)}
        ws = self._ws
        sense = ws["sense"].get(m)
        if sense is None:
            sense = ws["sense"][m] = np.zeros(n + m, dtype=np.int32)
        bu = np.empty(n + m)
        bl = np.empty(n + m)
        bu[:n] = ws["box"]
        bl[:n] = -ws["box"]
        bu[n:] = hi
        bl[n:] = lo
        x, _, flag, _ = ws["daqp"].solve(ws["H"], -tau_p, np.ascontiguousarray(A), bu, bl, sense)
        return np.asarray(x, dtype=np.float64), int(flag)

    def _least_violation(self, tau_p, A, lo, hi):
        """min ||s||^2 + eps ||tau - tau_p||^2 over the box, rows scaled by their bound, s >= 0."""
        daqp = _daqp()
        n, m = self.n_w, A.shape[0]
        scale = np.maximum(np.maximum(np.abs(lo), np.abs(hi)), 1e-12)
        As, los, his = A / scale[:, None], lo / scale, hi / scale
        H = np.diag(np.concatenate([np.full(n, LV_EPS), np.ones(m)]))
        f = np.concatenate([-LV_EPS * np.asarray(tau_p, dtype=np.float64), np.zeros(m)])
        Ag = np.block([[As, -np.eye(m)], [As, np.eye(m)]])
        bu = np.concatenate([np.full(n, self.tau_box), np.full(m, 1e30), his, np.full(m, 1e30)])
        bl = np.concatenate([np.full(n, -self.tau_box), np.zeros(m), np.full(m, -1e30), los])
        sense = np.zeros(n + m + 2 * m, dtype=np.int32)
        x, _, flag, _ = daqp.solve(H, f, np.ascontiguousarray(Ag), bu, bl, sense)
        if int(flag) not in _EXIT_OK:
            raise ConvergenceError(f"the safety layer's least-violation QP failed (daqp exit flag {int(flag)})")
        return np.asarray(x[:n], dtype=np.float64)

    def end_rows(self, s, tau) -> np.ndarray:
        """The acceleration rows (v_x_dot, phi_ddot) the env reports: at the model's end-of-period
        state ``s+ = RK4(s, tau)`` under the held ``tau`` (decoded sensor states ``s`` (n, 5))."""
        from cmd_env.model import rk4_step

        p, v = _model_state(s)
        p1, v1 = rk4_step(p, v, tau, self.params, self.dt, self.substeps)
        s1 = np.stack([p1[:, 3], v1[:, 3], v1[:, 0], v1[:, 1], v1[:, 2]], axis=1)
        A1, b1 = self._affine(s1)
        return np.einsum("nij,nj->ni", A1[:, :2], tau) + b1[:, :2]

    def _plus_rows(self, s, tau):
        """Linearisation of :meth:`end_rows` at ``tau``: ``(g (n, 2), J (n, 2, n_w))`` (forward
        differences, step :data:`FD_STEP` N m; one batched RK4 call of ``n (1 + n_w)`` states)."""
        n, m = tau.shape
        T = np.repeat(tau[:, None, :], m + 1, axis=1)
        T[:, 1:, :] += FD_STEP * np.eye(m)[None]
        S = np.repeat(s[:, None, :], m + 1, axis=1).reshape(-1, s.shape[1])
        g = self.end_rows(S, T.reshape(-1, m)).reshape(n, m + 1, 2)
        J = (g[:, 1:, :] - g[:, :1, :]).transpose(0, 2, 1) / FD_STEP
        return g[:, 0, :], J

    def rows(self, obs, tau=None):
        """``(A (n, r, n_w), lo (n, r), hi (n, r))``: the general rows ``lo <= A tau <= hi`` of the QP
        (:data:`ROWS` at the observed state; with ``lookahead`` and ``tau`` given, then the two
        acceleration rows at ``s+ = RK4(s, tau)``)."""
        s = self._obs(np.atleast_2d(np.asarray(obs, dtype=np.float64)))
        A, lo, hi, _ = self._rows(s, None if tau is None else np.atleast_2d(np.asarray(tau, dtype=np.float64)))
        return A, lo, hi

    def _rows(self, s, tau):
        A, b = self._affine(s)
        lo, hi = self._bounds(s)
        lo, hi = lo - b, hi - b  # rows on A tau
        if self.lookahead and tau is not None:
            g, J = self._plus_rows(s, tau)
            off = np.einsum("nij,nj->ni", J, tau) - g  # rows J tau' within [lo, hi] - g + J tau
            A = np.concatenate([A, J], axis=1)
            lo = np.concatenate([lo, lo[:, :2] + b[:, :2] + off], axis=1)
            hi = np.concatenate([hi, hi[:, :2] + b[:, :2] + off], axis=1)
        return A, lo, hi, b

    def _solve_one(self, t, A, lo, hi):
        """(tau, stage) for one env whose policy torque ``t`` breaks a row (stages 1-3)."""
        x, flag = self._solve(t, A, lo, hi)
        if flag in _EXIT_OK:
            return x, 1
        keep = [r for r in range(A.shape[0]) if r != 2]  # drop the tilt barrier (row 2)
        x, flag = self._solve(t, A[keep], lo[keep], hi[keep])
        if flag in _EXIT_OK:
            return x, 2
        return self._least_violation(t, A[keep], lo[keep], hi[keep]), 3

    def project_torque(self, tau, obs) -> tuple[np.ndarray, np.ndarray]:
        """``(tau_safe, stage)`` for policy torques ``tau`` (n, n_w) or (n_w,) [N m] at observations
        ``obs`` (n, obs_dim) or (obs_dim,); ``stage`` (n,) as in the module doc."""
        tau_in = np.asarray(tau, dtype=np.float64)
        single = tau_in.ndim == 1
        t = np.atleast_2d(tau_in)
        o = np.atleast_2d(np.asarray(obs, dtype=np.float64))
        if t.ndim != 2 or t.shape[1] != self.n_w:
            raise StateShapeError(f"torques must have shape (n, {self.n_w}) or ({self.n_w},); got {tau_in.shape}")
        if o.shape[0] != t.shape[0]:
            raise StateShapeError(f"{t.shape[0]} actions but {o.shape[0]} observations")
        if not np.all(np.isfinite(t)):
            raise ParameterError("action", t[~np.isfinite(t).all(axis=1)][0].tolist(), "finite values")
        s = self._obs(o)
        A, lo, hi, b = self._rows(s, t)
        r = np.einsum("nij,nj->ni", A, t)
        ok = (np.abs(t) <= self.tau_box).all(axis=1) & (r >= lo).all(axis=1) & (r <= hi).all(axis=1)
        out = t.copy()
        stage = np.zeros(t.shape[0], dtype=np.int64)
        idx = np.nonzero(~ok)[0]
        for i in idx:
            out[i], stage[i] = self._solve_one(t[i], A[i], lo[i], hi[i])
        for _ in range(self.lookahead - 1):  # re-linearise the end-of-period rows at the answer
            if idx.size == 0:
                break
            g, J = self._plus_rows(s[idx], out[idx])
            nb = A.shape[1] - 2
            # answers whose exact end-of-period rows hold (to the solver's tolerance) are final
            bad = ((g < lo[idx, :2] + b[idx, :2] - PRIMAL_TOL) | (g > hi[idx, :2] + b[idx, :2] + PRIMAL_TOL)).any(axis=1)
            if not bad.any():
                break
            idx, g, J = idx[bad], g[bad], J[bad]
            off = np.einsum("nij,nj->ni", J, out[idx]) - g
            A[idx, nb:] = J
            lo[idx, nb:] = lo[idx, :2] + b[idx, :2] + off
            hi[idx, nb:] = hi[idx, :2] + b[idx, :2] + off
            for i in idx:
                out[i], stage[i] = self._solve_one(t[i], A[i], lo[i], hi[i])
        np.clip(out, -self.tau_box, self.tau_box, out=out)  # the solver's primal tolerance (1e-6) on the box
        self.counts += np.bincount(stage, minlength=len(STAGES))
        return (out[0], stage) if single else (out, stage)

    def project(self, action, obs) -> tuple[np.ndarray, np.ndarray]:
        """``(a_safe, stage)`` for torque-mode actions ``a`` (``tau = a tau_max``), same shapes."""
        a = np.asarray(action, dtype=np.float64)
        tau, stage = self.project_torque(a * self.tau_max, obs)
        a_safe = tau / self.tau_max
        ok = stage == 0
        if a.ndim == 1:
            return (a.copy() if ok[0] else a_safe), stage
        a_safe[ok] = a[ok]  # unchanged actions bit for bit (no tau_max round trip)
        return a_safe, stage

    def stage_fractions(self) -> dict:
        """Fraction of projected actions per stage (since construction)."""
        tot = max(int(self.counts.sum()), 1)
        return {name: float(c) / tot for name, c in zip(STAGES, self.counts)} | {"actions": int(self.counts.sum())}


def make_layer(env, kind: str = "project", **kwargs) -> SafetyLayer:
    """The safety layer ``kind`` for ``env`` (``cmd-bench train --safety``)."""
    if kind not in KINDS:
        raise ParameterError("safety", kind, f"one of {KINDS}")
    return SafetyLayer.from_env(env, **kwargs)


class SafetyVecEnv(VecEnvWrapper):
    """Training with the layer in the loop: the agent's action ``a`` is projected on the
    observation the agent acted on, the env receives the projection. ``info["safety_stage"]``
    (module doc), ``info["safety_action"]`` (the applied action); the rollout stores the agent's
    own action (the layer is part of the environment for the learner).

    ``penalty`` (default 0): the reward becomes ``r - penalty * min(1, mean_i (a_i - a_safe_i)^2)``
    (``info["safety_penalty"]``), the agent's incentive to act inside the safe set itself. Why:
    without it, a policy that leans on the tilt barrier never falls, so it loses no alive reward
    while its velocity runs away -- measured: PPO 200 k steps on BodyVelocity, standard suite,
    ``v_y`` RMS error 13-30 m/s at ``|theta_p| = 0.6`` in 8 of 9 scenarios; the tracking
    reward ``exp(-(e/s)^2)`` is flat there and gives no gradient back. The cap keeps
    ``w_alive - penalty - w_effort - w_constraint >= 0`` for ``penalty <= 0.45`` (the envs' rule
    that staying up never pays less than falling)."""

    def __init__(self, venv, layer: SafetyLayer | None = None, penalty: float = 0.0, **kwargs):
        super().__init__(venv)
        self.layer = layer if layer is not None else SafetyLayer.from_env(venv, **kwargs)
        if not (np.isfinite(penalty) and penalty >= 0):
            raise ParameterError("safety_penalty", penalty, "a finite weight >= 0")
        self.penalty = float(penalty)
        if self.action_space.shape != (self.layer.n_w,):
            raise ParameterError("action_space", self.action_space.shape, f"({self.layer.n_w},) torque-mode actions")
        self._obs = None

    def reset(self):
        self._obs = self.venv.reset()
        return self._obs

    def step_async(self, actions):
        if self._obs is None:
            raise ParameterError("step", "before reset", "reset() first (the layer needs the current observation)")
        a_in = np.clip(np.asarray(actions, dtype=np.float64).reshape(self.num_envs, -1), -1.0, 1.0)
        a, self._stage = self.layer.project(a_in, self._obs)
        self._applied = a
        self._pen = self.penalty * np.minimum(1.0, np.mean((a_in - a) ** 2, axis=1))
        self.venv.step_async(a.astype(np.float32))

    def step_wait(self):
        obs, rew, done, infos = self.venv.step_wait()
        if self.penalty > 0:
            rew = (rew.astype(np.float64) - self._pen).astype(np.float32)
        for i in range(self.num_envs):
            infos[i]["safety_stage"] = int(self._stage[i])
            infos[i]["safety_action"] = self._applied[i]
            infos[i]["safety_penalty"] = float(self._pen[i])
        self._obs = obs
        return obs, rew, done, infos


class SafePolicy:
    """``Policy`` wrapper: the inner policy's action projected by ``layer`` on the same observation.
    ``last_stage`` holds the stage(s) of the last call; ``layer.counts`` accumulates them."""

    def __init__(self, inner, layer: SafetyLayer):
        self.inner, self.layer = inner, layer
        self.dt = getattr(inner, "dt", None) or layer.dt
        self.last_stage = None

    def predict(self, observation, state=None, episode_start=None, deterministic: bool = True):
        a, state = self.inner.predict(observation, state=state, episode_start=episode_start,
                                      deterministic=deterministic)
        a_safe, self.last_stage = self.layer.project(np.asarray(a, dtype=np.float64), observation)
        return a_safe.astype(np.asarray(a).dtype if np.asarray(a).dtype.kind == "f" else np.float64), state

    def reset(self) -> None:
        self.inner.reset()


def projected_baseline(env, kind: str = "lqr", **layer_kwargs) -> SafePolicy:
    """Builder of a baseline behind the layer (``cmd-bench eval --builder
    agents.safety:projected_baseline --dt 0.001 --name lqr-proj``; ``kind`` as in
    :func:`cmd_env.evaluation.entries.baseline_policy`): the controller's torques projected on
    the constraint spec at the controller's own period."""
    from cmd_env.evaluation.entries import baseline_policy

    return SafePolicy(baseline_policy(env, kind), SafetyLayer.from_env(env, **layer_kwargs))


def projected_lqr(env) -> SafePolicy:
    """``--builder agents.safety:projected_lqr --dt 0.001 --name lqr-proj``: LQR behind the layer."""
    return projected_baseline(env, "lqr")


def projected_backstepping(env) -> SafePolicy:
    """``--builder agents.safety:projected_backstepping --dt 0.001 --name backstepping-proj``."""
    return projected_baseline(env, "backstepping")
