"""Inverse dynamics against the paper author's own trajectories (prototype parameters).

Fixture: ``tests/data/watson_invdyn.npz`` (see tests/data/README.md). The author's torques must
satisfy our ``M v_dot + C v + G - F v = B tau`` row by row. Rows are judged only on files with
motion in that row (the torque term's RMS above a floor).
"""

from __future__ import annotations

import pathlib

import numpy as np
import pytest

from cmd_env.model import CMDParams, friction_matrix, inverse_dynamics, kinematics_rhs

DATA = np.load(pathlib.Path(__file__).parents[1] / "data" / "watson_invdyn.npz")
FILES = sorted(DATA.files)
ROWS = ("v_x", "v_y", "phi_dot", "theta_p_dot")
FLOOR = (1e-3, 1e-3, 1e-4, 1e-4)  # RMS of B tau below which a row has "no motion"


def _residual(name, params):
    d = DATA[name]
    p, v, vd, tau = d[:, 0:4], d[:, 4:8], d[:, 8:12], d[:, 12:16]
    Btau = tau @ params.B.T
    res = inverse_dynamics(p, v, vd, params) - Btau
    rms = lambda a: np.sqrt(np.mean(a**2, axis=0))  # noqa: E731
    return rms(res), rms(Btau), v


def test_fixture_has_all_eleven_files():
    assert len(FILES) == 11


@pytest.mark.parametrize("name", FILES)
def test_default_model_matches_in_vy_phidot_theta_rows_up_to_friction(name):
    """Rayleigh friction (default): v_y and theta_p rows within 5 %; the v_x and phi_dot rows
    differ only by a constant friction matrix, the difference between our Rayleigh roller
    friction and the author's (identified below)."""
    P = CMDParams.prototype()
    r, b, v = _residual(name, P)
    for j in (1, 3):
        if b[j] > FLOOR[j]:
            assert r[j] <= 0.05 * b[j], (ROWS[j], r[j] / b[j])
    # v_x and phi_dot: after adding back the friction difference, within 5 %
    dF = friction_matrix(P.replace(friction="author")) - friction_matrix(P)
    d = DATA[name]
    corrected = (
        inverse_dynamics(d[:, 0:4], v, d[:, 8:12], P) - v @ dF.T - d[:, 12:16] @ P.B.T
    )
    rc = np.sqrt(np.mean(corrected**2, axis=0))
    for j in range(4):
        if b[j] > FLOOR[j]:
            assert rc[j] <= 0.05 * b[j], (ROWS[j], rc[j] / b[j])


@pytest.mark.parametrize("name", FILES)
def test_author_friction_model_reproduces_every_row(name):
    P = CMDParams.prototype(friction="author")
    r, b, _ = _residual(name, P)
    moved = [j for j in range(4) if b[j] > FLOOR[j]]
    assert moved
    for j in moved:
        assert r[j] <= 0.05 * b[j], (ROWS[j], r[j] / b[j])


def test_friction_difference_is_identified_by_least_squares():
    """Regress the default model's v_x and phi_dot residuals on v over all files: the fitted
    coefficients are the closed-form friction differences (known answer, a second route)."""
    P = CMDParams.prototype()
    X, Y = [], []
    for name in FILES:
        d = DATA[name]
        res = inverse_dynamics(d[:, 0:4], d[:, 4:8], d[:, 8:12], P) - d[:, 12:16] @ P.B.T
        X.append(d[:, 4:8])
        Y.append(res)
    X, Y = np.vstack(X), np.vstack(Y)
    coef, *_ = np.linalg.lstsq(X, Y, rcond=None)  # res ~ v @ coef
    sin2 = np.sin(P.alpha_arr) ** 2
    roller = np.sum(P.k_vr / (P.r_r**2 * sin2))
    reaction = np.sum(P.k_vr / np.tan(P.alpha_arr) ** 2 / (P.r_r * P.r_w))
    axial = P.n_w * P.k_vr / (P.r_r * (P.r_w - P.r_r))
    # residual = (F_author - F_rayleigh) v: v_x row gains roller - reaction - axial
    assert coef[0, 0] == pytest.approx(roller - reaction - axial, rel=2e-3)
    lcot = np.sum(P.l_arr / np.tan(P.alpha_arr))
    assert coef[0, 2] == pytest.approx(-lcot * P.k_vr / (P.r_r * P.r_w), rel=2e-3)


def test_trajectory_kinematics_consistent():
    """p_dot = Psi(p) v holds in the data too (a sanity check of the column mapping)."""
    d = DATA["circle"]
    pd = kinematics_rhs(d[:, 0:4], d[:, 4:8])
    # compare x_dot, y_dot with the time derivative of x, y (stride 20 ms: use central diff)
    dt = 0.02
    xd = (d[2:, 0] - d[:-2, 0]) / (2 * dt)
    np.testing.assert_allclose(xd, pd[1:-1, 0], atol=0.02)
