"""The paper's printed numbers (eq 78, P(x) singularity, Fig 3) against the model."""

import math

import numpy as np
import pytest

from cmd_env.analysis.steady_state import eq78_coefficients
from cmd_env.model import CMDParams
from cmd_env.reports.figures import fig3_data, square_wave
from cmd_env.reports.paper_checks import PAPER_EQ78, REQUIRED_EQ78, eq78_closed_forms


@pytest.mark.parametrize("k", REQUIRED_EQ78)
def test_eq78_coefficients_of_the_paper_preset_within_7_percent(k):
    c = eq78_coefficients(CMDParams.paper())
    assert c[k] == pytest.approx(PAPER_EQ78[k], rel=0.07)


def test_eq78_numerical_extraction_equals_closed_forms():
    """Two routes: coefficients read off the model vs our hand derivation."""
    for P in (CMDParams.paper(), CMDParams.prototype(), CMDParams.paper(m_p=20.0, h=1.0, I_p=(20.0, 21.0, 5.0))):
        num, cf = eq78_coefficients(P), eq78_closed_forms(P)
        for k in "abcdefghi":
            assert num[k] == pytest.approx(cf[k], rel=1e-9, abs=1e-12), k


def test_b_and_e_mismatch_is_the_pendulum_yaw_inertia_term():
    """The explanation in paper_checks.md: with I_py = I_pz the model gives the paper's b, e."""
    P = CMDParams.paper()
    P_eq = P.replace(I_p=(P.I_p[0], P.I_p[2], P.I_p[2]))
    c = eq78_coefficients(P_eq)
    assert c["b"] == pytest.approx(PAPER_EQ78["b"], rel=0.01)
    assert c["e"] == pytest.approx(PAPER_EQ78["e"], rel=0.03)
    assert eq78_coefficients(P)["b"] > 2 * PAPER_EQ78["b"]


def test_table1_interpretation_is_the_one_that_reproduces_eq78():
    """The alternatives of Table I (h_p = 0.0874; pitch inertia 0.0315 about the CoM or about B)
    miss i or c by more than 7 %; the chosen one does not."""
    P = CMDParams.paper()
    alt_h = eq78_closed_forms(P.replace(h=0.0874))
    alt_I_cm = eq78_closed_forms(P.replace(I_p=(0.0315, 0.0534, 0.0271)))
    alt_I_b = eq78_closed_forms(P.replace(I_p=(0.0315 - P.m_p * P.h**2, 0.0534, 0.0271)))
    assert abs(alt_h["i"] / 0.54 - 1) > 0.07
    assert abs(alt_I_cm["c"] / 0.20 - 1) > 0.07
    assert abs(alt_I_b["c"] / 0.20 - 1) > 0.07
    chosen = eq78_closed_forms(P)
    assert abs(chosen["i"] / 0.54 - 1) < 0.01 and abs(chosen["c"] / 0.20 - 1) < 0.01


def test_fig3_linear_subsystems_follow_w_to_1e_8():
    d = fig3_data(CMDParams.paper(), t_end=2.5, dt=1e-3)
    t, X, W = d["t"], d["x"], d["w"]
    integ = np.concatenate([[0.0], np.cumsum(W[:-1, 0]) * 1e-3])
    assert np.max(np.abs(X[:, [4, 6, 7]] - integ[:, None])) < 1e-8
    # triangles: v_x peaks at 1 m/s at t = 1 s and returns through 0 at t = 2 s
    assert X[1000, 4] == pytest.approx(1.0, abs=1e-9)
    assert abs(X[2000, 4]) < 1e-9
    # v_y is not linearised: it moves although nothing drives it directly
    assert abs(X[-1, 5]) > 0.5
    assert np.all(np.isfinite(d["tau"]))


def test_square_wave_is_zero_mean_and_switches_at_the_quarter_period():
    t = np.arange(0, 8, 1e-3)
    w = square_wave(t)
    assert abs(w.mean()) < 1e-3
    assert w[999] == 1 and w[1000] == -1 and w[3000] == 1


def test_p_singularity_is_arccos_minus_i():
    from cmd_env.pfl.core import singular_pitch

    for P in (CMDParams.paper(), CMDParams.prototype()):
        assert singular_pitch(P) == pytest.approx(math.acos(-eq78_closed_forms(P)["i"]), abs=1e-9)


# The check-paper command itself (report content, partial selections, determinism):
# tests/reports/test_determinism.py::test_partial_check_paper_never_overwrites_the_complete_report
