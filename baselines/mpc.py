"""Constrained nonlinear MPC on the analytic model (CasADi, multiple shooting, RK4).

The upper reference of the benchmark: what tracking is achievable *under the task's
constraints* with the exact model. Core API, like the other baselines::

    c = MPCController(params, task="body_velocity", reference=(1, 1, 4))
    tau = c.control(state, reference, t)       # state = [p (4), v (4)], tau: n_w torques [N m]
    policy = mpc_policy(params, "position", reference=(2, 2, 0))   # a baselines.policy.Policy

Model: :mod:`cmd_env.model.casadi_model` -- the generated kernels of ``cmd_env.model``
instantiated under CasADi symbols (no retyped equations; tested against ``rhs`` to 1e-10).
``config.model = "linear"`` swaps in ``x_dot = A x + B Lambda tau`` from
:func:`cmd_env.model.linearize` (the known-answer test against LQR uses it).

Optimal control problem, solved once per control period ``dt`` (default 20 ms, the shooting
interval equals the control period; each interval is ``substeps`` RK4 steps of the model with
the torque held, the scheme of :func:`cmd_env.model.rk4_step`)::

    min  sum_{k<N} dt [ e_k' Q e_k + (tau_k - tau_t)' R (tau_k - tau_t) + r_dtau |tau_k - tau_{k-1}|^2 ]
         + e_N' P e_N + sum_k (slack_l1 1's_k + slack_l2 |s_k|^2)
    s.t. x_0 = measured state,  x_{k+1} = RK4(x_k, tau_k),  |tau_k,i| <= tau_bar      (hard)
         |theta_p(x_{k+1})| <= m theta_bar_p + s_k,0
         |v_x_dot(x_j, tau_k)| <= m w_bar_1 + s_k,1   (j = k, k+1),  |(v_x,{k+1} - v_x,k)/dt| <= m w_bar_1 + s_k,1
         |phi_ddot(x_j, tau_k)| <= m w_bar_2 + s_k,2  (j = k, k+1),  |(phi_dot_{k+1} - phi_dot_k)/dt| <= m w_bar_2 + s_k,2
         s_k >= 0                                              (s = 0 for bounds not in ``soft``)

(``accel_mode: forced``, the default on the inertial-velocity and position tasks as in the
envs: ``v_x_dot - v_y phi_dot`` (eq 94) in place of ``v_x_dot``; a spinning robot tracking an
inertial velocity cannot keep the total ``|v_x_dot|`` small.)

with ``m = bound_margin`` (default 0.97: room for the ZOH-interval peaks between nodes and the
plant's finer integration). The accelerations are bounded as the state derivative under the
held torque at both ends of each interval (the end is the constraint spec's definition; the
start, where the torque switches, is where a ZOH controller's acceleration jumps) and as the
interval's mean (the finite difference older envs report). The torque bound is always hard
(it is a box and always feasible); the lean and acceleration bounds are soft with an exact
L1 penalty (``slack_l1`` far above their multipliers), so the slack is zero whenever the hard
problem is feasible and positive only where feasibility needs it (e.g. a push, or a start
outside the bounds); the steps with slack are counted in ``diagnostics``.

Tracking error ``e`` per task (reference triple as the envs give it):

* ``body_velocity`` ``(v_xr, v_yr, phi_dot_r)``: ``e = (theta_p - theta_ss, v_x - v_xr,
  v_y - v_yr, phi_dot - phi_dot_r, theta_p_dot)``; ``(theta_ss, tau_t)`` is the exact steady
  state of the nonlinear model (as :class:`baselines.lqr.LQRController` computes it).
* ``inertial_velocity`` ``(x_dot_r, y_dot_r, phi_dot_r)``: the same ``e`` with the body-frame
  reference ``R(-phi_k) (x_dot_r, y_dot_r)`` at each predicted heading (so with
  ``q_vx = q_vy`` it is the inertial velocity error), ``theta_t = 0``, ``tau_t = 0``.
* ``position`` ``(x_r, y_r, phi_r)`` and ``balance`` (reference ``(0, 0, 0)``: hold the start
  pose): ``e = (R(-phi) (x - x_r, y - y_r), phi - phi_r, theta_p, v)``; the heading error is
  not wrapped (``phi_r = 2 pi`` means one turn, as in the paper's Fig 11).

Terminal cost ``P``: the DARE solution of the MPC's own discrete model linearised upright at
rest (reduced to ``(theta_p, v)`` for the velocity tasks, all 8 states for position/balance),
with the stage weights. With the linear model, no active constraint and ``r_dtau = 0`` the
first input is then exactly the infinite-horizon discrete LQR's (tested against python-control).

Warm start: the previous solution shifted by one interval (primal and dual). A solve that
fails (solver status not successful and the iterate violating the constraints by more than
``accept_tol``, a non-finite result or a solver exception) is never raised mid-episode: the
controller applies the previous plan's next input (clipped to the torque bound) and counts it
in ``diagnostics["fallbacks"]``.

Solvers (``solver.name``): ``ipopt`` (default), ``sqpmethod`` (SQP with the ``qrqp`` QP
solver; ``max_iter: 1`` is a real-time iteration) and ``fatrop`` (structure-exploiting interior
point; the decision vector is ordered stage by stage so it can detect the OCP structure).
benchmarks/bench_mpc.py measures them.
"""

from __future__ import annotations

import copy
import dataclasses
import difflib
import math
import time
from dataclasses import dataclass, field, fields

import numpy as np

from cmd_env.errors import InfeasibleError, ParameterError, StateShapeError
from cmd_env.model.params import CMDParams

TASKS = ("body_velocity", "inertial_velocity", "position", "balance")
SOFT_NAMES = ("theta_p", "v_x_dot", "phi_ddot")
SOLVERS = ("ipopt", "sqpmethod", "fatrop")
NX = 8
NS = 3  # slacks per interval: theta_p, v_x_dot, phi_ddot
NG_PATH = 14  # path constraints per interval (two one-sided rows per bounded quantity)
_VEL_IDX = (3, 4, 5, 6, 7)
ACCEL_MODES = ("auto", "total", "forced")
#: ``accel_mode: auto``: the envs' defaults (configs/envs/*.yaml: forced on the inertial-velocity
#: and position tasks, eq 94; total on body velocity and balance, eq 81)
AUTO_ACCEL_MODE = {"body_velocity": "total", "balance": "total", "inertial_velocity": "forced", "position": "forced"}


def accel_mode_of(task: str, mode: str) -> str:
    """The acceleration-bound mode ``total`` or ``forced`` for ``task`` (resolving ``auto``)."""
    return AUTO_ACCEL_MODE[task] if mode == "auto" else mode


def _closest(key, names):
    m = difflib.get_close_matches(str(key), list(names), n=1)
    return f"did you mean {m[0]!r}?" if m else ""


def _num(name, val, lo=None, lo_open=False, integer=False):
    try:
        f = float(val)
    except (TypeError, ValueError):
        raise ParameterError(name, val, "a real number") from None
    if not math.isfinite(f):
        raise ParameterError(name, val, "finite")
    if integer:
        if f != int(f):
            raise ParameterError(name, val, "an integer")
        f = int(f)
    if lo is not None and (f <= lo if lo_open else f < lo):
        raise ParameterError(name, val, f"{'>' if lo_open else '>='} {lo}")
    return f


@dataclass(frozen=True)
class TaskWeights:
    """Stage weights of one task (SI; entries a task does not use are ignored)."""

    q_pos: float = 0.0  #: position error (body frame), position/balance [1/m^2]
    q_phi: float = 0.0  #: heading error, position/balance [1/rad^2]
    q_theta: float = 1.0  #: lean error [1/rad^2]
    q_vx: float = 10.0  #: v_x error [s^2/m^2]
    q_vy: float = 10.0  #: v_y error [s^2/m^2]
    q_phidot: float = 1.0  #: yaw-rate error [s^2/rad^2]
    q_thetadot: float = 0.1  #: pitch rate [s^2/rad^2]
    r_tau: float = 0.1  #: torque deviation from the steady-state torque [1/(N m)^2], > 0
    r_dtau: float = 0.0  #: torque change between intervals [1/(N m)^2]

    def __post_init__(self):
        for f in fields(self):
            object.__setattr__(self, f.name, _num(f.name, getattr(self, f.name), lo=0.0))
        if not self.r_tau > 0:
            raise ParameterError("r_tau", self.r_tau, "> 0 (R must be positive definite)")


def _default_weights():
    return {t: TaskWeights() for t in TASKS}


@dataclass(frozen=True)
class SolverConfig:
    """NLP solver settings."""

    name: str = "ipopt"  #: ipopt | sqpmethod | fatrop
    max_iter: int = 50  #: iterations per control step (sqpmethod: 1 = real-time iteration)
    tol: float = 1e-6  #: convergence tolerance
    accept_tol: float = 1e-5  #: a non-converged iterate is used if it violates g by at most this
    qpsol: str = "qrqp"  #: QP solver of sqpmethod
    options: dict = field(default_factory=dict)  #: extra solver options, passed through
    task_options: dict = field(default_factory=dict)  #: task -> options merged over ``options``

    def __post_init__(self):
        if self.name not in SOLVERS:
            raise ParameterError("solver.name", self.name, f"one of {SOLVERS}", _closest(self.name, SOLVERS))
        object.__setattr__(self, "max_iter", _num("solver.max_iter", self.max_iter, lo=1, integer=True))
        object.__setattr__(self, "tol", _num("solver.tol", self.tol, lo=0.0, lo_open=True))
        object.__setattr__(self, "accept_tol", _num("solver.accept_tol", self.accept_tol, lo=0.0, lo_open=True))
        if not isinstance(self.options, dict):
            raise ParameterError("solver.options", self.options, "a mapping of solver options")
        if not isinstance(self.task_options, dict):
            raise ParameterError("solver.task_options", self.task_options, "a mapping task -> solver options")
        for t, o in self.task_options.items():
            if t not in TASKS:
                raise ParameterError(f"solver.task_options.{t}", o, f"one of {TASKS}", _closest(t, TASKS))
            if not isinstance(o, dict):
                raise ParameterError(f"solver.task_options.{t}", o, "a mapping of solver options")


@dataclass(frozen=True)
class MPCConfig:
    """Horizon, bounds, weights and solver of :class:`MPCController` (configs/baselines/mpc.yaml)."""

    dt: float = 0.02  #: control period = shooting interval [s]
    horizon: int = 25  #: shooting intervals N
    substeps: int = 1  #: RK4 steps per interval in the internal model
    model: str = "nonlinear"  #: nonlinear (generated model) | linear (upright linearisation)
    theta_p: float = 0.6  #: |theta_p| bound [rad] (ConstraintSpec.theta_p)
    v_x_dot: float = 2.0  #: |v_x_dot| bound [m/s^2] (ConstraintSpec.v_x_dot)
    phi_ddot: float = 4.0  #: |phi_ddot| bound [rad/s^2] (ConstraintSpec.phi_ddot)
    tau: float | None = None  #: per-wheel torque bound [N m]; None: params.tau_max
    terminal: str = "dare"  #: terminal cost: dare (DARE of the upright linearisation) | none
    accel_mode: str = "auto"  #: total: bound v_x_dot; forced: v_x_dot - v_y phi_dot (eq 94); auto: the env's
    bound_margin: float = 0.97  #: the MPC enforces this fraction of the lean/acceleration bounds
    soft: tuple = SOFT_NAMES  #: bounds that may be relaxed by a penalised slack
    slack_l1: float = 1e4  #: exact L1 penalty on the slacks
    slack_l2: float = 1e2  #: quadratic penalty on the slacks
    solver: SolverConfig = field(default_factory=SolverConfig)
    weights: dict = field(default_factory=_default_weights)  #: task -> TaskWeights

    def __post_init__(self):
        s = object.__setattr__
        s(self, "dt", _num("dt", self.dt, lo=0.0, lo_open=True))
        s(self, "horizon", _num("horizon", self.horizon, lo=1, integer=True))
        s(self, "substeps", _num("substeps", self.substeps, lo=1, integer=True))
        if self.model not in ("nonlinear", "linear"):
            raise ParameterError("model", self.model, "'nonlinear' or 'linear'")
        if self.accel_mode not in ACCEL_MODES:
            raise ParameterError("accel_mode", self.accel_mode, f"one of {ACCEL_MODES}", _closest(self.accel_mode, ACCEL_MODES))
        if self.terminal not in ("dare", "none"):
            raise ParameterError("terminal", self.terminal, "'dare' or 'none'")
        for n in ("theta_p", "v_x_dot", "phi_ddot"):
            s(self, n, _num(n, getattr(self, n), lo=0.0, lo_open=True))
        if not self.theta_p < math.pi / 2:
            raise ParameterError("theta_p", self.theta_p, "in (0, pi/2) [rad]")
        if self.tau is not None:
            s(self, "tau", _num("tau", self.tau, lo=0.0, lo_open=True))
        s(self, "bound_margin", _num("bound_margin", self.bound_margin, lo=0.0, lo_open=True))
        if not self.bound_margin <= 1.0:
            raise ParameterError("bound_margin", self.bound_margin, "in (0, 1]")
        soft = tuple(self.soft or ())
        for n in soft:
            if n not in SOFT_NAMES:
                raise ParameterError("soft", n, f"a subset of {SOFT_NAMES}", _closest(n, SOFT_NAMES))
        s(self, "soft", soft)
        s(self, "slack_l1", _num("slack_l1", self.slack_l1, lo=0.0))
        s(self, "slack_l2", _num("slack_l2", self.slack_l2, lo=0.0))
        if isinstance(self.solver, dict):
            s(self, "solver", _build(SolverConfig, self.solver, "solver"))
        w = _default_weights()
        for task, val in dict(self.weights or {}).items():
            if task not in TASKS:
                raise ParameterError(f"weights.{task}", val, f"one of {TASKS}", _closest(task, TASKS))
            w[task] = val if isinstance(val, TaskWeights) else _build(TaskWeights, val, f"weights.{task}")
        s(self, "weights", w)

    def replace(self, **kw) -> "MPCConfig":
        names = {f.name for f in fields(self)}
        for k in kw:
            if k not in names:
                raise ParameterError(k, kw[k], "a field of MPCConfig", _closest(k, names))
        return dataclasses.replace(self, **kw)

    def with_spec(self, spec) -> "MPCConfig":
        """This config with the bounds of a ``ConstraintSpec`` (fields ``theta_p``, ``v_x_dot``,
        ``phi_ddot``, ``tau``; read by name, so any object with them works)."""
        return self.replace(theta_p=spec.theta_p, v_x_dot=spec.v_x_dot, phi_ddot=spec.phi_ddot,
                            tau=getattr(spec, "tau", None))


def _build(cls, data, prefix):
    if not isinstance(data, dict):
        raise ParameterError(prefix, data, f"a mapping of {cls.__name__} fields")
    names = {f.name for f in fields(cls)}
    for k in data:
        if k not in names:
            raise ParameterError(f"{prefix}.{k}", data[k], f"a field of {cls.__name__}", _closest(k, names))
    return cls(**data)


def _set_dotted(doc, key, value):
    parts = key.split(".")
    d = doc
    for p in parts[:-1]:
        d = d.setdefault(p, {})
        if not isinstance(d, dict):
            raise ParameterError(key, value, "a dotted path into the MPC config")
    d[parts[-1]] = value


def load_config(overrides=None, path=None) -> MPCConfig:
    """:class:`MPCConfig` from ``configs/baselines/mpc.yaml`` (or ``path``), then ``overrides``:
    a dict of dotted keys (``{"horizon": 30, "weights.position.q_pos": 50}``) or a list of
    ``"KEY=VALUE"`` strings (values parsed as YAML)."""
    import yaml

    from baselines.config import yaml_path

    path = yaml_path("mpc") if path is None else path
    doc = {}
    if path is not None and open_ok(path):
        with open(path) as f:
            doc = yaml.safe_load(f) or {}
    doc = copy.deepcopy(doc)
    items = []
    if isinstance(overrides, dict):
        items = list(overrides.items())
    elif overrides is not None:
        for item in overrides:
            if "=" not in item:
                raise ParameterError("override", item, "KEY=VALUE, e.g. horizon=30")
            k, v = item.split("=", 1)
            items.append((k.strip(), yaml.safe_load(v.strip())))
    for k, v in items:
        _set_dotted(doc, k, v)
    return _build(MPCConfig, doc, "mpc")


def open_ok(path) -> bool:
    from pathlib import Path

    return Path(path).is_file()


# ----------------------------------------------------------------------------------- the OCP
class _OCP:
    """The NLP of one (params, task, config): built once, solved every step."""

    def __init__(self, params: CMDParams, task: str, cfg: MPCConfig):
        import casadi as ca

        from cmd_env.model import linearize
        from cmd_env.model.casadi_model import rhs_function, rk4_function

        self.ca = ca
        nu = params.n_w
        N = cfg.horizon
        dt = cfg.dt
        self.nu, self.N = nu, N
        if cfg.model == "nonlinear":
            f = rhs_function(params)
        else:
            A, B = linearize(params)
            xs = ca.SX.sym("x", NX)
            ts = ca.SX.sym("tau", nu)
            f = ca.Function("rhs_lin", [xs, ts], [ca.mtimes(ca.DM(A), xs) + ca.mtimes(ca.DM(B @ params.Lambda), ts)])
        self.f = f
        F = rk4_function(f, dt, cfg.substeps)
        self.F = F
        W = cfg.weights[task]
        self.velocity = task in ("body_velocity", "inertial_velocity")
        if self.velocity:
            Q = np.diag([W.q_theta, W.q_vx, W.q_vy, W.q_phidot, W.q_thetadot])
        else:
            Q = np.diag([W.q_pos, W.q_pos, W.q_phi, W.q_theta, W.q_vx, W.q_vy, W.q_phidot, W.q_thetadot])
        R = W.r_tau * np.eye(nu)
        self.Q, self.R = Q, R
        self.P = self._terminal(F, Q, R, dt)

        # parameters: x0 (8), reference (3), theta target, tau target (nu), tau previous (nu)
        p_x0 = ca.SX.sym("x0", NX)
        p_ref = ca.SX.sym("ref", 3)
        p_th = ca.SX.sym("th_t")
        p_tt = ca.SX.sym("tau_t", nu)
        p_tp = ca.SX.sym("tau_prev", nu)
        par = ca.vertcat(p_x0, p_ref, p_th, p_tt, p_tp)

        def err(x):
            if task == "body_velocity":
                return ca.vertcat(x[3] - p_th, x[4] - p_ref[0], x[5] - p_ref[1], x[6] - p_ref[2], x[7])
            c, s = ca.cos(x[2]), ca.sin(x[2])
            if task == "inertial_velocity":
                vxr = c * p_ref[0] + s * p_ref[1]
                vyr = -s * p_ref[0] + c * p_ref[1]
                return ca.vertcat(x[3] - p_th, x[4] - vxr, x[5] - vyr, x[6] - p_ref[2], x[7])
            ex, ey = x[0] - p_ref[0], x[1] - p_ref[1]
            return ca.vertcat(c * ex + s * ey, -s * ex + c * ey, x[2] - p_ref[2], x[3], x[4], x[5], x[6], x[7])

        m = cfg.bound_margin
        bars = (m * cfg.theta_p, m * cfg.v_x_dot, m * cfg.phi_ddot)
        tau_bar = float(params.tau_max if cfg.tau is None else cfg.tau)
        self.tau_bar = tau_bar
        Qd, Rd, Pd = ca.DM(Q), ca.DM(R), ca.DM(self.P)
        w, lbw, ubw, g, lbg, ubg = [], [], [], [], [], []
        J = 0
        self.ix, self.iu, self.isl = [], [], []
        n = 0
        xk = ca.SX.sym("X0", NX)
        w.append(xk)
        lbw += [-np.inf] * NX
        ubw += [np.inf] * NX
        self.ix.append(range(n, n + NX))
        n += NX
        u_prev = p_tp
        stagewise = cfg.solver.name == "fatrop"
        forced = accel_mode_of(task, cfg.accel_mode) == "forced"
        self.accel_mode = "forced" if forced else "total"
        for k in range(N):
            uk = ca.SX.sym(f"U{k}", nu)
            sk = ca.SX.sym(f"S{k}", NS)
            w += [uk, sk]
            lbw += [-tau_bar] * nu
            ubw += [tau_bar] * nu
            self.iu.append(range(n, n + nu))
            n += nu
            lbw += [0.0] * NS
            ubw += [np.inf if name in cfg.soft else 0.0 for name in SOFT_NAMES]
            self.isl.append(range(n, n + NS))
            n += NS
            e = err(xk)
            du = uk - p_tt
            J += dt * (ca.bilin(Qd, e, e) + ca.bilin(Rd, du, du))
            if W.r_dtau > 0:
                J += dt * W.r_dtau * ca.sumsqr(uk - u_prev)
            J += cfg.slack_l1 * ca.sum1(sk) + cfg.slack_l2 * ca.sumsqr(sk)
            xn = F(xk, uk)
            xk1 = ca.SX.sym(f"X{k + 1}", NX)
            w.append(xk1)
            lbw += [-np.inf] * NX
            ubw += [np.inf] * NX
            self.ix.append(range(n, n + NX))
            n += NX
            g.append(xk1 - xn)  # the gap (x_{k+1} = F(x_k, u_k)) in the form fatrop detects
            lbg += [0.0] * NX
            ubg += [0.0] * NX
            # fatrop: path rows of stage k in (x_k, u_k) only (x_{k+1} enters as F(x_k, u_k),
            # equal on a feasible point) so that it detects the stage structure; otherwise
            # x_{k+1} itself (cheaper derivatives)
            xe = xn if stagewise else xk1
            a0 = f(xk, uk)  # start of the interval: the new torque at the old state
            a1 = f(xe, uk)  # end of the interval under the held torque
            # forced mode (eq 94): v_x_dot - v_y phi_dot; the finite difference as the env
            # computes it, minus the mean of v_y phi_dot at the two ends
            q0 = a0[4] - xk[5] * xk[6] if forced else a0[4]
            q1 = a1[4] - xe[5] * xe[6] if forced else a1[4]
            qm = (xe[4] - xk[4]) / dt
            if forced:
                qm = qm - 0.5 * (xk[5] * xk[6] + xe[5] * xe[6])
            rows = [
                (xe[3], sk[0], bars[0]),
                (q0, sk[1], bars[1]),
                (q1, sk[1], bars[1]),
                (qm, sk[1], bars[1]),
                (a0[6], sk[2], bars[2]),
                (a1[6], sk[2], bars[2]),
                ((xe[6] - xk[6]) / dt, sk[2], bars[2]),
            ]
            for q, s_, bar in rows:
                g += [q - s_, q + s_]
                lbg += [-np.inf, -bar]
                ubg += [bar, np.inf]
            xk = xk1
            u_prev = uk
        if cfg.terminal == "dare":
            eN = err(xk)
            J += ca.bilin(Pd, eN, eN)
        self.nw = n
        self.ng = len(lbg)
        self.lbw0, self.ubw0 = np.array(lbw), np.array(ubw)
        self.lbg, self.ubg = np.array(lbg), np.array(ubg)
        nlp = {"x": ca.vertcat(*w), "f": J, "g": ca.vertcat(*g), "p": par}
        self._lbg, self._ubg = self.lbg, self.ubg
        self.solver = self._make_solver(nlp, cfg.solver, task, warm=True)
        self.solver_cold = self._make_solver(nlp, cfg.solver, task, warm=False) if cfg.solver.name == "ipopt" else self.solver
        self.block = NX + nu + NS  # one stage of the decision vector
        self.gblock = NX + NG_PATH

    def _terminal(self, F, Q, R, dt):
        """DARE solution of the discrete model linearised upright at rest, stage weights * dt."""
        import scipy.linalg

        ca = self.ca
        xs = ca.SX.sym("x", NX)
        us = ca.SX.sym("u", self.nu)
        jac = ca.Function("upright_jacobians", [xs, us], [ca.jacobian(F(xs, us), xs), ca.jacobian(F(xs, us), us)])
        Ad, Bd = (np.asarray(a) for a in jac(np.zeros(NX), np.zeros(self.nu)))
        if self.velocity:
            ix = np.array(_VEL_IDX)
            Ad, Bd = Ad[np.ix_(ix, ix)], Bd[ix, :]
        self.Ad, self.Bd = Ad, Bd
        return scipy.linalg.solve_discrete_are(Ad, Bd, dt * Q, dt * R)

    def _make_solver(self, nlp, sc: SolverConfig, task: str, warm: bool = True):
        """``warm``: the solver for warm-started steps; otherwise IPOPT's default barrier
        settings, used after a reset and as the retry of a failed warm solve (the warm settings
        below fail from a cold start, e.g. from rest with reference (1, 0, 0))."""
        ca = self.ca
        if sc.name == "ipopt" and not warm:
            opts = {"print_time": False, "ipopt.print_level": 0, "ipopt.sb": "yes",
                    "ipopt.max_iter": sc.max_iter, "ipopt.tol": sc.tol}
        elif sc.name == "ipopt":
            opts = {"print_time": False, "ipopt.print_level": 0, "ipopt.sb": "yes",
                    "ipopt.max_iter": sc.max_iter, "ipopt.tol": sc.tol,
                    # warm start from the shifted primal-dual solution: with the default pushes
                    # and the monotone barrier update IPOPT moves the warm start back into the
                    # interior and needs ~11 iterations a step instead of ~2 (measured, Fig 5
                    # transient; docs/baselines.md)
                    "ipopt.mu_strategy": "adaptive",
                    "ipopt.warm_start_init_point": "yes", "ipopt.mu_init": 1e-5,
                    "ipopt.warm_start_bound_push": 1e-9, "ipopt.warm_start_mult_bound_push": 1e-9,
                    "ipopt.warm_start_slack_bound_push": 1e-9}
        elif sc.name == "sqpmethod":
            opts = {"qpsol": sc.qpsol, "max_iter": sc.max_iter, "print_header": False,
                    "print_iteration": False, "print_time": False, "print_status": False,
                    "error_on_fail": False, "tol_du": sc.tol, "tol_pr": sc.tol,
                    "qpsol_options": {"print_iter": False, "print_header": False, "print_info": False,
                                      "error_on_fail": False}}
            if sc.qpsol != "qrqp":
                opts["qpsol_options"] = {"error_on_fail": False}
        else:  # fatrop
            eq = np.isfinite(self._lbg) & (self._lbg == self._ubg)
            opts = {"print_time": False, "structure_detection": "auto", "fatrop.print_level": 0,
                    "fatrop.max_iter": sc.max_iter, "fatrop.tol": sc.tol, "equality": [bool(e) for e in eq]}
        opts.update(sc.options)
        opts.update(sc.task_options.get(task, {}))
        return ca.nlpsol("mpc", sc.name, nlp, opts)


#: compiled OCPs by (params, task, config): a process scoring many scenarios (the evaluation
#: harness builds one controller per scenario) builds each NLP and its solvers once (~2 s each)
_OCP_CACHE: dict = {}
_OCP_CACHE_SIZE = 8


def _ocp(params: CMDParams, task: str, cfg: MPCConfig) -> _OCP:
    """The :class:`_OCP` of ``(params, task, cfg)``, built once per process. It is immutable
    after construction (plans, warm starts and counts live in the controller), so controllers
    share it, as their deep copies already do."""
    key = (repr(params), task, repr(cfg))
    o = _OCP_CACHE.get(key)
    if o is None:
        o = _OCP(params, task, cfg)
        if len(_OCP_CACHE) >= _OCP_CACHE_SIZE:
            _OCP_CACHE.pop(next(iter(_OCP_CACHE)))
        _OCP_CACHE[key] = o
    return o


class MPCController:
    """Constrained NMPC: ``control(state, reference, t) -> tau`` (see the module docstring).

    Args:
        params: the model parameters (the MPC's internal model and the plant's nominal model).
        task: one of :data:`TASKS`.
        config: an :class:`MPCConfig` (default: ``configs/baselines/mpc.yaml``).
        reference: the task's reference triple (balance: ignored, the start pose ``(0, 0, 0)``).
        spec: optional ``ConstraintSpec`` whose bounds replace the config's.

    Attributes: ``dt`` (control period [s]), ``params``, ``task``, ``config``, ``reference``,
    ``diagnostics`` (counts, see :meth:`reset`), ``last`` (the last step: ``solve_s``,
    ``iterations``, ``status``, ``max_slack``, ``fallback``), ``plan`` (``(X (N+1, 8),
    U (N, n_w))`` of the last accepted solution).
    """

    def __init__(self, params: CMDParams, task: str = "body_velocity", config: MPCConfig | None = None,
                 reference=(0.0, 0.0, 0.0), spec=None):
        if task not in TASKS:
            raise ParameterError("task", task, f"one of {TASKS}", _closest(task, TASKS))
        cfg = config if config is not None else load_config()
        if spec is not None:
            cfg = cfg.with_spec(spec)
        self.params = params
        self.task = task
        self.config = cfg
        self.dt = cfg.dt
        self.n_w = params.n_w
        self._ocp = _ocp(params, task, cfg)
        self.tau_bar = self._ocp.tau_bar
        self.reference = None
        self.set_reference(reference)
        self.reset()

    # -------------------------------------------------------------- reference and targets
    def set_reference(self, reference):
        try:
            r = np.asarray(reference, dtype=float).reshape(-1)
        except (TypeError, ValueError):
            r = np.array([np.nan])
        if r.shape != (3,) or not np.all(np.isfinite(r)):
            raise StateShapeError(f"reference must be 3 finite numbers for task {self.task}; got {reference!r}")
        if self.task == "balance":
            r = np.zeros(3)
        self.reference = tuple(float(a) for a in r)
        self._theta_t, self._tau_t = self._targets(self.reference)

    def _targets(self, ref):
        """Lean and torque targets: the nonlinear steady state (body velocity), else zero."""
        nu = self.n_w
        if self.task != "body_velocity":
            return 0.0, np.zeros(nu)
        from cmd_env.analysis.steady_state import theta_ss
        from cmd_env.pfl import pfl_u

        bound = self.config.bound_margin * self.config.theta_p
        try:
            th = theta_ss(0.0, *ref, self.params, bound=bound)
        except InfeasibleError as e:  # reference beyond the lean bound: aim at the bound
            th = float(getattr(e, "saturated_theta", math.copysign(bound, -ref[0] * ref[2] or 1.0)))
            self.infeasible_reference = True
        u = pfl_u(np.array([0.0, 0.0, 0.0, th]), np.array([ref[0], ref[1], ref[2], 0.0]), np.zeros(3), self.params)
        tau = self.params.Lambda_pinv @ np.asarray(u, dtype=float)
        return float(th), np.clip(tau, -self.tau_bar, self.tau_bar)

    # --------------------------------------------------------------------------- episode
    def reset(self, state=None):
        """Forget the plan and the warm start; zero the diagnostics counts."""
        self._w = None
        self._lam_x = None
        self._lam_g = None
        self._plan_U = None
        self._plan_i = 0
        self._tau_prev = np.array(self._tau_t, dtype=float)
        self.plan = None
        self.infeasible_reference = False
        self.diagnostics = {"steps": 0, "fallbacks": 0, "cold_retries": 0, "solver_not_converged": 0, "slack_steps": 0,
                            "max_slack_theta_p": 0.0, "max_slack_v_x_dot": 0.0, "max_slack_phi_ddot": 0.0,
                            "iterations": 0}
        self.last = {}

    def _state(self, state):
        try:
            x = np.asarray(state, dtype=float).reshape(-1)
        except (TypeError, ValueError):
            raise StateShapeError(f"state must be 8 finite numbers [p (4), v (4)]; got {state!r}") from None
        if x.shape != (NX,) or not np.all(np.isfinite(x)):
            raise StateShapeError(f"state must be 8 finite numbers [p (4), v (4)]; got {state!r}")
        return x

    def _initial_guess(self, x):
        o = self._ocp
        w0 = np.zeros(o.nw)
        if self._w is None:
            for r in o.ix:
                w0[r.start:r.stop] = x
            for r in o.iu:
                w0[r.start:r.stop] = self._tau_t
            return w0, np.zeros(o.nw), np.zeros(o.ng)
        B, N = o.block, o.N
        w = self._w
        w0[: (N - 1) * B] = w[B: N * B]
        w0[(N - 1) * B: N * B] = w[(N - 1) * B: N * B]  # repeat the last stage's input and slack
        w0[(N - 1) * B: (N - 1) * B + NX] = w[N * B:]
        w0[N * B:] = w[N * B:]
        w0[:NX] = x
        lx = np.zeros(o.nw)
        lx[: (N - 1) * B] = self._lam_x[B: N * B]
        lx[(N - 1) * B:] = self._lam_x[(N - 1) * B:]
        G = o.gblock
        lg = np.zeros(o.ng)
        lg[: (N - 1) * G] = self._lam_g[G:]
        lg[(N - 1) * G:] = self._lam_g[(N - 1) * G:]
        return w0, lx, lg

    def _solve(self, solver, w0, lbw, ubw, par, lx0, lg0):
        """One NLP solve: ``(ok, status, iterations, solution)``; never raises."""
        o = self._ocp
        try:
            sol = solver(x0=w0, lbx=lbw, ubx=ubw, lbg=o.lbg, ubg=o.ubg, p=par, lam_x0=lx0, lam_g0=lg0)
            st = solver.stats()
        except RuntimeError as e:  # a CasADi/solver error: fall back, never raise mid-episode
            return False, f"exception: {e}"[:200], 0, None
        status = str(st.get("return_status", ""))
        iters = int(st.get("iter_count", 0) or 0)
        wv = np.asarray(sol["x"]).ravel()
        gv = np.asarray(sol["g"]).ravel()
        finite = bool(np.all(np.isfinite(wv)) and np.all(np.isfinite(gv)))
        viol = float(np.max(np.concatenate([[0.0], o.lbg - gv, gv - o.ubg]))) if finite else math.inf
        ok = finite and (bool(st.get("success", False)) or viol <= self.config.solver.accept_tol)
        if ok and not st.get("success", False):
            self.diagnostics["solver_not_converged"] += 1
        return ok, status, iters, sol

    def control(self, state, reference=None, t=None):
        """Wheel torques (list of n_w floats, within the torque bound) for ``state`` (8) and
        ``reference`` (the task's triple; None keeps the current one). ``t`` is informational."""
        x = self._state(state)
        if reference is not None and self.task != "balance":
            ref = tuple(float(a) for a in np.asarray(reference, dtype=float).reshape(-1))
            if ref != self.reference:
                self.set_reference(ref)
        o = self._ocp
        w0, lx0, lg0 = self._initial_guess(x)
        lbw, ubw = o.lbw0.copy(), o.ubw0.copy()
        lbw[:NX] = x
        ubw[:NX] = x
        par = np.concatenate([x, self.reference, [self._theta_t], self._tau_t, self._tau_prev])
        t0 = time.perf_counter()
        d = self.diagnostics
        d["steps"] += 1
        solvers = [o.solver] if self._w is not None else []
        solvers.append(o.solver_cold)
        for attempt, solver in enumerate(solvers):
            ok, status, iters, sol = self._solve(solver, w0, lbw, ubw, par, lx0, lg0)
            d["iterations"] += iters
            if ok:
                break
            if attempt + 1 < len(solvers):
                d["cold_retries"] += 1
        solve_s = time.perf_counter() - t0
        if ok:
            wv = np.asarray(sol["x"]).ravel()
            self._w = wv
            self._lam_x = np.asarray(sol["lam_x"]).ravel()
            self._lam_g = np.asarray(sol["lam_g"]).ravel()
            U = np.array([wv[r.start:r.stop] for r in o.iu])
            X = np.array([wv[r.start:r.stop] for r in o.ix])
            S = np.array([wv[r.start:r.stop] for r in o.isl])
            self.plan = (X, U)
            self._plan_U = U
            self._plan_i = 0
            tau = np.clip(U[0], -self.tau_bar, self.tau_bar)
            smax = np.maximum(S.max(axis=0), 0.0)  # IPOPT keeps bounds within ~1e-8
            if smax.max() > 1e-6:
                d["slack_steps"] += 1
            for j, name in enumerate(SOFT_NAMES):
                d[f"max_slack_{name}"] = max(d[f"max_slack_{name}"], float(smax[j]))
            max_slack = float(smax.max())
        else:
            d["fallbacks"] += 1
            if self._plan_U is not None:
                self._plan_i = min(self._plan_i + 1, len(self._plan_U) - 1)
                tau = np.clip(self._plan_U[self._plan_i], -self.tau_bar, self.tau_bar)
            else:
                tau = np.clip(self._tau_t, -self.tau_bar, self.tau_bar)
            max_slack = math.nan
            # drop the warm start only if the solver produced garbage; keep the shifted plan
        self._tau_prev = np.asarray(tau, dtype=float)
        self.last = {"solve_s": solve_s, "iterations": iters, "status": status, "max_slack": max_slack,
                     "fallback": not ok, "theta_pr": self._theta_t}
        return [float(a) for a in tau]

    def __call__(self, state, reference=None, t=None):
        return self.control(state, reference, t)

    def __deepcopy__(self, memo):
        """Copies share the (immutable) compiled OCP; plans, warm starts and counts are per copy."""
        new = copy.copy(self)
        new.diagnostics = dict(self.diagnostics)
        new.last = dict(self.last)
        return new


def mpc_policy(params: CMDParams, task: str = "body_velocity", config: MPCConfig | None = None,
               reference=None, spec=None, obs_layout="state", action: str = "torque"):
    """The MPC behind the :class:`baselines.policy.Policy` protocol (``ControllerPolicy``)."""
    from baselines.policy import ControllerPolicy

    c = MPCController(params, task, config, (0.0, 0.0, 0.0) if reference is None else reference, spec)
    return ControllerPolicy(c, reference=reference, obs_layout=obs_layout, action=action)


# ---------------------------------------------------------------------- closed-loop checks
def closed_loop(controller, params: CMDParams, reference, t_end: float, task: str, plant_dt: float = 0.001,
                x0=None, fall_threshold: float = 1.2, accel_mode: str = "auto"):
    """Run any ``control(state, reference, t) -> tau`` controller on the analytic model.

    The torque is held over the controller's period ``controller.dt``; the plant is
    :func:`cmd_env.model.rk4_step` at ``plant_dt`` (one step per ``plant_dt``). After every
    plant step the constraint quantities are evaluated from the state derivative
    (:func:`cmd_env.model.rhs`) under the held torque -- and at the start of each period
    under the new torque -- so the maxima cover every point the spec could measure. The
    same code scores every controller. Returns a dict of metrics (SI):

    ``max |theta_p|``, ``max |v_x_dot|`` (``accel_mode`` forced, the default on the inertial-
    velocity and position tasks as in the envs: ``|v_x_dot - v_y phi_dot|``), ``max |phi_ddot|``,
    ``max |tau|``, ``fell``,
    ``t_fell`` and per task the RMS tracking errors over the run at the control period
    (body velocity: ``rms v_x``, ``rms v_y``, ``rms phi_dot``; inertial velocity:
    ``rms inertial speed`` = sqrt(mean((x_dot - x_dot_r)^2 + (y_dot - y_dot_r)^2)),
    ``rms phi_dot``; position/balance: ``rms position``, ``rms heading``, ``final position
    error``, ``final heading error``), ``time`` arrays under ``"trace"``.
    """
    from cmd_env.model import rhs, rk4_step

    dt = float(controller.dt)
    sub = int(round(dt / plant_dt))
    if sub < 1 or abs(sub * plant_dt - dt) > 1e-9:
        raise ParameterError("plant_dt", plant_dt, f"a divisor of the control period {dt} s")
    n = int(round(t_end / dt))
    x = np.zeros(8) if x0 is None else np.asarray(x0, dtype=float).copy()
    p, v = x[:4].copy(), x[4:].copy()
    controller.reset(x)
    ref = tuple(float(a) for a in reference)
    forced = accel_mode_of(task, accel_mode) == "forced"

    def ax(v, vd):
        return abs(vd[0] - v[1] * v[2]) if forced else abs(vd[0])

    mx = {"theta_p": abs(p[3]), "v_x_dot": 0.0, "phi_ddot": 0.0, "tau": 0.0}
    E = []  # tracking samples at the control period
    fell, t_fell = False, math.nan
    for i in range(n):
        t = i * dt
        tau = np.asarray(controller.control(np.concatenate([p, v]), ref, t), dtype=float)
        mx["tau"] = max(mx["tau"], float(np.max(np.abs(tau))))
        _, vd = rhs(p, v, tau, params)
        mx["v_x_dot"] = max(mx["v_x_dot"], ax(v, vd))
        mx["phi_ddot"] = max(mx["phi_ddot"], abs(vd[2]))
        for _ in range(sub):
            p, v = rk4_step(p, v, tau, params, plant_dt)
            _, vd = rhs(p, v, tau, params)
            mx["theta_p"] = max(mx["theta_p"], abs(p[3]))
            mx["v_x_dot"] = max(mx["v_x_dot"], ax(v, vd))
            mx["phi_ddot"] = max(mx["phi_ddot"], abs(vd[2]))
        E.append(np.concatenate([p, v]))
        if not (np.all(np.isfinite(p)) and np.all(np.isfinite(v))) or abs(p[3]) > fall_threshold:
            fell, t_fell = True, (i + 1) * dt
            break
    X = np.array(E)
    out = {f"max |{k}|": float(val) for k, val in mx.items()}
    out["accel_mode"] = "forced" if forced else "total"
    out.update(fell=fell, t_fell=t_fell)
    r = np.asarray(ref)
    if task == "body_velocity":
        for j, name in ((4, "v_x"), (5, "v_y"), (6, "phi_dot")):
            out[f"rms {name}"] = float(np.sqrt(np.mean((X[:, j] - r[j - 4]) ** 2)))
    elif task == "inertial_velocity":
        c, s = np.cos(X[:, 2]), np.sin(X[:, 2])
        xd, yd = c * X[:, 4] - s * X[:, 5], s * X[:, 4] + c * X[:, 5]
        out["rms inertial speed"] = float(np.sqrt(np.mean((xd - r[0]) ** 2 + (yd - r[1]) ** 2)))
        out["rms phi_dot"] = float(np.sqrt(np.mean((X[:, 6] - r[2]) ** 2)))
    else:
        e = np.hypot(X[:, 0] - r[0], X[:, 1] - r[1])
        out["rms position"] = float(np.sqrt(np.mean(e ** 2)))
        out["rms heading"] = float(np.sqrt(np.mean((X[:, 2] - r[2]) ** 2)))
        out["final position error"] = float(e[-1])
        out["final heading error"] = float(X[-1, 2] - r[2])
    out["trace"] = X
    out["diagnostics"] = dict(getattr(controller, "diagnostics", {}))
    return out


SCENARIO_TASKS = {"fig5": "body_velocity", "fig6": "body_velocity", "fig7": "inertial_velocity",
                  "fig8": "inertial_velocity", "fig11": "position", "fig12": "position"}


def compare(name: str, t_end: float | None = None, config: MPCConfig | None = None, progress=None) -> dict:
    """MPC, backstepping and (body-velocity scenarios) LQR on a paper-figure scenario of
    ``configs/baselines/figures.yaml``, scored by the same :func:`closed_loop` code.

    Backstepping runs with the figure's gains (its own bounds, from the caption); the MPC with
    ``config`` (default: the YAML, i.e. the envs' ConstraintSpec defaults); LQR with its YAML.
    Returns ``{"mpc": metrics, "backstepping": metrics, "lqr": metrics or None, "bounds": ...}``.
    """
    from baselines.config import load_gains
    from baselines.lqr import LQRController
    from baselines.scenarios import build

    if name not in SCENARIO_TASKS:
        raise ParameterError("scenario", name, f"one of {sorted(SCENARIO_TASKS)}", _closest(name, SCENARIO_TASKS))
    params = CMDParams.paper()
    task = SCENARIO_TASKS[name]
    bs, sc = build(name, params)
    ref = tuple(float(a) for a in sc["reference"])
    T = float(sc["t_end"] if t_end is None else t_end)
    cfg = config if config is not None else load_config()
    out = {"scenario": name, "task": task, "reference": ref, "t_end": T,
           "bounds": {"theta_p": cfg.theta_p, "v_x_dot": cfg.v_x_dot, "phi_ddot": cfg.phi_ddot,
                      "tau": float(params.tau_max if cfg.tau is None else cfg.tau)}}
    runs = [("mpc", lambda: MPCController(params, task, cfg, ref)), ("backstepping", lambda: bs)]
    if task == "body_velocity":
        runs.append(("lqr", lambda: LQRController(params, load_gains("lqr"), ref)))
    else:
        out["lqr"] = None  # the LQR baseline tracks body velocities only
    for key, make in runs:
        if progress:
            progress(f"{name}: {key} ({T:g} s)")
        out[key] = closed_loop(make(), params, ref, T, task)
        out[key].pop("trace")
    return out


def _main(argv=None) -> int:
    """``python -m baselines.mpc --compare fig5 fig7 fig11 [--t-end S]``: the comparison table."""
    import argparse
    import sys

    ap = argparse.ArgumentParser(prog="python -m baselines.mpc", description=compare.__doc__.split("\n")[0])
    ap.add_argument("--compare", nargs="+", default=["fig5", "fig7", "fig11"], metavar="SCENARIO")
    ap.add_argument("--t-end", type=float, default=None, help="simulated seconds (default: the scenario's)")
    a = ap.parse_args(argv)
    try:
        for name in a.compare:
            r = compare(name, a.t_end, progress=lambda m: print(m, file=sys.stderr, flush=True))
            print(f"\n{name} ({r['task']}, reference {r['reference']}, {r['t_end']:g} s); bounds {r['bounds']}")
            keys = [k for k in r["mpc"] if k not in ("diagnostics", "t_fell", "accel_mode")]
            print(f"acceleration bound on {'v_x_dot - v_y phi_dot' if r['mpc']['accel_mode'] == 'forced' else 'v_x_dot'}")
            print("| metric | " + " | ".join(c for c in ("mpc", "backstepping", "lqr") if r.get(c)) + " |")
            print("|---" * (1 + sum(1 for c in ("mpc", "backstepping", "lqr") if r.get(c))) + "|")
            for k in keys:
                vals = [r[c][k] for c in ("mpc", "backstepping", "lqr") if r.get(c)]
                print(f"| {k} | " + " | ".join(f"{v:.4g}" if isinstance(v, float) else str(v) for v in vals) + " |")
            print("mpc diagnostics:", r["mpc"]["diagnostics"])
    except ParameterError as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    return 0


__all__ = ["MPCConfig", "MPCController", "SolverConfig", "TASKS", "TaskWeights", "closed_loop", "compare", "load_config",
           "mpc_policy"]


if __name__ == "__main__":
    raise SystemExit(_main())
