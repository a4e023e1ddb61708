"""The paper's backstepping controllers (section V) on the partially feedback-linearised CMD.

Three controllers, each with the inner PFL pitch loop (eq 76)
``w_3 = -K_thdp theta_p_dot - K_thp (theta_p - theta_pr)`` and the chain
``w -> u (eq 54, cmd_env.pfl) -> tau (Lambda^+ u or the QP of eq 29)``:

* :class:`BodyVelocityController` -- eqs (81)-(87), reference ``(v_xr, v_yr, phi_dot_r)``;
* :class:`InertialVelocityController` -- eqs (94)-(98), reference ``(x_dot_r, y_dot_r, phi_dot_r)``;
* :class:`PositionController` -- eqs (99)-(103), reference ``(x_r, y_r, phi_r)``, generating
  the inertial-velocity controller's reference.

Internal states (``theta_pr, w_1, w_2`` and, for the position controller, the velocity
references) are integrated with explicit Euler at the control period ``dt``.

Differences from the printed equations (all derived from the paper's own Lyapunov functions;
docs/baselines.md gives the derivation):

1. The first term of (82)/(96) is ``-d/dt[f^-1_vy,ss] (theta_bar^2 - theta_pr^2) / D`` (the
   time derivative of the steady-state lean, a feed-forward; the dot is lost in the printed
   text, whose first term is otherwise dimensionally inconsistent). It is computed exactly by
   the implicit-function theorem, ``-(grad_q F . q_dot) / F_theta`` with
   ``q_dot = (w_1, v_y_dot, w_2)`` (complex-step directional derivative through the model).
2. With ``D = f^-1 theta_pr - theta_bar^2 < 0`` the printed second and third terms of (82)
   and (96) make ``V_dot`` *positive*: both carry the opposite sign here, so that ``K_r > 0``
   and ``K_v > 0`` stabilise (``V_dot = -K_r (theta_pr - theta*)^2 D^2 / S^2 - ...``). The
   author's published ``K_r = -60`` (body) and ``-150`` (inertial) are the same law in the
   printed sign: ours is ``K_r = -K_r,author``.
3. (97) as printed is garbled; from (95): with ``q = w_1 - phi_dot v_y``,
   ``w_1_dot = phi_dot f_ss(theta_pr) + v_y w_2 + (-K_w1 q + K_v (v_xr - v_x)(v_bar^2 - q^2)^2) / v_bar^2``.
4. The L'Hopital limit (86): ``(f(theta_pr) - f(theta*)) / (theta_pr - theta*)`` is a divided
   difference; for ``|theta_pr - theta*| < 1e-6`` rad it is replaced by ``f'(theta*)`` (its
   limit; the Newton solve returns it), so no division by zero occurs.
5. ``theta* = f^-1_vy,ss`` is bounded to ``theta_ss_frac * theta_bar_p`` (paper: "addressed by
   bounding the solution"): when no root exists within that bound (transients with large
   ``v_x phi_dot``) it saturates at the bound on the side of the root and ``d theta*/dt = 0``;
   the number of saturated steps is reported in ``diagnostics``. A *reference* whose steady
   state lies outside the bound raises :class:`cmd_env.errors.InfeasibleError` at ``reset``.
6. The barrier laws are stiff near ``w = 0`` for large bounds (``K (w_bar^2 - w^2)^2`` grows
   with ``w_bar^4``): ``w_1``, ``w_2`` and the velocity references are integrated with explicit
   Euler substeps over the control period (plant state held; ``h L <= 0.5`` with ``L`` a bound
   on the right-hand side's Lipschitz constant), ``theta_pr`` with one Euler step. A step that
   would still cross a barrier is projected back to ``(1 - 1e-9)`` of the bound and counted in
   ``diagnostics["barrier_projections"]`` (0 in all the paper scenarios, tested).
"""

from __future__ import annotations

import math

import numpy as np

from baselines.config import BodyVelocityGains, InertialVelocityGains, PositionGains
from cmd_env.allocation import allocate_qp
from cmd_env.analysis.steady_state import newton_theta_ss
from cmd_env.errors import InfeasibleError, ParameterError, StateShapeError
from cmd_env.model.params import CMDParams
from cmd_env.pfl.scalar import scalar_pfl

_H = 1e-30
_LHOPITAL_EPS = 1e-6
_PROJ = 1.0 - 1e-9


def _state8(state):
    """(p, v) from an 8-vector ``[x, y, phi, theta_p, v_x, v_y, phi_dot, theta_p_dot]``."""
    if type(state) is list and len(state) == 8 and all(type(a) is float for a in state):
        s = state
    elif isinstance(state, tuple) and len(state) == 2:
        p, v = state
        s = [float(a) for a in p] + [float(a) for a in v]
    elif isinstance(state, np.ndarray) and state.shape == (8,):
        s = state.tolist()
    else:
        s = [float(a) for a in np.asarray(state, dtype=float).reshape(-1)]
    if len(s) != 8:
        raise StateShapeError(f"state must have 8 entries [p (4), v (4)]; got {len(s)}")
    if not math.isfinite(sum(s)):
        raise StateShapeError(f"state contains NaN or inf: {s}")
    return s


def _ref3(reference, name="reference"):
    if type(reference) in (tuple, list) and len(reference) == 3:
        try:
            r = [float(a) for a in reference]
        except (TypeError, ValueError):
            raise StateShapeError(f"{name} must be 3 finite numbers; got {reference!r}") from None
    else:
        r = [float(a) for a in np.asarray(reference, dtype=float).reshape(-1)]
    if len(r) != 3 or not all(math.isfinite(a) for a in r):
        raise StateShapeError(f"{name} must be 3 finite numbers; got {reference!r}")
    return r


def _barrier_check(name, value, bar):
    if not abs(value) < bar:
        raise InfeasibleError(
            f"initial {name} = {value:.6g} violates its barrier |{name}| < {bar:.6g}: the barrier "
            "controllers cannot recover from a constraint violation (paper section V-A); start "
            "inside the constraint set or relax the bound"
        )


def _project(x, bar, diag):
    if abs(x) >= bar:
        diag["barrier_projections"] += 1
        return math.copysign(_PROJ * bar, x)
    return x


def _barrier_ode(x, bar, K, drive, ff, dt, diag):
    """Integrate ``x_dot = ff - K x + drive (bar^2 - x^2)^2`` over ``dt`` (state held).

    Explicit Euler with enough substeps for stability: the Lipschitz constant of the right-hand
    side on ``|x| < bar`` is below ``K + 1.54 |drive| bar^3``; substeps keep ``h L <= 0.5``.
    """
    b2 = bar * bar
    L = K + 1.54 * abs(drive) * b2 * bar
    n = int(dt * L / 0.5) + 1
    if n > 1000:
        n = 1000
    h = dt / n
    for _ in range(n):
        W = b2 - x * x
        x = x + h * (ff - K * x + drive * W * W)
        if not abs(x) < bar:
            diag["barrier_projections"] += 1
            x = math.copysign(_PROJ * bar, x)
    return x


class _PFLController:
    """Shared pieces: the inner loop (76), the PFL, allocation, theta* solve, diagnostics."""

    reference_names: tuple = ()
    #: Newton stops when a step is below this [rad]; by quadratic convergence the returned
    #: theta* is then within ~|f''/(2 f')| * xtol^2 ~ 1e-12 rad of the root. Warm-started at
    #: 1 kHz this is one iteration in steady tracking, two in fast transients.
    newton_xtol: float = 1e-6

    def __init__(self, params: CMDParams, gains, reference=None):
        self.params = params
        self.gains = gains
        self.sp = scalar_pfl(params)
        self.dt = float(gains.dt)
        self.n_w = params.n_w
        self.reference = None if reference is None else _ref3(reference)
        self.diagnostics = {}
        self.last = {}
        self.t = 0.0
        self._theta_star = 0.0
        self._initialised = False

    # --------------------------------------------------------------- building blocks
    def _theta_star_solve(self, target, vx, vy, dphi):
        """Bounded theta* = f^-1_vy,ss(target); returns (theta*, F_theta, saturated)."""
        g = self.gains
        bound = g.theta_ss_frac * g.theta_bar_p
        sp = self.sp
        try:
            th, dF, it = newton_theta_ss(target, vx, vy, dphi, sp, bound, self._theta_star,
                                         xtol=self.newton_xtol)
        except InfeasibleError as e:
            th = float(e.saturated_theta)
            dF = sp.f_vy(complex(th, _H), vx, vy, dphi, 0.0).imag / _H
            self.diagnostics["theta_star_saturated"] += 1
            self.diagnostics["newton_iterations"] += 1
            self._theta_star = th
            return th, dF, True
        self.diagnostics["newton_iterations"] += it
        self.diagnostics["newton_max_iterations"] = max(self.diagnostics["newton_max_iterations"], it)
        self._theta_star = th
        return th, dF, False

    def _ratio(self, f_r, f_star, th_r, th_star, dF_star):
        """(f(theta_pr) - f(theta*)) / (theta_pr - theta*), its limit f'(theta*) when close (86)."""
        d = th_r - th_star
        if abs(d) < _LHOPITAL_EPS:
            return dF_star
        return (f_r - f_star) / d

    def _torque(self, th, vx, vy, dphi, dth, w1, w2, w3):
        u, a = self.sp.u(th, vx, vy, dphi, dth, w1, w2, w3)
        if self.gains.tau_bar is None:
            tau = self.sp.tau(u)
        else:
            tau = list(allocate_qp(np.array(u, dtype=float), self.params, self.gains.tau_bar))
        return u, a, tau

    def _inner(self, th, dth, th_r):
        g = self.gains
        return -g.K_thdp * dth - g.K_thp * (th - th_r)

    def _reset_diag(self):
        self.diagnostics = dict(
            steps=0,
            newton_iterations=0,
            newton_max_iterations=0,
            theta_star_saturated=0,
            barrier_projections=0,
        )

    # --------------------------------------------------------------- public API
    def set_reference(self, reference):
        self.reference = _ref3(reference)
        self._check_reference(self.reference)

    def _check_reference(self, ref):  # pragma: no cover - overridden
        pass

    def control(self, state, reference=None, t=None):
        """Wheel torques (list of n_w floats) at ``state`` for ``reference``; advances the
        internal states by ``dt``. ``t`` is informational (the controller is time-invariant)."""
        s = _state8(state)
        if reference is not None:
            ref = _ref3(reference)
            if ref != self.reference:
                self.reference = ref
                self._check_reference(ref)
        if self.reference is None:
            raise ParameterError("reference", None, f"3 numbers {self.reference_names}")
        if not self._initialised:
            self.reset(s)
        tau = self._step(s, self.reference)
        self.diagnostics["steps"] += 1
        self.t = (t if t is not None else self.t) + self.dt
        return tau

    def __call__(self, state, reference=None, t=None):
        return self.control(state, reference, t)


class BodyVelocityController(_PFLController):
    """Backstepping control of body velocities ``(v_x, v_y, phi_dot) -> (v_xr, v_yr, phi_dot_r)``.

    Laws (our signs, see the module docstring), with ``theta* = f^-1_vy,ss(0)``,
    ``S = theta_bar^2 - theta_pr^2``, ``D = theta* theta_pr - theta_bar^2``,
    ``R = f_ss(theta_pr) / (theta_pr - theta*)`` and ``k = exp(-K_slow |theta_p - theta_pr|)``::

        theta_pr_dot = k [ -theta*_dot S / D + K_r (theta_pr - theta*) D
                           - S^2 K_v R (v_yr - v_y) / D ]                          (82, 87)
        w_1_dot = -K_w1 w_1 + K_v (v_xr - v_x) (w_bar_1^2 - w_1^2)^2               (83)
        w_2_dot = -K_w2 w_2 + K_phidot (phi_dot_r - phi_dot) (w_bar_2^2 - w_2^2)^2 (84)
    """

    reference_names = ("v_xr [m/s]", "v_yr [m/s]", "phi_dot_r [rad/s]")

    def __init__(self, params: CMDParams, gains: BodyVelocityGains | None = None, reference=None):
        super().__init__(params, gains or BodyVelocityGains(), reference)
        if reference is not None:
            self._check_reference(self.reference)

    def _check_reference(self, ref):
        g = self.gains
        bound = g.theta_ss_frac * g.theta_bar_p
        try:
            th, _, _ = newton_theta_ss(0.0, ref[0], ref[1], ref[2], self.sp, bound, 0.0)
        except InfeasibleError as e:
            raise InfeasibleError(
                f"body-velocity reference (v_xr, v_yr, phi_dot_r) = {tuple(ref)} is outside the "
                f"feasible set A_ss for |theta_p| <= {bound:.4g} rad (= theta_ss_frac * theta_bar_p): "
                f"{e}"
            ) from None
        self.theta_ss_ref = th

    def reset(self, state=None, theta_pr0=None, w1_0=0.0, w2_0=0.0):
        """Reset the internal states; ``theta_pr`` starts at the measured ``theta_p`` by default.

        Raises InfeasibleError if an initial value violates its barrier.
        """
        g = self.gains
        s = _state8(state) if state is not None else [0.0] * 8
        self.theta_pr = float(s[3] if theta_pr0 is None else theta_pr0)
        self.w1, self.w2 = float(w1_0), float(w2_0)
        _barrier_check("theta_pr", self.theta_pr, g.theta_bar_p)
        _barrier_check("w_1", self.w1, g.w_bar_1)
        _barrier_check("w_2", self.w2, g.w_bar_2)
        self._theta_star = 0.0
        self._reset_diag()
        self.t = 0.0
        self._initialised = True

    def _step(self, s, ref):
        g = self.gains
        sp = self.sp
        _, _, phi, th, vx, vy, dphi, dth = s
        vxr, vyr, dphir = ref
        th_r, w1, w2 = self.theta_pr, self.w1, self.w2
        w3 = self._inner(th, dth, th_r)
        u, a, tau = self._torque(th, vx, vy, dphi, dth, w1, w2, w3)
        # steady-state lean and its time derivative (implicit function theorem)
        th_s, dF, sat = self._theta_star_solve(0.0, vx, vy, dphi)
        if sat:
            th_s_dot = 0.0
        else:
            dq = sp.f_vy(th_s, complex(vx, _H * w1), complex(vy, _H * a), complex(dphi, _H * w2), 0.0).imag / _H
            th_s_dot = -dq / dF
        f_r = sp.f_vy(th_r, vx, vy, dphi, 0.0)
        R = self._ratio(f_r, 0.0, th_r, th_s, dF)
        tb2 = g.theta_bar_p * g.theta_bar_p
        S = tb2 - th_r * th_r
        D = th_s * th_r - tb2
        k = math.exp(-g.K_slow * abs(th - th_r))
        th_r_dot = k * (-th_s_dot * S / D + g.K_r * (th_r - th_s) * D - S * S * g.K_v * R * (vyr - vy) / D)
        dt = self.dt
        diag = self.diagnostics
        self.theta_pr = _project(th_r + dt * th_r_dot, g.theta_bar_p, diag)
        # (83), (84): w_dot = -K_w w + K (ref - y) (w_bar^2 - w^2)^2, substepped (stiff)
        self.w1 = _barrier_ode(w1, g.w_bar_1, g.K_w1, g.K_v * (vxr - vx), 0.0, dt, diag)
        self.w2 = _barrier_ode(w2, g.w_bar_2, g.K_w2, g.K_phidot * (dphir - dphi), 0.0, dt, diag)
        self.last = dict(theta_pr=th_r, w1=w1, w2=w2, w3=w3, theta_star=th_s, slow=k, u=u,
                         vy_dot=a, saturated=sat)
        return tau


class InertialVelocityController(_PFLController):
    """Backstepping control of inertial velocities ``(x_dot, y_dot, phi_dot)`` (eqs 94-98).

    With ``theta* = f^-1_vy,ss(-v_x phi_dot)``, ``(v_xr, v_yr) = R(phi)^T (x_dot_r, y_dot_r)``,
    ``q = w_1 - phi_dot v_y`` and ``R = (f_ss(theta_pr) + v_x phi_dot) / (theta_pr - theta*)``::

        theta_pr_dot = -theta*_dot S / D
                       + k [ K_r (theta_pr - theta*) D - S^2 K_v R (v_yr - v_y) / D ]   (96, 87)
        w_1_dot = phi_dot f_ss(theta_pr) + v_y w_2
                  + (-K_w1 q + K_v (v_xr - v_x) (v_bar_xf^2 - q^2)^2) / v_bar_xf^2       (97)
        w_2_dot = -K_w2 w_2 + K_phidot (phi_dot_r - phi_dot) (w_bar_2^2 - w_2^2)^2      (98)
    """

    reference_names = ("x_dot_r [m/s]", "y_dot_r [m/s]", "phi_dot_r [rad/s]")

    def __init__(self, params: CMDParams, gains: InertialVelocityGains | None = None, reference=None,
                 check_reference: bool = True):
        super().__init__(params, gains or InertialVelocityGains(), reference)
        self.check_reference_enabled = check_reference
        if reference is not None:
            self._check_reference(self.reference)

    def _check_reference(self, ref):
        """The steady-state lean of the rotating body-frame reference must lie within the bound
        for every heading (Remark 4: in steady state (v_x, v_y) = R(phi)^T (x_dot_r, y_dot_r))."""
        if not self.check_reference_enabled:
            return
        g = self.gains
        bound = g.theta_ss_frac * g.theta_bar_p
        for phi in np.linspace(0.0, 2 * math.pi, 32, endpoint=False):
            c, s_ = math.cos(phi), math.sin(phi)
            vx = c * ref[0] + s_ * ref[1]
            vy = -s_ * ref[0] + c * ref[1]
            try:
                newton_theta_ss(-vx * ref[2], vx, vy, ref[2], self.sp, bound, 0.0)
            except InfeasibleError as e:
                raise InfeasibleError(
                    f"inertial-velocity reference (x_dot_r, y_dot_r, phi_dot_r) = {tuple(ref)} needs a "
                    f"steady-state lean beyond {bound:.4g} rad (= theta_ss_frac * theta_bar_p) at heading "
                    f"phi = {phi:.3f} rad: {e}"
                ) from None

    def reset(self, state=None, theta_pr0=None, w1_0=None, w2_0=0.0):
        """Reset; ``w_1`` starts at ``phi_dot v_y`` (zero forced acceleration) by default."""
        g = self.gains
        s = _state8(state) if state is not None else [0.0] * 8
        self.theta_pr = float(s[3] if theta_pr0 is None else theta_pr0)
        self.w1 = float(s[6] * s[5] if w1_0 is None else w1_0)
        self.w2 = float(w2_0)
        _barrier_check("theta_pr", self.theta_pr, g.theta_bar_p)
        _barrier_check("w_1 - phi_dot v_y", self.w1 - s[6] * s[5], g.v_bar_xf)
        _barrier_check("w_2", self.w2, g.w_bar_2)
        self._theta_star = 0.0
        self._reset_diag()
        self.t = 0.0
        self._initialised = True

    def _step(self, s, ref):
        g = self.gains
        sp = self.sp
        _, _, phi, th, vx, vy, dphi, dth = s
        xdr, ydr, dphir = ref
        c, sn = math.cos(phi), math.sin(phi)
        vxr = c * xdr + sn * ydr
        vyr = -sn * xdr + c * ydr
        th_r, w1, w2 = self.theta_pr, self.w1, self.w2
        w3 = self._inner(th, dth, th_r)
        u, a, tau = self._torque(th, vx, vy, dphi, dth, w1, w2, w3)
        target = -vx * dphi
        th_s, dF, sat = self._theta_star_solve(target, vx, vy, dphi)
        if sat:
            th_s_dot = 0.0
        else:
            # d/dt [f_ss(theta*, q) + v_x phi_dot] = 0 along q_dot = (w1, a, w2)
            dq = sp.f_vy(th_s, complex(vx, _H * w1), complex(vy, _H * a), complex(dphi, _H * w2), 0.0).imag / _H
            dq += w1 * dphi + vx * w2
            th_s_dot = -dq / dF
        f_r = sp.f_vy(th_r, vx, vy, dphi, 0.0)
        R = self._ratio(f_r, target, th_r, th_s, dF)
        tb2 = g.theta_bar_p * g.theta_bar_p
        S = tb2 - th_r * th_r
        D = th_s * th_r - tb2
        k = math.exp(-g.K_slow * abs(th - th_r))
        th_r_dot = -th_s_dot * S / D + k * (g.K_r * (th_r - th_s) * D - S * S * g.K_v * R * (vyr - vy) / D)
        q = w1 - dphi * vy
        vb2 = g.v_bar_xf * g.v_bar_xf
        dt = self.dt
        diag = self.diagnostics
        self.theta_pr = _project(th_r + dt * th_r_dot, g.theta_bar_p, diag)
        # (97) for q = w_1 - phi_dot v_y (phi_dot, v_y held over the period, so q_dot = w_1_dot):
        # q_dot = phi_dot f_ss(theta_pr) + v_y w_2 + (-K_w1 q + K_v (v_xr - v_x)(v_bar^2 - q^2)^2) / v_bar^2
        qn = _barrier_ode(q, g.v_bar_xf, g.K_w1 / vb2, g.K_v * (vxr - vx) / vb2, dphi * f_r + vy * w2, dt, diag)
        self.w1 = qn + dphi * vy
        self.w2 = _barrier_ode(w2, g.w_bar_2, g.K_w2, g.K_phidot * (dphir - dphi), 0.0, dt, diag)
        self.last = dict(theta_pr=th_r, w1=w1, w2=w2, w3=w3, theta_star=th_s, slow=k, u=u,
                         vy_dot=a, saturated=sat, q=q, vxr=vxr, vyr=vyr)
        return tau


class PositionController:
    """Backstepping position control (eqs 99-103) cascaded on :class:`InertialVelocityController`.

    Internal states: the velocity references ``(x_dot_r, y_dot_r, phi_dot_r)``::

        x_ddot_r   = e_x [-K_vr x_dot_r + (v_bar^2 - x_dot_r^2 - y_dot_r^2)^2 K_p (x_r - x)]   (100)
        y_ddot_r   = e_y [-K_vr y_dot_r + (v_bar^2 - x_dot_r^2 - y_dot_r^2)^2 K_p (y_r - y)]   (101)
        phi_ddot_r = e_p [-K_phidot_r phi_dot_r + (phidot_bar^2 - phi_dot_r^2)^2 K_phi (phi_r - phi)] (102)

    with the slow-down factors (103) ``e_x = exp(-K_slow_r |x_dot_r - x_dot|)`` etc.
    """

    reference_names = ("x_r [m]", "y_r [m]", "phi_r [rad]")

    def __init__(self, params: CMDParams, gains: PositionGains | None = None,
                 velocity_gains: InertialVelocityGains | None = None, reference=None):
        self.params = params
        self.gains = gains or PositionGains()
        self.inner = InertialVelocityController(params, velocity_gains, check_reference=False)
        self.dt = self.inner.dt
        self.n_w = params.n_w
        self.reference = None if reference is None else _ref3(reference)
        self._initialised = False
        self.last = {}
        self.t = 0.0

    @property
    def diagnostics(self):
        d = dict(self.inner.diagnostics)
        d["barrier_projections"] = d.get("barrier_projections", 0) + self._proj
        return d

    def set_reference(self, reference):
        self.reference = _ref3(reference)

    def reset(self, state=None):
        s = _state8(state) if state is not None else [0.0] * 8
        self.xdr = self.ydr = self.phidr = 0.0
        self._proj = 0
        self.inner.reset(s)
        self.t = 0.0
        self._initialised = True

    def control(self, state, reference=None, t=None):
        s = _state8(state)
        if reference is not None:
            self.reference = _ref3(reference)
        if self.reference is None:
            raise ParameterError("reference", None, f"3 numbers {self.reference_names}")
        if not self._initialised:
            self.reset(s)
        g = self.gains
        x, y, phi = s[0], s[1], s[2]
        c, sn = math.cos(phi), math.sin(phi)
        xd = c * s[4] - sn * s[5]
        yd = sn * s[4] + c * s[5]
        xdr, ydr, phidr = self.xdr, self.ydr, self.phidr
        tau = self.inner.control(s, (xdr, ydr, phidr))
        xr, yr, phir = self.reference
        ex = math.exp(-g.K_slow_r * abs(xdr - xd))
        ey = math.exp(-g.K_slow_r * abs(ydr - yd))
        ep = math.exp(-g.K_slow_r * abs(phidr - s[6]))
        dt = self.dt
        # (100)-(101): Euler with substeps (h L <= 0.5, L bounded as in _barrier_ode)
        vb2 = g.v_bar * g.v_bar
        ex_, ey_ = xr - x, yr - y
        L = g.K_vr + 1.54 * g.K_p * math.hypot(ex_, ey_) * vb2 * g.v_bar
        n = min(1000, int(dt * L / 0.5) + 1)
        h = dt / n
        nx, ny = xdr, ydr
        for _ in range(n):
            Wv = vb2 - nx * nx - ny * ny
            nx, ny = (nx + h * ex * (-g.K_vr * nx + Wv * Wv * g.K_p * ex_),
                      ny + h * ey * (-g.K_vr * ny + Wv * Wv * g.K_p * ey_))
            sp2 = nx * nx + ny * ny
            if sp2 >= vb2:
                self._proj += 1
                sc = _PROJ * g.v_bar / math.sqrt(sp2)
                nx, ny = nx * sc, ny * sc
        # (102)
        d = {"barrier_projections": 0}
        np_ = _barrier_ode(phidr, g.phidot_bar, ep * g.K_phidot_r, ep * g.K_phi * (phir - phi), 0.0, dt, d)
        self._proj += d["barrier_projections"]
        self.xdr, self.ydr, self.phidr = nx, ny, np_
        self.last = dict(self.inner.last, x_dot_r=xdr, y_dot_r=ydr, phi_dot_r=phidr)
        self.t = (t if t is not None else self.t) + dt
        return tau

    def __call__(self, state, reference=None, t=None):
        return self.control(state, reference, t)
