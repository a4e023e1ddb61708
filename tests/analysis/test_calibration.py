"""k_vr calibration against the author's trajectories (fixture from tests/data)."""

import pathlib

import numpy as np
import pytest

from cmd_env.analysis.calibration import calibrate_k_vr
from cmd_env.errors import InfeasibleError
from cmd_env.model import CMDParams, friction_matrix

D = np.load(pathlib.Path(__file__).parents[1] / "data" / "watson_invdyn.npz")
ALL = np.vstack([D[k] for k in D.files])


def _fit(params, d=ALL):
    return calibrate_k_vr(d[:, :4], d[:, 4:8], d[:, 8:12], d[:, 12:], params)


def test_author_friction_model_recovers_the_published_k_vr():
    """The author generated the data with k_vr = 1.01e-4: the fit must find it."""
    k, rms = _fit(CMDParams.prototype(friction="author", k_vr=5e-4))
    assert k == pytest.approx(1.01e-4, rel=2e-3)
    assert rms < 0.01


def test_rayleigh_calibration_matches_the_authors_vx_damping():
    P = CMDParams.prototype()
    k, _ = _fit(P)
    assert k < P.k_vr / 3  # the default k_vr over-damps v_x by ~4x in the Rayleigh model
    damp = -friction_matrix(P.replace(k_vr=k))[0, 0]
    assert damp == pytest.approx(-friction_matrix(P.replace(friction="author"))[0, 0], rel=1e-3)


def test_no_vx_motion_is_reported():
    d = D["forward_back"]  # pure v_y motion
    with pytest.raises(InfeasibleError, match="no v_x motion"):
        _fit(CMDParams.prototype(), d)
