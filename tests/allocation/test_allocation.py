"""Torque allocation: minimum norm and the torque-limited QP of eq (29)."""

import numpy as np
import pytest

from cmd_env.allocation import allocate, allocate_qp, min_feasible_tau_bar, min_norm
from cmd_env.errors import InfeasibleError, ParameterError
from cmd_env.model import CMDParams

PAR = CMDParams.paper()


def _null(params):
    """Unit basis of the null space of Lambda (n_w - 3 columns)."""
    return np.linalg.svd(params.Lambda)[2][3:].T


def _exact_1d(u, tb, params):
    """n_w = 4: the feasible set is the segment tau0 + s n; min ||tau|| is at clip(0, s_lo, s_hi)
    because tau0 = Lambda^+ u is orthogonal to n."""
    tau0 = params.Lambda_pinv @ u
    n = _null(params)[:, 0]
    lo, hi = -np.inf, np.inf
    for t0, ni in zip(tau0, n):
        a, b = sorted(((-tb - t0) / ni, (tb - t0) / ni))
        lo, hi = max(lo, a), min(hi, b)
    assert lo <= hi
    return tau0 + np.clip(0.0, lo, hi) * n


def test_min_norm_is_pinv_and_reproduces_u():
    rng = np.random.default_rng(0)
    u = rng.normal(size=(20, 3))
    tau = min_norm(u, PAR)
    np.testing.assert_allclose(tau @ PAR.Lambda.T, u, atol=1e-12)
    np.testing.assert_allclose(tau @ _null(PAR), 0.0, atol=1e-13)


def test_qp_equals_pinv_when_bound_inactive():
    u = np.array([0.5, -1.0, 0.05])
    tau0 = PAR.Lambda_pinv @ u
    tb = 2 * np.max(np.abs(tau0))
    np.testing.assert_allclose(allocate_qp(u, PAR, tb), tau0, atol=1e-12)


@pytest.mark.parametrize("u", [np.array([1.0, 2.0, 0.3]), np.array([-2.0, 0.5, -0.2]), np.array([3.0, -1.0, 0.4])])
def test_qp_active_bound_known_answer(u):
    tmin = min_feasible_tau_bar(u, PAR)
    tau0 = PAR.Lambda_pinv @ u
    tb = 0.5 * (tmin + np.max(np.abs(tau0)))  # feasible, but the bound is active
    assert tmin < tb < np.max(np.abs(tau0))
    tau = allocate_qp(u, PAR, tb)
    assert np.max(np.abs(tau)) <= tb + 1e-9
    np.testing.assert_allclose(PAR.Lambda @ tau, u, atol=1e-9)
    np.testing.assert_allclose(tau, _exact_1d(u, tb, PAR), atol=1e-9)


def test_qp_optimal_against_scipy_five_wheels():
    from scipy.optimize import minimize

    par = CMDParams.paper(l=(-0.11, -0.05, 0.0, 0.06, 0.12), alpha=(0.7, -0.8, 0.6, -0.75, 0.9))
    u = np.array([2.0, 1.5, 0.4])
    tmin = min_feasible_tau_bar(u, par)
    tau0 = par.Lambda_pinv @ u
    tb = 0.5 * (tmin + np.max(np.abs(tau0)))
    tau = allocate_qp(u, par, tb)
    ref = minimize(lambda x: x @ x, tau0, jac=lambda x: 2 * x, method="SLSQP",
                   constraints=[{"type": "eq", "fun": lambda x: par.Lambda @ x - u, "jac": lambda x: par.Lambda}],
                   bounds=[(-tb, tb)] * par.n_w, options={"ftol": 1e-15, "maxiter": 500})
    assert ref.success
    assert tau @ tau <= ref.fun * (1 + 1e-7)
    np.testing.assert_allclose(tau, ref.x, atol=1e-6)
    np.testing.assert_allclose(par.Lambda @ tau, u, atol=1e-9)
    assert np.max(np.abs(tau)) <= tb + 1e-9


def test_min_feasible_tau_bar_known_answer():
    """n_w = 4: min over s of max_i |tau0_i + s n_i| by dense search."""
    u = np.array([1.0, 2.0, 0.3])
    tau0 = PAR.Lambda_pinv @ u
    n = _null(PAR)[:, 0]
    s = np.linspace(-0.2, 0.2, 400001)
    brute = np.min(np.max(np.abs(tau0[None, :] + s[:, None] * n[None, :]), axis=1))
    assert min_feasible_tau_bar(u, PAR) == pytest.approx(brute, rel=1e-6)


def test_infeasible_raises_with_numbers():
    u = np.array([1.0, 2.0, 0.3])
    tmin = min_feasible_tau_bar(u, PAR)
    with pytest.raises(InfeasibleError) as ei:
        allocate_qp(u, PAR, 0.9 * tmin)
    msg = str(ei.value)
    assert "tau_bar" in msg and "u=" in msg and f"{tmin:.6g}" in msg
    # just feasible works
    tau = allocate_qp(u, PAR, tmin * (1 + 1e-9))
    np.testing.assert_allclose(PAR.Lambda @ tau, u, atol=1e-8)


def test_batched_and_dispatch():
    u = np.array([[0.1, 0.2, 0.0], [1.0, 2.0, 0.3]])
    out = allocate(u, PAR, tau_bar=0.05)
    assert out.shape == (2, 4)
    np.testing.assert_allclose(out @ PAR.Lambda.T, u, atol=1e-9)
    np.testing.assert_allclose(allocate(u, PAR), min_norm(u, PAR))


@pytest.mark.parametrize("tb", [0.0, -1.0, np.nan, "x"])
def test_bad_tau_bar(tb):
    with pytest.raises(ParameterError):
        allocate_qp(np.array([1.0, 0.0, 0.0]), PAR, tb)


def test_nonfinite_u():
    with pytest.raises(InfeasibleError):
        allocate_qp(np.array([np.nan, 0.0, 0.0]), PAR, 1.0)
