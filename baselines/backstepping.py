"""The paper's backstepping controllers (section V) on the partially feedback-linearised CMD.

Three controllers, each with the inner PFL pitch loop (eq 76)
``w_3 = -K_thdp theta_p_dot - K_thp (theta_p - theta_pr)`` and the chain
``w -> u (eq 54, cmd_env.pfl) -> tau (Lambda^+ u or the QP of eq 29)``:

* :class:`BodyVelocityController` -- eqs (81)-(87), reference ``(v_xr, v_yr, phi_dot_r)``;
* :class:`InertialVelocityController` -- eqs (94)-(98), reference ``(x_dot_r, y_dot_r, phi_dot_r)``;
* :class:`PositionController` -- eqs (99)-(103), reference ``(x_r, y_r, phi_r)``, generating
  the inertial-velocity controller's reference.

Internal states (``theta_pr, w_1, w_2`` and, for the position controller, the velocity
references) are integrated with explicit Euler at the control period ``dt``. ``dt`` is
validated against the inner-loop gains (``dt K_thdp <= 0.5`` and ``dt sqrt(K_thp) <= 0.5``,
see :mod:`baselines.config`).

Differences from the printed equations (all derived from the paper's own Lyapunov functions;
docs/baselines.md gives the derivation; ``V_dot`` of the implemented laws is checked against
its closed form in tests/baselines/test_backstepping.py):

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
4. (98) is printed with the *first* power ``K_phidot (phi_dot_r - phi_dot)(w_bar_2^2 - w_2^2)``;
   the barrier term ``1 / (2 (w_bar_2^2 - w_2^2))`` of (95) has the time derivative
   ``w_2 w_2_dot / (w_bar_2^2 - w_2^2)^2``, so cancelling the cross term
   ``-K_phidot (phi_dot_r - phi_dot) w_2`` needs the *square*, as in (84):
   ``w_2_dot = -K_w2 w_2 + K_phidot (phi_dot_r - phi_dot)(w_bar_2^2 - w_2^2)^2`` (implemented;
   then ``V_dot`` contains ``-K_w2 w_2^2 / (w_bar_2^2 - w_2^2)^2 <= 0``).
5. The L'Hopital limit (86): ``R = (f(theta_pr) - f(theta*)) / (theta_pr - theta*)`` is a
   divided difference; for ``|theta_pr - theta*| < 1e-6`` rad it is replaced by
   ``f'(theta*)`` (its limit; the Newton solve returns it), so no division by zero occurs.
   ``f(theta*)`` is the target (``0`` or ``-v_x phi_dot``) when the root exists and
   ``f_ss(theta*)`` at the saturated ``theta*`` otherwise (item 6), so ``R`` stays a divided
   difference of the same function in both cases.
6. ``theta* = f^-1_vy,ss`` is bounded to ``theta_ss_frac * theta_bar_p`` (paper: "addressed by
   bounding the solution"): when no root exists within that bound (transients with large
   ``v_x phi_dot``) it saturates at the bound on the side of the root and ``d theta*/dt = 0``;
   the number of saturated steps is reported in ``diagnostics["theta_star_saturated"]`` (they
   are not counted in ``newton_iterations``). A *reference* whose steady state lies outside
   the bound raises :class:`cmd_env.errors.InfeasibleError` when it is set (and is then not
   stored). A state at which ``f_vy,ss`` cannot be evaluated (the PFL is singular, e.g. after
   the closed loop diverged) raises :class:`cmd_env.pfl.core.SingularityError` naming the state.
7. The barrier laws are stiff near ``w = 0`` for large bounds (``K (w_bar^2 - w^2)^2`` grows
   with ``w_bar^4``): ``w_1``, ``w_2`` and the velocity references are integrated with explicit
   Euler substeps over the control period (plant state held; ``h L <= 0.5`` with ``L`` a bound
   on the right-hand side's Lipschitz constant), ``theta_pr`` with one Euler step. More than
   :data:`MAX_SUBSTEPS` substeps raise :class:`cmd_env.errors.ConvergenceError`. A step that
   would still cross a barrier is projected back to ``(1 - 1e-9)`` of the bound and counted in
   ``diagnostics["barrier_projections"]`` (0 in all the paper scenarios, tested).

Compiled (numba, :func:`cmd_env.model._fast.jit`; plain Python without numba): the step after
the theta* solve is :func:`_law_tail` (``f_ss(theta_pr)``, the theta_pr law :func:`_rate_law`,
both ``w`` laws through :func:`_barrier_euler`), over the compiled PFL of
:mod:`cmd_env.pfl.scalar` and Newton loop of :func:`cmd_env.analysis.steady_state.newton_theta_ss`;
the classes call them (one implementation; the paper scenarios are bit-identical to the
pure-Python laws they replaced, tests/baselines/test_backstepping_compiled.py).
"""

from __future__ import annotations

import math

import numpy as np

from baselines.config import BodyVelocityGains, InertialVelocityGains, PositionGains
from cmd_env.allocation import allocate_qp
from cmd_env.analysis.steady_state import newton_theta_ss
from cmd_env.errors import ConvergenceError, InfeasibleError, ParameterError, StateShapeError
from cmd_env.model import _fast
from cmd_env.model.kinematics import body_to_inertial, inertial_to_body
from cmd_env.model.params import CMDParams
from cmd_env.pfl.core import SingularityError
from cmd_env.pfl.scalar import f_vy_complex, f_vy_real, scalar_pfl

_H = 1e-30
_LHOPITAL_EPS = 1e-6
_PROJ = 1.0 - 1e-9
#: most explicit-Euler substeps of a barrier law per control period (beyond: ConvergenceError)
MAX_SUBSTEPS = 1000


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
        try:
            s = [float(a) for a in np.asarray(state, dtype=float).reshape(-1)]
        except (TypeError, ValueError):
            raise StateShapeError(f"state must be 8 numbers [p (4), v (4)]; got {state!r}") from None
    if len(s) != 8:
        raise StateShapeError(f"state must have 8 entries [p (4), v (4)]; got {len(s)}")
    if not math.isfinite(sum(s)):
        raise StateShapeError(f"state contains NaN or inf: {s}")
    return s


def _ref3(reference, name="reference", names=()):
    """3 finite floats from ``reference``; :class:`StateShapeError` naming ``name`` (and the
    components ``names``) otherwise."""
    try:
        if type(reference) in (tuple, list) and len(reference) == 3:
            a, b, c = reference
            r = [float(a), float(b), float(c)]
        else:
            r = [float(a) for a in np.asarray(reference, dtype=float).reshape(-1)]
    except (TypeError, ValueError):
        r = None
    if r is None or len(r) != 3 or not (math.isfinite(r[0]) and math.isfinite(r[1]) and math.isfinite(r[2])):
        what = f"{name} {tuple(names)}" if names else name
        raise StateShapeError(f"{what} must be 3 finite numbers; got {reference!r}")
    return r


def _barrier_check(name, value, bar):
    if not abs(value) < bar:
        raise InfeasibleError(
            f"initial {name} = {value:.6g} violates its barrier |{name}| < {bar:.6g}: the barrier "
            "controllers cannot recover from a constraint violation (paper section V-A); start "
            "inside the constraint set or relax the bound"
        )


def _substeps(dt, L, what):
    """Explicit-Euler substeps keeping ``h L <= 0.5``; ConvergenceError above MAX_SUBSTEPS."""
    n = int(dt * L / 0.5) + 1
    if n > MAX_SUBSTEPS:
        raise ConvergenceError(
            f"the barrier law of {what} is too stiff for the control period: it needs {n} Euler "
            f"substeps (Lipschitz bound L = {L:.6g} /s, dt = {dt:.6g} s) > MAX_SUBSTEPS = "
            f"{MAX_SUBSTEPS}; the tracking error driving it is extreme (diverged state?) -- "
            "reduce dt, the cost gain or the bound"
        )
    return n


def _barrier_ode(x, bar, K, drive, ff, dt, diag, what="w"):
    """Integrate ``x_dot = ff - K x + drive (bar^2 - x^2)^2`` over ``dt`` (state held).

    Explicit Euler with enough substeps for stability: the Lipschitz constant of the right-hand
    side on ``|x| < bar`` is below ``K + 1.54 |drive| bar^3``; substeps keep ``h L <= 0.5``.
    """
    b2 = bar * bar
    n = _substeps(dt, K + 1.54 * abs(drive) * b2 * bar, what)
    x, proj = _barrier_euler(float(x), float(bar), float(K), float(drive), float(ff), float(dt), n)
    if proj:
        diag["barrier_projections"] += proj
    return x


@_fast.jit
def _barrier_euler(x, bar, K, drive, ff, dt, n):
    """The ``n`` explicit-Euler substeps of :func:`_barrier_ode` (compiled): ``(x, projections)``."""
    b2 = bar * bar
    h = dt / n
    proj = 0
    for _ in range(n):
        W = b2 - x * x
        x = x + h * (ff - K * x + drive * W * W)
        if not abs(x) < bar:
            proj += 1
            x = math.copysign(_PROJ * bar, x)
    return x, proj


@_fast.jit
def _rate_law(th, th_r, vx, vy, dphi, w1, a, w2, vyr, target_rate, th_s, dF, f_star, sat, f_r, slow_ff,
              theta_bar_p, K_slow, K_r, K_v, k, n, thr):
    """``(theta_pr_dot, slow factor k, theta*_dot, ok)`` of (82)/(96) with (87) (compiled; see
    :meth:`_PFLController._theta_pr_rate`); ``ok`` False where the PFL is singular."""
    if sat:
        th_s_dot = 0.0
    else:
        # d/dt F(theta*, q) = 0 with F = f_ss - target, along q_dot = (w1, a, w2)
        zero = complex(0.0, 0.0)
        z, ok = f_vy_complex(complex(th_s, 0.0), complex(vx, _H * w1), complex(vy, _H * a), complex(dphi, _H * w2),
                             zero, zero, zero, zero, k, n, thr)
        if not ok:
            return 0.0, 0.0, 0.0, False
        dq = z.imag / _H
        th_s_dot = -(dq - target_rate) / dF
    # (86): (f(theta_pr) - f(theta*)) / (theta_pr - theta*), its limit f'(theta*) when close
    d = th_r - th_s
    R = dF if abs(d) < _LHOPITAL_EPS else (f_r - f_star) / d
    tb2 = theta_bar_p * theta_bar_p
    S = tb2 - th_r * th_r
    D = th_s * th_r - tb2
    ks = math.exp(-K_slow * abs(th - th_r))
    ff = -th_s_dot * S / D
    fb = K_r * (th_r - th_s) * D - S * S * K_v * R * (vyr - vy) / D
    rate = ks * (ff + fb) if slow_ff else ff + ks * fb
    return rate, ks, th_s_dot, True


@_fast.jit
def _stiff(dt, L):
    """True when a barrier law needs more than MAX_SUBSTEPS substeps (:func:`_substeps`)."""
    return not dt * L / 0.5 < MAX_SUBSTEPS


@_fast.jit
def _law_tail(inertial, th, th_r, vx, vy, dphi, w1, a, w2, vxr, vyr, dphir, target_rate, th_s, dF, f_star, sat,
              theta_bar_p, K_slow, K_r, K_v, K_w1, K_w2, K_phidot, bar_1, w_bar_2, dt, k, n, thr):
    """The control step after the theta* solve (compiled): ``f_ss(theta_pr)``, the theta_pr
    law and its projection, the w_1 law ((83) body / (97) inertial, ``bar_1`` = w_bar_1 /
    v_bar_xf) and the w_2 law (84)/(98), substepped. Returns ``(theta_pr, w_1, w_2, slow
    factor, projections, status, L)``: status 0 done, 1 singular PFL, 2 the w_1 law and 3 the
    w_2 law too stiff (``L`` its Lipschitz bound; the states before it are updated)."""
    f_r, ok = f_vy_real(th_r, vx, vy, dphi, 0.0, 0.0, 0.0, 0.0, k, n, thr)
    if not ok:
        return th_r, w1, w2, 0.0, 0, 1, 0.0
    rate, ks, _, ok = _rate_law(th, th_r, vx, vy, dphi, w1, a, w2, vyr, target_rate, th_s, dF, f_star, sat, f_r,
                                not inertial, theta_bar_p, K_slow, K_r, K_v, k, n, thr)
    if not ok:
        return th_r, w1, w2, 0.0, 0, 1, 0.0
    proj = 0
    th_new = th_r + dt * rate
    if abs(th_new) >= theta_bar_p:
        proj += 1
        th_new = math.copysign(_PROJ * theta_bar_p, th_new)
    if inertial:
        # (97) for q = w_1 - phi_dot v_y (phi_dot, v_y held over the period, so q_dot = w_1_dot)
        q = w1 - dphi * vy
        vb2 = bar_1 * bar_1
        K1, drive, ff = K_w1 / vb2, K_v * (vxr - vx) / vb2, dphi * f_r + vy * w2
        x1 = q
    else:
        K1, drive, ff = K_w1, K_v * (vxr - vx), 0.0  # (83)
        x1 = w1
    L = K1 + 1.54 * abs(drive) * (bar_1 * bar_1) * bar_1
    if _stiff(dt, L):
        return th_new, w1, w2, ks, proj, 2, L
    x1, p1 = _barrier_euler(x1, bar_1, K1, drive, ff, dt, int(dt * L / 0.5) + 1)
    proj += p1
    w1_new = x1 + dphi * vy if inertial else x1
    # (84) / (98) with the square (module docstring, item 4)
    drive2 = K_phidot * (dphir - dphi)
    L = K_w2 + 1.54 * abs(drive2) * (w_bar_2 * w_bar_2) * w_bar_2
    if _stiff(dt, L):
        return th_new, w1_new, w2, ks, proj, 3, L
    w2_new, p2 = _barrier_euler(w2, w_bar_2, K_w2, drive2, 0.0, dt, int(dt * L / 0.5) + 1)
    return th_new, w1_new, w2_new, ks, proj + p2, 0, 0.0


class _ReferenceTracking:
    """Reference handling shared by every backstepping controller (check first, then store)."""

    reference_names: tuple = ()
    reference = None
    _initialised = False
    t = 0.0

    def _ref(self, reference):
        return _ref3(reference, "reference", self.reference_names)

    def _check_reference(self, ref):
        """Raise if ``ref`` cannot be tracked (the default accepts every finite reference)."""

    def set_reference(self, reference):
        """Check, then store ``reference``; a rejected reference leaves the old one in place."""
        ref = self._ref(reference)
        self._check_reference(ref)
        self.reference = ref

    def control(self, state, reference=None, t=None):
        """Wheel torques (list of n_w floats) at ``state`` for ``reference``; advances the
        internal states by ``dt``. ``t`` is informational (the controller is time-invariant)."""
        s = _state8(state)
        if reference is not None:
            ref = self._ref(reference)
            if ref != self.reference:
                self._check_reference(ref)
                self.reference = ref
        if self.reference is None:
            raise ParameterError("reference", None, f"3 numbers {self.reference_names}")
        return self._advance(s, self.reference, t)

    def _advance(self, s, ref, t=None):
        """One control step at a parsed state ``s`` (list of 8 floats) for a checked ``ref``."""
        if not self._initialised:
            self.reset(s)
        tau = self._step(s, ref)
        self.t = (t if t is not None else self.t) + self.dt
        return tau

    def __call__(self, state, reference=None, t=None):
        return self.control(state, reference, t)


class _PFLController(_ReferenceTracking):
    """Shared pieces: the inner loop (76), the PFL, allocation, theta* solve, the theta_pr law
    (82)/(96), the ``w_2`` law (84)/(98), reset and the control step.

    Subclasses define the reference frame (:meth:`_body_reference`), the steady-state target
    (:meth:`_target`) and where (87) applies (:attr:`slow_feedforward`: True for the body law
    (82), False for the inertial law (96)); the ``w_1`` law follows it ((83) body, (97)
    inertial, in the compiled :func:`_law_tail`).
    """

    #: (87) multiplies the feed-forward (first) term of the theta_pr law as well (body (82):
    #: True) or only the second and third terms (inertial (96): False, paper section V-B)
    slow_feedforward: bool = True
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
        self.reference = None
        self.diagnostics = {}
        self.last = {}
        self.t = 0.0
        self._theta_star = 0.0
        self._initialised = False
        if reference is not None:
            self.set_reference(reference)

    # --------------------------------------------------------------- building blocks
    def _theta_star_solve(self, target, vx, vy, dphi):
        """Bounded theta* = f^-1_vy,ss(target); returns ``(theta*, F_theta, f_star, saturated)``
        with ``f_star = f_ss(theta*)`` (``= target`` when the root exists)."""
        g = self.gains
        bound = g.theta_ss_frac * g.theta_bar_p
        sp = self.sp
        try:
            th, dF, it = newton_theta_ss(target, vx, vy, dphi, sp, bound, self._theta_star,
                                         xtol=self.newton_xtol)
        except SingularityError as e:
            raise SingularityError(
                f"theta* = f^-1_vy,ss({target:.6g}) cannot be evaluated at v_x = {vx:.6g} m/s, "
                f"v_y = {vy:.6g} m/s, phi_dot = {dphi:.6g} rad/s: {e} (a diverged closed loop? "
                f"check the control period dt = {self.dt:g} s against the inner-loop gains)",
                theta_p=e.theta_p, singular_pitch_value=e.singular_pitch,
            ) from e
        except InfeasibleError as e:
            th = getattr(e, "saturated_theta", None)
            if th is None:  # pragma: no cover - every other InfeasibleError of the solve has it
                raise
            th = float(th)
            z = sp.f_vy(complex(th, _H), vx, vy, dphi, 0.0)
            self.diagnostics["theta_star_saturated"] += 1
            self._theta_star = th
            return th, z.imag / _H, z.real, True
        self.diagnostics["newton_iterations"] += it
        self.diagnostics["newton_max_iterations"] = max(self.diagnostics["newton_max_iterations"], it)
        self._theta_star = th
        return th, dF, target, False

    def _theta_pr_rate(self, th, th_r, vx, vy, dphi, w1, a, w2, vyr, target_rate, solve, f_r,
                       slow_feedforward: bool):
        """``theta_pr_dot`` of (82) (body) / (96) (inertial) with the slow-down (87).

        ``solve = (theta*, F_theta, f(theta*), saturated)`` from :meth:`_theta_star_solve`,
        ``target_rate`` the time derivative of the target of ``f^-1`` (0 or
        ``-d(v_x phi_dot)/dt``), ``q_dot = (w_1, a = v_y_dot, w_2)``. With
        ``S = theta_bar^2 - theta_pr^2``, ``D = theta* theta_pr - theta_bar^2``,
        ``k = exp(-K_slow |theta_p - theta_pr|)``, the feed-forward
        ``FF = -theta*_dot S / D`` (``theta*_dot`` by the implicit-function theorem, 0 when
        saturated) and ``FB = K_r (theta_pr - theta*) D - S^2 K_v R (v_yr - v_y) / D``::

            slow_feedforward=True  (82, 87):  theta_pr_dot = k (FF + FB)
            slow_feedforward=False (96, 87):  theta_pr_dot = FF + k FB

        Returns ``(theta_pr_dot, k, theta*_dot)``.
        """
        g = self.gains
        th_s, dF, f_star, sat = solve
        rate, k, th_s_dot, ok = _rate_law(th, th_r, vx, vy, dphi, w1, a, w2, vyr, target_rate, th_s, dF, f_star,
                                          sat, f_r, slow_feedforward, g.theta_bar_p, g.K_slow, g.K_r, g.K_v,
                                          self.sp.k, self.sp.n, self.sp.thr)
        if not ok:
            self.sp._singular()
        return rate, k, th_s_dot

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

    # --------------------------------------------------------------- subclass hooks
    def _body_reference(self, ref, phi):  # pragma: no cover - overridden
        raise NotImplementedError

    def _target(self, vx, dphi, w1, w2):  # pragma: no cover - overridden
        """``(target of f^-1, its time derivative)``."""
        raise NotImplementedError

    def _w1_initial(self, s, w1_0):  # pragma: no cover - overridden
        """``(w_1, barrier name, barrier value, bound)`` at reset."""
        raise NotImplementedError

    # --------------------------------------------------------------- reset and step
    def reset(self, state=None, theta_pr0=None, w1_0=None, w2_0=0.0):
        """Reset the internal states; ``theta_pr`` starts at the measured ``theta_p`` by default
        (``w_1``: see the subclass). Raises InfeasibleError if an initial value violates its
        barrier."""
        g = self.gains
        s = _state8(state) if state is not None else [0.0] * 8
        theta_pr = float(s[3] if theta_pr0 is None else theta_pr0)
        w1, name, value, bar = self._w1_initial(s, w1_0)
        w2 = float(w2_0)
        _barrier_check("theta_pr", theta_pr, g.theta_bar_p)
        _barrier_check(name, value, bar)
        _barrier_check("w_2", w2, g.w_bar_2)
        self.theta_pr, self.w1, self.w2 = theta_pr, w1, w2
        self._theta_star = 0.0
        self._reset_diag()
        self.t = 0.0
        self._initialised = True

    def _step(self, s, ref):
        g = self.gains
        _, _, phi, th, vx, vy, dphi, dth = s
        vxr, vyr, dphir = self._body_reference(ref, phi)
        th_r, w1, w2 = self.theta_pr, self.w1, self.w2
        w3 = self._inner(th, dth, th_r)
        u, a, tau = self._torque(th, vx, vy, dphi, dth, w1, w2, w3)
        target, target_rate = self._target(vx, dphi, w1, w2)
        solve = self._theta_star_solve(target, vx, vy, dphi)
        # f_ss(theta_pr), the theta_pr law (82)/(96), the w_1 law (83)/(97) and the w_2 law
        # (84)/(98) with the square (module docstring, item 4), substepped (stiff): compiled
        sp, dt, diag = self.sp, self.dt, self.diagnostics
        inertial = not self.slow_feedforward
        bar_1 = g.v_bar_xf if inertial else g.w_bar_1
        th_n, w1_n, w2_n, k, proj, status, L = _law_tail(
            inertial, th, th_r, vx, vy, dphi, w1, a, w2, vxr, vyr, dphir, target_rate, solve[0], solve[1], solve[2],
            solve[3], g.theta_bar_p, g.K_slow, g.K_r, g.K_v, g.K_w1, g.K_w2, g.K_phidot, bar_1, g.w_bar_2, dt, sp.k,
            sp.n, sp.thr)
        if proj:
            diag["barrier_projections"] += proj
        if status == 1:
            sp._singular()
        if status >= 2:
            self.theta_pr = th_n
            if status == 3:
                self.w1 = w1_n
            _substeps(dt, L, ("w_1 - phi_dot v_y" if inertial else "w_1") if status == 2 else "w_2")  # raises
        self.theta_pr, self.w1, self.w2 = th_n, w1_n, w2_n
        diag["steps"] += 1
        self.last = dict(theta_pr=th_r, w1=w1, w2=w2, w3=w3, theta_star=solve[0], slow=k, u=u,
                         vy_dot=a, saturated=solve[3], vxr=vxr, vyr=vyr)
        return tau


class BodyVelocityController(_PFLController):
    """Backstepping control of body velocities ``(v_x, v_y, phi_dot) -> (v_xr, v_yr, phi_dot_r)``.

    Laws (our signs, see the module docstring), with ``theta* = f^-1_vy,ss(0)``,
    ``S = theta_bar^2 - theta_pr^2``, ``D = theta* theta_pr - theta_bar^2``,
    ``R = f_ss(theta_pr) / (theta_pr - theta*)`` and ``k = exp(-K_slow |theta_p - theta_pr|)``::

        theta_pr_dot = k [ -theta*_dot S / D + K_r (theta_pr - theta*) D
                           - S^2 K_v R (v_yr - v_y) / D ]                          (82, 87)
        w_1_dot = -K_w1 w_1 + K_v (v_xr - v_x) (w_bar_1^2 - w_1^2)^2               (83)
        w_2_dot = -K_w2 w_2 + K_phidot (phi_dot_r - phi_dot) (w_bar_2^2 - w_2^2)^2 (84)

    ``reset(state, theta_pr0=None, w1_0=None, w2_0=0.0)``: ``w_1`` starts at 0 by default.
    """

    reference_names = ("v_xr [m/s]", "v_yr [m/s]", "phi_dot_r [rad/s]")
    slow_feedforward = True

    def __init__(self, params: CMDParams, gains: BodyVelocityGains | None = None, reference=None):
        super().__init__(params, gains or BodyVelocityGains(), reference)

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

    def _body_reference(self, ref, phi):
        return ref

    def _target(self, vx, dphi, w1, w2):
        return 0.0, 0.0

    def _w1_initial(self, s, w1_0):
        w1 = 0.0 if w1_0 is None else float(w1_0)
        return w1, "w_1", w1, self.gains.w_bar_1


class InertialVelocityController(_PFLController):
    """Backstepping control of inertial velocities ``(x_dot, y_dot, phi_dot)`` (eqs 94-98).

    With ``theta* = f^-1_vy,ss(-v_x phi_dot)``, ``(v_xr, v_yr) = R(phi)^T (x_dot_r, y_dot_r)``,
    ``q = w_1 - phi_dot v_y`` and ``R = (f_ss(theta_pr) + v_x phi_dot) / (theta_pr - theta*)``::

        theta_pr_dot = -theta*_dot S / D
                       + k [ K_r (theta_pr - theta*) D - S^2 K_v R (v_yr - v_y) / D ]   (96, 87)
        w_1_dot = phi_dot f_ss(theta_pr) + v_y w_2
                  + (-K_w1 q + K_v (v_xr - v_x) (v_bar_xf^2 - q^2)^2) / v_bar_xf^2       (97)
        w_2_dot = -K_w2 w_2 + K_phidot (phi_dot_r - phi_dot) (w_bar_2^2 - w_2^2)^2      (98, squared)

    ``reset(state, theta_pr0=None, w1_0=None, w2_0=0.0)``: ``w_1`` starts at ``phi_dot v_y``
    (zero forced acceleration) by default.
    """

    reference_names = ("x_dot_r [m/s]", "y_dot_r [m/s]", "phi_dot_r [rad/s]")
    slow_feedforward = False

    def __init__(self, params: CMDParams, gains: InertialVelocityGains | None = None, reference=None,
                 check_reference: bool = True):
        self.check_reference_enabled = check_reference
        super().__init__(params, gains or InertialVelocityGains(), reference)

    def _check_reference(self, ref):
        """The steady-state lean of the rotating body-frame reference must lie within the bound
        for every heading (Remark 4: in steady state (v_x, v_y) = R(phi)^T (x_dot_r, y_dot_r))."""
        if not self.check_reference_enabled:
            return
        g = self.gains
        bound = g.theta_ss_frac * g.theta_bar_p
        for phi in np.linspace(0.0, 2 * math.pi, 32, endpoint=False):
            vx, vy = inertial_to_body(phi, ref[0], ref[1])
            vx, vy = float(vx), float(vy)
            try:
                newton_theta_ss(-vx * ref[2], vx, vy, ref[2], self.sp, bound, 0.0)
            except InfeasibleError as e:
                raise InfeasibleError(
                    f"inertial-velocity reference (x_dot_r, y_dot_r, phi_dot_r) = {tuple(ref)} needs a "
                    f"steady-state lean beyond {bound:.4g} rad (= theta_ss_frac * theta_bar_p) at heading "
                    f"phi = {phi:.3f} rad: {e}"
                ) from None

    def _body_reference(self, ref, phi):
        vxr, vyr = inertial_to_body(phi, ref[0], ref[1])
        return float(vxr), float(vyr), ref[2]

    def _target(self, vx, dphi, w1, w2):
        # target -v_x phi_dot and its derivative along (v_x_dot, phi_ddot) = (w_1, w_2)
        return -vx * dphi, -(w1 * dphi + vx * w2)

    def _w1_initial(self, s, w1_0):
        w1 = float(s[6] * s[5] if w1_0 is None else w1_0)
        return w1, "w_1 - phi_dot v_y", w1 - s[6] * s[5], self.gains.v_bar_xf

    def _step(self, s, ref):
        tau = super()._step(s, ref)
        self.last["q"] = self.last["w1"] - s[6] * s[5]  # w_1 - phi_dot v_y at the step's start
        return tau


class PositionController(_ReferenceTracking):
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
        self.reference = None
        self._initialised = False
        self.last = {}
        self.t = 0.0
        self._proj = 0
        if reference is not None:
            self.set_reference(reference)

    @property
    def diagnostics(self):
        d = dict(self.inner.diagnostics)
        d["barrier_projections"] = d.get("barrier_projections", 0) + self._proj
        return d

    def reset(self, state=None):
        s = _state8(state) if state is not None else [0.0] * 8
        self.xdr = self.ydr = self.phidr = 0.0
        self._proj = 0
        self.inner.reset(s)
        self.t = 0.0
        self._initialised = True

    def _step(self, s, ref):
        g = self.gains
        x, y, phi = s[0], s[1], s[2]
        xd, yd = body_to_inertial(phi, s[4], s[5])
        xd, yd = float(xd), float(yd)
        xdr, ydr, phidr = self.xdr, self.ydr, self.phidr
        # the inner controller's reference is generated here (finite, not checked against A_ss:
        # check_reference=False), so the state is not parsed and the reference not re-validated
        self.inner.reference = vref = [xdr, ydr, phidr]
        tau = self.inner._advance(s, vref)
        xr, yr, phir = ref
        ex = math.exp(-g.K_slow_r * abs(xdr - xd))
        ey = math.exp(-g.K_slow_r * abs(ydr - yd))
        ep = math.exp(-g.K_slow_r * abs(phidr - s[6]))
        dt = self.dt
        # (100)-(101): Euler with substeps (h L <= 0.5, L bounded as in _barrier_ode)
        vb2 = g.v_bar * g.v_bar
        ex_, ey_ = xr - x, yr - y
        n = _substeps(dt, g.K_vr + 1.54 * g.K_p * math.hypot(ex_, ey_) * vb2 * g.v_bar, "(x_dot_r, y_dot_r)")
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
        np_ = _barrier_ode(phidr, g.phidot_bar, ep * g.K_phidot_r, ep * g.K_phi * (phir - phi), 0.0, dt, d,
                           "phi_dot_r")
        self._proj += d["barrier_projections"]
        self.xdr, self.ydr, self.phidr = nx, ny, np_
        self.last = dict(self.inner.last, x_dot_r=xdr, y_dot_r=ydr, phi_dot_r=phidr)
        return tau
