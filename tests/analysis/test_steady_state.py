"""Steady-state lean: f_vy,ss against the closed form of eq (78), its Jacobian, and its inverse."""

import math

import numpy as np
import pytest

from cmd_env.analysis.steady_state import (
    A_ss_section,
    df_vy_ss_dtheta,
    eq78_closed_form,
    eq78_coefficients,
    f_vy_ss,
    newton_theta_ss,
    solve_theta_ss,
    theta_ss,
)
from cmd_env.errors import ConvergenceError, InfeasibleError, ParameterError
from cmd_env.model import CMDParams
from cmd_env.pfl import f_vy, scalar_pfl
from cmd_env.reports.paper_checks import eq78_closed_forms

PAR = CMDParams.paper()


# the hand derivation of the eq (78) coefficients (Rayleigh friction), documented in
# cmd_env/reports/paper_checks.py -- a second route to the numerical extraction
formula_coefficients = eq78_closed_forms


@pytest.fixture(params=["paper", "prototype"])
def par(request):
    return CMDParams.preset(request.param)


def test_numerical_coefficients_match_hand_derivation(par):
    num = eq78_coefficients(par)
    ref = formula_coefficients(par)
    for k, val in ref.items():
        assert num[k] == pytest.approx(val, rel=1e-10), k
    assert num["k_vxphi"] == pytest.approx(1.0, rel=1e-12)


def test_f_vy_ss_equals_eq78_closed_form(par):
    rng = np.random.default_rng(0)
    n = 200
    th = rng.uniform(-1.4, 1.4, n)
    vx, vy, dp = rng.normal(size=n), rng.normal(size=n), rng.normal(size=n) * 5
    coef = formula_coefficients(par)
    np.testing.assert_allclose(f_vy_ss(th, vx, vy, dp, par), eq78_closed_form(coef, th, vx, vy, dp),
                               rtol=1e-11, atol=1e-12)


def test_f_vy_with_pitch_rate_and_w3_equals_eq78(par):
    rng = np.random.default_rng(1)
    n = 100
    th = rng.uniform(-1.4, 1.4, n)
    vx, vy, dp, dth, w3 = (rng.normal(size=n) for _ in range(5))
    p = np.zeros((n, 4))
    p[:, 3] = th
    v = np.column_stack([vx, vy, dp, dth])
    w = np.column_stack([np.zeros(n), np.zeros(n), w3])
    coef = formula_coefficients(par)
    np.testing.assert_allclose(f_vy(p, v, w, par), eq78_closed_form(coef, th, vx, vy, dp, dth, w3),
                               rtol=1e-11, atol=1e-12)


def test_paper_printed_coefficients_where_the_model_agrees():
    """Eq (78)'s printed a, c, f, g, i are reproduced to their printed precision; b, d, e, h are
    not (see docs/baselines.md: the model has b = h + (I_py - I_pz)/(m_p h) = 0.187)."""
    num = eq78_coefficients(PAR)
    printed = dict(a=0.03, c=0.20, f=0.030, g=9.8, i=0.54)
    for k, val in printed.items():
        assert round(num[k], 2 if k != "g" else 1) == pytest.approx(val, abs=1e-12), (k, num[k])


def test_jacobian_is_exact(par):
    rng = np.random.default_rng(2)
    n = 50
    th = rng.uniform(-1.3, 1.3, n)
    vx, vy, dp = rng.normal(size=n), rng.normal(size=n), rng.normal(size=n) * 4
    d = df_vy_ss_dtheta(th, vx, vy, dp, par)
    c = formula_coefficients(par)
    s, co = np.sin(th), np.cos(th)
    N = s * (c["e"] * dp**2 - c["g"]) + c["h"] * vx * dp - c["d"] * vy
    dN = co * (c["e"] * dp**2 - c["g"])
    exact = -c["b"] * co * dp**2 + (dN * (co + c["i"]) + N * s) / (co + c["i"]) ** 2
    np.testing.assert_allclose(d, exact, rtol=1e-11, atol=1e-12)
    sp = scalar_pfl(par)
    for j in range(5):
        fv, dv = sp.f_ss_and_dtheta(th[j], vx[j], vy[j], dp[j])
        assert dv == pytest.approx(exact[j], rel=1e-11)
        assert fv == pytest.approx(f_vy_ss(th[j], vx[j], vy[j], dp[j], par), rel=1e-12, abs=1e-13)


@pytest.mark.parametrize("a", [-3.0, -0.5, 0.0, 0.7, 4.0])
def test_inverse_special_case_closed_form(a):
    """v_x = phi_dot = v_y = 0: -g sin(theta)/(cos(theta) + i) = a has the closed-form root
    theta = asin(-a i / sqrt(g^2 + a^2)) - atan2(a, g)."""
    c = formula_coefficients(PAR)
    exact = math.asin(-a * c["i"] / math.hypot(c["g"], a)) - math.atan2(a, c["g"])
    assert solve_theta_ss(a, 0.0, 0.0, 0.0, PAR) == pytest.approx(exact, abs=1e-12)
    assert theta_ss(a, 0.0, 0.0, 0.0, PAR) == pytest.approx(exact, abs=1e-12)
    th, dF, it = newton_theta_ss(a, 0.0, 0.0, 0.0, scalar_pfl(PAR), math.pi / 2, 0.3)
    assert th == pytest.approx(exact, abs=1e-12)
    assert dF < 0


def test_inverse_roundtrip_batched_and_scalar():
    rng = np.random.default_rng(3)
    n = 40
    vx, vy, dp = rng.uniform(-1, 1, n), rng.uniform(-1, 1, n), rng.uniform(-4, 4, n)
    target = rng.uniform(-1, 1, n)
    th = solve_theta_ss(target, vx, vy, dp, PAR)
    np.testing.assert_allclose(f_vy_ss(th, vx, vy, dp, PAR), target, atol=1e-10)
    for j in range(n):
        assert theta_ss(target[j], vx[j], vy[j], dp[j], PAR) == pytest.approx(th[j], abs=1e-11)
    # f_vy,ss is decreasing in theta_p over the bound (uniqueness, paper after eq 80)
    assert np.all(df_vy_ss_dtheta(th, vx, vy, dp, PAR) < 0)


def test_infeasible_outside_bound():
    with pytest.raises(InfeasibleError) as ei:
        solve_theta_ss(0.0, 3.0, 0.0, 10.0, PAR, bound=0.4)
    assert "eqs 79-80" in str(ei.value)
    # the root lies beyond -0.4 (a lean towards +b_y is needed): saturation side is -bound
    assert ei.value.saturated_theta == -0.4
    with pytest.raises(InfeasibleError):
        theta_ss(0.0, 3.0, 0.0, 10.0, PAR, bound=0.4)


def test_newton_failure_is_detected():
    with pytest.raises(ConvergenceError):
        solve_theta_ss(0.5, 1.0, 0.0, 3.0, PAR, max_iter=1, theta0=1.0)


def test_bad_bound():
    with pytest.raises(ParameterError):
        solve_theta_ss(0.0, 0.0, 0.0, 0.0, PAR, bound=2.0)


def test_A_ss_section_symmetry_and_nan():
    vx = np.linspace(-3, 3, 13)
    pd = np.linspace(-10, 10, 9)
    T = A_ss_section(vx, pd, PAR)
    assert T.shape == (9, 13)
    assert np.isnan(T[0, 0]) and np.isnan(T[-1, -1])  # |v_x phi_dot| = 30: outside A_ss
    assert T[4, 6] == 0.0
    fin = np.isfinite(T)
    # v_y = 0: theta(v_x, phi_dot) = theta(-v_x, -phi_dot) = -theta(-v_x, phi_dot)
    np.testing.assert_allclose(T[fin], T[::-1, ::-1][fin], atol=1e-12)
    np.testing.assert_allclose(T[fin], -T[:, ::-1][fin], atol=1e-12)
    np.testing.assert_allclose(f_vy_ss(T[fin], np.broadcast_to(vx, T.shape)[fin], 0.0,
                                       np.broadcast_to(pd[:, None], T.shape)[fin], PAR), 0.0, atol=1e-9)
