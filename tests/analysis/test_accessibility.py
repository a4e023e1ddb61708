"""Theorem 2 and eqs (45)-(50): accessibility dims 4, 7, 8; r = (3, 3, 0), k* = (2, 2, 2, 0)."""

import pytest

from cmd_env.analysis.accessibility import (
    distribution_dimensions,
    linearisation_indices,
    sample_states,
)
from cmd_env.model import CMDParams

CASES = {
    "paper": CMDParams.paper(),
    "prototype": CMDParams.prototype(),
    # the paper: "dim(Delta_3) = n even for the frictionless h_p = 0 case"
    "frictionless_h0": CMDParams.paper().frictionless().replace(h=0.0, h_zero_ok=True),
}


@pytest.mark.parametrize("name", list(CASES))
def test_accessibility_dimensions(name):
    d = distribution_dimensions(CASES[name], sample_states(8, seed=1))
    assert set(d["Delta_1"][0]) == {4}
    assert set(d["Delta_2"][0]) == {7}
    assert set(d["Delta_3"][0]) == {8}
    # the rank decisions have a clear gap to the tolerance (1e-8)
    assert d["Delta_3"][1] > 1e-6


@pytest.mark.parametrize("name", ["paper", "prototype"])
def test_feedback_linearisation_indices(name):
    d = distribution_dimensions(CASES[name], sample_states(8, seed=2))
    assert set(d["Q_0"][0]) == {3} and set(d["Q_1"][0]) == {6} and set(d["Qbar_1"][0]) == {8}
    idx = linearisation_indices({k: int(v[0][0]) for k, v in d.items()})
    assert idx == {"r": (3, 3, 0), "k_star": (2, 2, 2, 0), "n_lambda": 6}
