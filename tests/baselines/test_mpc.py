"""The CasADi instantiation of the generated model equals ``cmd_env.model.rhs`` / ``rk4_step``."""

import numpy as np
import pytest

ca = pytest.importorskip("casadi", reason="casadi is a dependency of cmd-bench (pip install casadi)")

from cmd_env.errors import ParameterError  # noqa: E402
from cmd_env.model import CMDParams, rhs, rk4_step  # noqa: E402
from cmd_env.model.casadi_model import rhs_function, rk4_function  # noqa: E402


def _random_design(rng, n):
    """A random valid, asymmetric n-wheel CMD."""
    while True:
        alpha = rng.uniform(0.3, 1.2, n) * rng.choice([-1, 1], n)
        lv = np.sort(rng.uniform(-0.2, 0.2, n))
        try:
            return CMDParams.paper(alpha=tuple(alpha), l=tuple(lv), name=f"random{n}")
        except ParameterError:
            continue


DESIGNS = [CMDParams.paper(), CMDParams.prototype(), CMDParams.paper(friction="eq23"),
           _random_design(np.random.default_rng(1), 3), _random_design(np.random.default_rng(2), 5)]


@pytest.mark.parametrize("params", DESIGNS, ids=lambda p: f"{p.name}-{p.friction}-{p.n_w}w")
@pytest.mark.parametrize("sym", ["SX", "MX"])
def test_casadi_rhs_equals_model_rhs(params, sym):
    rng = np.random.default_rng(7)
    f = rhs_function(params, sym)
    for _ in range(25):
        x = rng.normal(size=8) * np.array([3, 3, 4, 0.5, 2, 2, 5, 3])
        tau = rng.uniform(-2, 2, params.n_w)
        pd, vd = rhs(x[:4], x[4:], tau, params)
        got = np.asarray(f(x, tau)).ravel()
        np.testing.assert_allclose(got, np.concatenate([pd, vd]), rtol=1e-10, atol=1e-10)


@pytest.mark.parametrize("params", DESIGNS[:2], ids=lambda p: p.name)
def test_casadi_rk4_equals_model_rk4_step(params):
    rng = np.random.default_rng(3)
    F = rk4_function(rhs_function(params), 0.02, 4)
    for _ in range(10):
        x = rng.normal(size=8) * 0.5
        tau = rng.uniform(-1, 1, params.n_w)
        p, v = rk4_step(x[:4], x[4:], tau, params, 0.02, 4)
        np.testing.assert_allclose(np.asarray(F(x, tau)).ravel(), np.concatenate([p, v]), rtol=1e-10, atol=1e-10)
