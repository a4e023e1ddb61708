"""Closed-loop tests of the paper's backstepping controllers on the analytic model."""

import math

import numpy as np
import pytest

from baselines.backstepping import BodyVelocityController, InertialVelocityController, PositionController
from baselines.config import BodyVelocityGains, InertialVelocityGains, PositionGains
from baselines.simulate import inertial_velocities, settling_time, simulate
from cmd_env.analysis.steady_state import theta_ss
from cmd_env.errors import InfeasibleError, ParameterError, StateShapeError
from cmd_env.model import CMDParams

PAR = CMDParams.paper()
FIG5 = BodyVelocityGains(theta_bar_p=0.6, w_bar_1=2.0, w_bar_2=4.0)
FIG7 = InertialVelocityGains(theta_bar_p=0.4, v_bar_xf=2.0, w_bar_2=4.0)
FIG11_V = InertialVelocityGains(theta_bar_p=0.6, v_bar_xf=3.0, w_bar_2=15.0)


def _constraints_held(r, g, w1_key="w1"):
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
    """At the steady state theta_pr == theta* exactly: the third term uses f'(theta*)."""
    ref = (0.5, 0.0, 0.0)
    c = BodyVelocityController(PAR, FIG5, ref)
    th = theta_ss(0.0, *ref, PAR)
    x = np.zeros(8)
    x[3], x[4] = th, 0.5
    c.reset(x, theta_pr0=th)
    c._theta_star = th
    tau = c.control(x, ref)
    assert np.all(np.isfinite(tau))
    assert c.last["theta_star"] == pytest.approx(th, abs=1e-12)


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
