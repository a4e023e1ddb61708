"""Internal dynamics (eqs 63-72) against the closed loop: a second route by differentiation."""

import numpy as np
import pytest

from cmd_env.model import CMDParams, rk4_integrate
from cmd_env.pfl import closed_loop_rhs, state_transform
from cmd_env.pfl.internal_dynamics import dg_tilde6_dtheta, z6_dot, z_dynamics


@pytest.mark.parametrize("params", [CMDParams.paper(), CMDParams.prototype(friction="author")], ids=lambda p: p.name)
def test_z_dynamics_match_time_derivative_of_T_along_closed_loop(params):
    rng = np.random.default_rng(0)
    x0 = np.array([0.1, -0.2, 0.3, 0.4, 0.5, -0.3, 1.5, -1.2])
    w = rng.normal(size=3)
    dt = 1e-4
    _, X = rk4_integrate(lambda _t, x: closed_loop_rhs(x, w, params), x0, dt, 200)
    Z = state_transform(X, params)
    zdot_fd = (Z[2:] - Z[:-2]) / (2 * dt)
    zdot = z_dynamics(Z[1:-1], w, params)
    np.testing.assert_allclose(zdot, zdot_fd, rtol=1e-6, atol=1e-6)


def test_input_cancels_from_z6_and_chain_rule_factor_matters():
    P = CMDParams.paper()
    x = np.array([0, 0, 0, 0.5, 0.4, 0.2, 1.0, 2.5])
    a = z6_dot(x, P, np.zeros(3))
    b = z6_dot(x, P, np.array([1.0, -2.0, 3.0]))
    assert a == pytest.approx(b, abs=1e-12)
    # without the theta_p_dot factor (the paper's eq 70 as printed) the result differs
    dg = dg_tilde6_dtheta(0.5, P)
    printed = a + x[7] * dg @ x[[4, 6, 7]] - dg @ x[[4, 6, 7]]
    assert abs(printed - a) > 1e-3


def test_dg_tilde6_against_central_difference():
    from cmd_env.pfl import g_tilde6

    P = CMDParams.paper()
    eps = 1e-6
    for th in (-1.0, 0.0, 0.7):
        def g(t):
            return g_tilde6(np.array([0, 0, 0, t]), np.zeros(4), P)
        np.testing.assert_allclose(dg_tilde6_dtheta(th, P), (g(th + eps) - g(th - eps)) / (2 * eps), atol=1e-7)
