"""Theorem 1 (eqs 30-32): Kalman rank 8 for the CMD, 6 for omni wheels; two routes agree."""

import numpy as np
import pytest

from cmd_env.analysis.controllability import (
    controllability_report,
    kalman_rank,
    omniwheel_variant,
    pbh_rank_deficiency,
)
from cmd_env.model import CMDParams


@pytest.mark.parametrize("params", [CMDParams.paper(), CMDParams.prototype()], ids=lambda p: p.name)
def test_cmd_is_controllable_at_upright_equilibrium(params):
    r = controllability_report(params)
    assert r["kalman_rank"] == 8
    assert r["pbh_uncontrollable_modes"] == 0
    # upright: one unstable real pole (the pendulum); hanging: no pole in the right half plane
    assert np.sum(r["eigenvalues_upright"].real > 1e-6) == 1
    assert np.max(r["eigenvalues_hanging"].real) <= 1e-9


@pytest.mark.parametrize("params", [CMDParams.paper(), CMDParams.prototype()], ids=lambda p: p.name)
def test_omniwheel_variant_loses_the_axle_direction(params):
    r = controllability_report(params)
    assert r["kalman_rank_omniwheel"] == 6
    assert r["pbh_uncontrollable_modes_omniwheel"] == 2
    assert np.linalg.matrix_rank(omniwheel_variant(params).Lambda, tol=1e-9) == 2


def test_rank_functions_on_textbook_systems():
    """Double integrator (controllable) and two decoupled integrators with one input."""
    A = np.array([[0.0, 1.0], [0.0, 0.0]])
    assert kalman_rank(A, np.array([[0.0], [1.0]])) == 2
    assert pbh_rank_deficiency(A, np.array([[0.0], [1.0]])) == 0
    A2 = np.diag([-1.0, -2.0])
    assert kalman_rank(A2, np.array([[1.0], [0.0]])) == 1
    assert pbh_rank_deficiency(A2, np.array([[1.0], [0.0]])) == 1
