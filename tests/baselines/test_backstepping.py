"""Closed-loop tests of the paper's backstepping controllers on the analytic model."""

import math

import numpy as np
import pytest

import baselines.backstepping as bs
from baselines.backstepping import BodyVelocityController, InertialVelocityController, PositionController
from baselines.config import BodyVelocityGains, InertialVelocityGains, PositionGains, load_gains
from baselines.simulate import inertial_velocities, settling_time, simulate
from cmd_env.analysis.steady_state import f_vy_ss, theta_ss
from cmd_env.errors import ConvergenceError, InfeasibleError, ParameterError, StateShapeError
from cmd_env.model import CMDParams, rhs
from cmd_env.pfl.core import SingularityError

PAR = CMDParams.paper()
FIG5 = BodyVelocityGains(theta_bar_p=0.6, w_bar_1=2.0, w_bar_2=4.0)
FIG7 = InertialVelocityGains(theta_bar_p=0.4, v_bar_xf=2.0, w_bar_2=4.0)
FIG11_V = InertialVelocityGains(theta_bar_p=0.6, v_bar_xf=3.0, w_bar_2=15.0)


def _constraints_held(r, g):
    assert np.nanmax(np.abs(r["theta_pr"])) < g.theta_bar_p
    assert r["diagnostics"]["barrier_projections"] == 0
    assert r["diagnostics"]["theta_star_saturated"] == 0
    assert np.all(np.isfinite(r["tau"]))


def test_body_velocity_fig5_short():
    """Fig 5 reference (1, 1, 4): v_x and v_y within 2 % by 2.5 s, constraints held, theta_p
    tracks theta_pr, and theta_pr tracks the steady-state lean theta* of the current state."""
    ref = (1.0, 1.0, 4.0)
    c = BodyVelocityController(PAR, FIG5, ref)
    r = simulate(c, PAR, ref, 4.0)
    t, v = r["t"], r["v"]
    assert settling_time(t, v[:, 0] - 1.0, 0.02) < 2.5
    assert settling_time(t, v[:, 1] - 1.0, 0.02) < 2.5
    _constraints_held(r, FIG5)
    assert np.nanmax(np.abs(r["w1"])) < FIG5.w_bar_1
    assert np.nanmax(np.abs(r["w2"])) < FIG5.w_bar_2
    assert np.max(np.abs(r["p"][:-1, 3] - r["theta_pr"])) < 0.1
    late = t[:-1] > 3.0
    assert np.max(np.abs(r["theta_pr"][late] - r["theta_star"][late])) < 5e-3
    # phi_dot rises monotonically towards 4 (slowly: w_bar_2 = 4 caps the gain)
    assert 1.5 < v[-1, 2] < 4.0 and np.all(np.diff(v[::100, 2]) > -1e-3)


@pytest.mark.slow
def test_body_velocity_fig5_full_convergence():
    ref = (1.0, 1.0, 4.0)
    c = BodyVelocityController(PAR, FIG5, ref)
    r = simulate(c, PAR, ref, 30.0)
    v, p = r["v"], r["p"]
    np.testing.assert_allclose(v[-1, :3], ref, atol=0.02 * 4)
    assert abs(v[-1, 0] - 1) < 1e-3 and abs(v[-1, 1] - 1) < 2e-3
    th_ss = theta_ss(0.0, *ref, PAR)
    assert abs(p[-1, 3] - th_ss) < 0.01
    _constraints_held(r, FIG5)


def test_inertial_velocity_fig7_short():
    """Fig 7 reference (1, 1, 6): the inertial velocities reach a small limit cycle."""
    ref = (1.0, 1.0, 6.0)
    c = InertialVelocityController(PAR, FIG7, ref)
    r = simulate(c, PAR, ref, 6.0, extra_keys=("q",))
    xd, yd = inertial_velocities(r["p"], r["v"])
    m = r["t"] > 3.0
    rms = np.sqrt(np.mean((xd[m] - 1) ** 2 + (yd[m] - 1) ** 2)) / math.sqrt(2)
    assert rms < 0.05
    _constraints_held(r, FIG7)
    assert np.nanmax(np.abs(r["q"])) < FIG7.v_bar_xf
    assert np.nanmax(np.abs(r["w2"])) < FIG7.w_bar_2
    assert np.max(np.abs(r["p"][:-1, 3] - r["theta_pr"])) < 0.1


def test_position_fig11():
    """Fig 11 reference (2, 2, 2 pi): convergence with small overshoot, speed bound held."""
    ref = (2.0, 2.0, 2 * math.pi)
    c = PositionController(PAR, PositionGains(v_bar=1.0), FIG11_V, ref)
    r = simulate(c, PAR, ref, 10.0, extra_keys=("x_dot_r", "y_dot_r", "q"))
    p = r["p"]
    assert np.hypot(p[-1, 0] - 2, p[-1, 1] - 2) < 0.01 and abs(p[-1, 2] - 2 * math.pi) < 0.01
    assert p[:, 0].max() - 2 < 0.1 and p[:, 1].max() - 2 < 0.1
    assert np.nanmax(np.hypot(r["x_dot_r"], r["y_dot_r"])) < 1.0
    xd, yd = inertial_velocities(p, r["v"])
    assert np.max(np.hypot(xd, yd)) < 1.0
    assert np.nanmax(np.abs(r["q"])) < FIG11_V.v_bar_xf
    _constraints_held(r, FIG11_V)


def test_infeasible_reference_raises():
    g = BodyVelocityGains(theta_bar_p=0.4)
    with pytest.raises(InfeasibleError) as ei:
        BodyVelocityController(PAR, g, (3.0, 0.0, 10.0))
    assert "A_ss" in str(ei.value)
    # inertial references need little lean (the -v_x phi_dot term is the target); only a very
    # fast translation against rolling friction (d v_y) leaves the bound
    InertialVelocityController(PAR, FIG7, (2.0, 2.0, 10.0))
    with pytest.raises(InfeasibleError):
        InertialVelocityController(PAR, FIG7, (0.0, 30.0, 0.0))


def test_initial_violation_raises():
    x0 = np.zeros(8)
    x0[3] = 0.45  # beyond theta_bar_p = 0.4
    c = BodyVelocityController(PAR, BodyVelocityGains(theta_bar_p=0.4), (0.0, 0.0, 0.0))
    with pytest.raises(InfeasibleError):
        c.reset(x0)
    with pytest.raises(InfeasibleError):
        c.reset(np.zeros(8), w1_0=5.0)
    ci = InertialVelocityController(PAR, FIG7, (0.0, 0.0, 0.0))
    with pytest.raises(InfeasibleError):
        ci.reset(np.zeros(8), w1_0=3.0)


def test_transient_outside_A_ss_saturates_finite_torques():
    """From v_x = 2, phi_dot = 6 the steady-state lean is beyond the bound: theta* saturates
    (documented), torques stay finite and the robot still returns to rest."""
    x0 = np.zeros(8)
    x0[4], x0[6] = 2.0, 6.0
    g = BodyVelocityGains(theta_bar_p=0.4)
    c = BodyVelocityController(PAR, g, (0.0, 0.0, 0.0))
    r = simulate(c, PAR, (0.0, 0.0, 0.0), 4.0, x0=x0)
    assert r["diagnostics"]["theta_star_saturated"] > 0
    # with the divided difference R taken against f_ss(theta*) at the saturated theta* (not the
    # unreachable target), theta_pr stays well inside its barrier: no projection needed
    assert r["diagnostics"]["barrier_projections"] == 0
    assert np.all(np.isfinite(r["tau"]))
    assert np.nanmax(np.abs(r["theta_pr"])) < g.theta_bar_p
    assert np.max(np.abs(r["v"][-1, :2])) < 0.05


def test_bad_inputs():
    c = BodyVelocityController(PAR, FIG5, (1.0, 0.0, 0.0))
    with pytest.raises(StateShapeError):
        c.control(np.zeros(7))
    x = np.zeros(8)
    x[2] = np.nan
    with pytest.raises(StateShapeError):
        c.control(x)
    with pytest.raises(StateShapeError):
        c.control(np.zeros(8), (1.0, 2.0))
    c2 = BodyVelocityController(PAR, FIG5)
    with pytest.raises(ParameterError):
        c2.control(np.zeros(8))
    with pytest.raises(ParameterError):
        BodyVelocityGains(K_r=-60.0)


def test_lhopital_branch_no_division_by_zero():
    """At the steady state theta_pr == theta* exactly: the third term uses f'(theta*) instead of
    0/0. With v_yr == v_y every term vanishes (theta_pr stays at theta*); with v_yr != v_y the
    step equals the closed form with f'(theta*) from a central finite difference of f_vy,ss."""
    vx = 0.5
    th = theta_ss(0.0, vx, 0.0, 0.0, PAR)
    x = np.zeros(8)
    x[3], x[4] = th, vx
    g = FIG5
    # (a) v_yr == v_y: theta_pr stays at theta* over two steps
    c = BodyVelocityController(PAR, g, (vx, 0.0, 0.0))
    c.reset(x, theta_pr0=th)
    c._theta_star = th
    for _ in range(2):
        tau = c.control(x)
        assert np.all(np.isfinite(tau))
        assert math.isfinite(c.theta_pr) and c.theta_pr == pytest.approx(th, abs=1e-9)
    assert c.last["theta_star"] == pytest.approx(th, abs=1e-12)
    # (b) v_yr != v_y: a NaN in R would make theta_pr NaN; compare with the closed form
    vyr = 0.3
    c = BodyVelocityController(PAR, g, (vx, vyr, 0.0))
    c.reset(x, theta_pr0=th)
    c._theta_star = th
    c.control(x)
    assert abs(c.last["theta_pr"] - c.last["theta_star"]) < bs._LHOPITAL_EPS  # the branch ran
    h = 1e-6
    fprime = (f_vy_ss(th + h, vx, 0.0, 0.0, PAR) - f_vy_ss(th - h, vx, 0.0, 0.0, PAR)) / (2 * h)
    S = g.theta_bar_p**2 - th**2
    D = th * th - g.theta_bar_p**2
    expected = th + g.dt * (-S * S * g.K_v * fprime * vyr / D)  # k = 1, theta*_dot = 0 at rest in v_y
    assert math.isfinite(c.theta_pr)
    assert c.theta_pr == pytest.approx(expected, abs=1e-9)
    assert abs(c.theta_pr - th) > 1e-5  # it did move


def test_printed_sign_of_K_r_destabilises():
    """The sign mapping: our law with K_r < 0 (the printed (82) with the author's K_r > 0
    interpretation reversed) drives theta_pr away from theta*; with K_r > 0 it converges."""
    ref = (0.0, 0.5, 0.0)

    def run(sign):
        # bypass the K_r > 0 validation to demonstrate the opposite sign
        g = BodyVelocityGains(theta_bar_p=0.4)
        object.__setattr__(g, "K_r", sign * 60.0)
        object.__setattr__(g, "K_v", 0.0 + 1e-9)  # isolate the K_r term
        c = BodyVelocityController(PAR, g, ref)
        x0 = np.zeros(8)
        x0[3] = 0.05
        r = simulate(c, PAR, ref, 1.0, x0=x0)
        return np.abs(r["theta_pr"][-1] - r["theta_star"][-1]), r

    e_pos, _ = run(+1.0)
    e_neg, _ = run(-1.0)
    assert e_pos < 1e-3 < e_neg


def test_torque_limited_allocation_in_the_loop():
    """With tau_bar set, the controller allocates by the QP of eq (29): same u, bounded tau."""
    ref = (1.0, 1.0, 4.0)
    r0 = simulate(BodyVelocityController(PAR, FIG5, ref), PAR, ref, 1.0)
    tb = 0.9 * np.max(np.abs(r0["tau"]))
    c = BodyVelocityController(PAR, FIG5.replace(tau_bar=tb), ref)
    r = simulate(c, PAR, ref, 1.0)
    assert np.max(np.abs(r["tau"])) <= tb + 1e-9
    # the body inputs are still realised (Lambda tau = u), so the closed loop is unchanged
    np.testing.assert_allclose(r["v"], r0["v"], atol=1e-8)


def test_rejected_reference_is_not_stored():
    """A reference outside A_ss raises and leaves the previous reference in place (control,
    set_reference and the constructor)."""
    c = BodyVelocityController(PAR, BodyVelocityGains(theta_bar_p=0.4), (0.0, 0.0, 0.0))
    with pytest.raises(InfeasibleError):
        c.control(np.zeros(8), (3.0, 0.0, 10.0))
    assert c.reference == [0.0, 0.0, 0.0]
    with pytest.raises(InfeasibleError):
        c.set_reference((3.0, 0.0, 10.0))
    assert c.reference == [0.0, 0.0, 0.0]
    c.reset(np.zeros(8))
    for _ in range(3):
        tau = c.control(np.zeros(8))  # still tracks the old reference: rest needs no torque
    assert np.max(np.abs(tau)) < 1e-12 and c.diagnostics["theta_star_saturated"] == 0
    ci = InertialVelocityController(PAR, FIG7, (0.5, 0.0, 0.0))
    with pytest.raises(InfeasibleError):
        ci.control(np.zeros(8), (0.0, 30.0, 0.0))
    assert ci.reference == [0.5, 0.0, 0.0]


def test_control_period_validated_against_inner_loop():
    """dt * K_thdp <= 0.5 and dt * sqrt(K_thp) <= 0.5 (baselines.config)."""
    with pytest.raises(ParameterError) as ei:
        BodyVelocityGains(dt=0.05)
    assert ei.value.field == "dt" and "(0, 0.008333] s" in str(ei.value)
    with pytest.raises(ParameterError) as ei:
        InertialVelocityGains(dt=0.009)
    assert ei.value.field == "dt"
    assert BodyVelocityGains(dt=0.008).dt == 0.008  # 0.48 and 0.25: allowed
    with pytest.raises(ParameterError):  # K_thdp = 80: dt <= 0.5 / 80 = 6.25 ms
        BodyVelocityGains(K_thdp=80.0, dt=0.007)
    with pytest.raises(ParameterError):  # K_thp = 1e5 binds: dt <= 0.5 / sqrt(1e5) = 1.58 ms
        BodyVelocityGains(K_thp=1e5, dt=0.002)
    with pytest.raises(ParameterError) as ei:
        load_gains("body_velocity", ["dt=0.05"])
    assert ei.value.field == "dt"


def test_bad_inputs_typed_errors():
    with pytest.raises(StateShapeError) as ei:
        bs._ref3({"a": 1})
    assert "reference" in str(ei.value)
    c = BodyVelocityController(PAR, FIG5, (1.0, 0.0, 0.0))
    with pytest.raises(StateShapeError) as ei:
        c.control(np.zeros(8), {"a": 1})
    assert "v_xr" in str(ei.value)
    with pytest.raises(ParameterError) as ei:
        load_gains("body_velocity", ["K_v=abc"])
    assert ei.value.field == "K_v"
    # the substep budget of a barrier law: a typed error, not a silent cap
    d = {"barrier_projections": 0}
    with pytest.raises(ConvergenceError) as ei:
        bs._barrier_ode(0.0, 15.0, 150.0, 1e6, 0.0, 1e-3, d, "w_2")
    assert "w_2" in str(ei.value) and "MAX_SUBSTEPS" in str(ei.value)
    # a state where f_vy,ss cannot be evaluated (diverged loop) -> SingularityError, typed
    # (the batched f_vy of cmd_env.pfl reports P(x) singular at such velocities; with the
    # default bound 0.38 the solve reaches it before the w_1 law's substep budget)
    x = np.array([0.0, 0.0, 0.0, 0.1, -2.5e7, -7.2e7, -3.7e7, 0.0])
    cd = BodyVelocityController(PAR, BodyVelocityGains(), (1.0, 0.0, 0.0))
    with pytest.raises(SingularityError) as ei:
        cd.control(x)
    assert isinstance(ei.value, InfeasibleError) and "v_x" in str(ei.value)


def _theta_star_rate_fd(target_fn, vx, vy, dphi, vd, ths, bound):
    """d theta*/dt by a finite difference of the root along v_dot (independent of the
    implicit-function route in the controller)."""
    h = 1e-6
    vx2, vy2, dp2 = vx + h * vd[0], vy + h * vd[1], dphi + h * vd[2]
    return (theta_ss(target_fn(vx2, dp2), vx2, vy2, dp2, PAR, bound=bound, theta0=ths) - ths) / h


def test_lyapunov_derivative_body_velocity_closed_form():
    """V_dot of (81) along the implemented laws (82)-(84) and the model (cmd_env.model.rhs),
    at random states with theta_p = theta_pr, equals -K_r e^2 D^2/S^2 - K_w1 w1^2/W1^2
    - K_w2 w2^2/W2^2 (e = theta_pr - theta*). The laws' increments over a tiny dt give the
    internal-state rates; theta*_dot is a finite difference of the root."""
    rng = np.random.default_rng(1)
    g = BodyVelocityGains(theta_bar_p=0.6, w_bar_1=2.0, w_bar_2=4.0, dt=1e-7)
    worst, n = 0.0, 0
    for _ in range(120):
        ref = (rng.uniform(-1, 1), rng.uniform(-1, 1), rng.uniform(-3, 3))
        th = rng.uniform(-0.5, 0.5)
        vx, vy, dphi = rng.uniform(-1, 1), rng.uniform(-1, 1), rng.uniform(-3, 3)
        w1, w2 = rng.uniform(-1.9, 1.9), rng.uniform(-3.9, 3.9)
        x = np.array([0, 0, 0, th, vx, vy, dphi, 0.0])
        try:
            c = BodyVelocityController(PAR, g, ref)
        except InfeasibleError:
            continue
        c.reset(x, theta_pr0=th, w1_0=w1, w2_0=w2)
        tau = c.control(x)
        if c.last["saturated"]:
            continue
        ths = c.last["theta_star"]
        thr_dot, w1d, w2d = (c.theta_pr - th) / g.dt, (c.w1 - w1) / g.dt, (c.w2 - w2) / g.dt
        _, vd = rhs(x[:4], x[4:], np.asarray(tau), PAR)
        ths_dot = _theta_star_rate_fd(lambda a, b: 0.0, vx, vy, dphi, vd, ths, 0.95 * g.theta_bar_p)
        S, e, D = g.theta_bar_p**2 - th**2, th - ths, ths * th - g.theta_bar_p**2
        W1, W2 = g.w_bar_1**2 - w1**2, g.w_bar_2**2 - w2**2
        Vdot = (e * (thr_dot - ths_dot) / S + e * e * th * thr_dot / S**2
                - g.K_v * (ref[0] - vx) * vd[0] - g.K_v * (ref[1] - vy) * vd[1]
                - g.K_phidot * (ref[2] - dphi) * vd[2] + w1 * w1d / W1**2 + w2 * w2d / W2**2)
        expect = -g.K_r * e * e * D * D / S**2 - g.K_w1 * w1**2 / W1**2 - g.K_w2 * w2**2 / W2**2
        worst = max(worst, abs(Vdot - expect) / max(1.0, abs(expect)))
        n += 1
    assert n >= 60
    assert worst < 1e-5


def test_lyapunov_derivative_inertial_velocity_closed_form():
    """V_dot of (95) along (96)-(98) (with the squared barrier in (98)) equals
    -K_r e^2 D^2/S^2 - K_w1 q^2/Q^2 - K_w2 w2^2/W2^2, q = w_1 - phi_dot v_y."""
    rng = np.random.default_rng(2)
    g = InertialVelocityGains(theta_bar_p=0.4, v_bar_xf=2.0, w_bar_2=4.0, dt=1e-7)
    worst, n = 0.0, 0
    for _ in range(120):
        ref = (rng.uniform(-1, 1), rng.uniform(-1, 1), rng.uniform(-3, 3))
        th = rng.uniform(-0.3, 0.3)
        vx, vy, dphi = rng.uniform(-1, 1), rng.uniform(-1, 1), rng.uniform(-3, 3)
        phi = rng.uniform(-3, 3)
        w1, w2 = rng.uniform(-1.9, 1.9) + dphi * vy, rng.uniform(-3.9, 3.9)
        x = np.array([0, 0, phi, th, vx, vy, dphi, 0.0])
        c = InertialVelocityController(PAR, g, ref, check_reference=False)
        c.reset(x, theta_pr0=th, w1_0=w1, w2_0=w2)
        tau = c.control(x)
        if c.last["saturated"]:
            continue
        ths = c.last["theta_star"]
        thr_dot, w1d, w2d = (c.theta_pr - th) / g.dt, (c.w1 - w1) / g.dt, (c.w2 - w2) / g.dt
        _, vd = rhs(x[:4], x[4:], np.asarray(tau), PAR)
        ths_dot = _theta_star_rate_fd(lambda a, b: -a * b, vx, vy, dphi, vd, ths, 0.95 * g.theta_bar_p)
        S, e, D = g.theta_bar_p**2 - th**2, th - ths, ths * th - g.theta_bar_p**2
        cp, sp = math.cos(phi), math.sin(phi)
        xd, yd = cp * vx - sp * vy, sp * vx + cp * vy
        xdd = cp * (vd[0] - dphi * vy) - sp * (vd[1] + dphi * vx)
        ydd = sp * (vd[0] - dphi * vy) + cp * (vd[1] + dphi * vx)
        q = w1 - dphi * vy
        qd = w1d - w2 * vy - dphi * vd[1]
        Q, W2 = g.v_bar_xf**2 - q * q, g.w_bar_2**2 - w2**2
        Vdot = (e * (thr_dot - ths_dot) / S + e * e * th * thr_dot / S**2 + q * qd * g.v_bar_xf**2 / Q**2
                - g.K_v * ((ref[0] - xd) * xdd + (ref[1] - yd) * ydd) - g.K_phidot * (ref[2] - dphi) * vd[2]
                + w2 * w2d / W2**2)
        expect = -g.K_r * e * e * D * D / S**2 - g.K_w1 * q * q / Q**2 - g.K_w2 * w2 * w2 / W2**2
        worst = max(worst, abs(Vdot - expect) / max(1.0, abs(expect)))
        n += 1
    assert n >= 60
    assert worst < 1e-5


@pytest.mark.parametrize("cls,gains", [(BodyVelocityController, FIG5), (InertialVelocityController, FIG7)])
def test_slow_down_87_applies_where_the_paper_says(cls, gains):
    """(87) multiplies the whole of (82) (body) but only the 2nd and 3rd terms of (96)
    (inertial). Known answer at theta_p != theta_pr, with theta*_dot from a finite difference
    of the root: rate = k (FF + FB) resp. FF + k FB."""
    assert cls.slow_feedforward is (cls is BodyVelocityController)
    ref = (0.4, 0.3, 1.0)
    th, th_r = 0.05, 0.02
    vx, vy, dphi, w1, w2 = 0.3, 0.1, 0.8, 0.5, 1.5
    c = cls(PAR, gains, ref)
    c.reset(np.zeros(8))
    target_fn = (lambda a, b: 0.0) if cls is BodyVelocityController else (lambda a, b: -a * b)
    a = 0.7  # an arbitrary v_y_dot
    target, target_rate = c._target(vx, dphi, w1, w2)
    solve = c._theta_star_solve(target, vx, vy, dphi)
    assert not solve[3]
    ths = solve[0]
    f_r = f_vy_ss(th_r, vx, vy, dphi, PAR)
    rates = {flag: c._theta_pr_rate(th, th_r, vx, vy, dphi, w1, a, w2, ref[1], target_rate, solve, f_r, flag)[0]
             for flag in (True, False)}
    ths_dot = _theta_star_rate_fd(target_fn, vx, vy, dphi, (w1, a, w2), ths, 0.95 * gains.theta_bar_p)
    tb2 = gains.theta_bar_p**2
    S, D = tb2 - th_r**2, ths * th_r - tb2
    R = (f_r - target_fn(vx, dphi)) / (th_r - ths)
    FF = -ths_dot * S / D
    FB = gains.K_r * (th_r - ths) * D - S * S * gains.K_v * R * (ref[1] - vy) / D
    k = math.exp(-gains.K_slow * abs(th - th_r))
    assert k < 0.6 and abs(FF) > 1e-3  # the two variants differ measurably here
    assert rates[True] == pytest.approx(k * (FF + FB), rel=1e-5, abs=1e-9)
    assert rates[False] == pytest.approx(FF + k * FB, rel=1e-5, abs=1e-9)
