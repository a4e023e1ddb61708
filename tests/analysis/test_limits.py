"""cmd_env.analysis.limits: each limit against a known answer."""

import math

import control as ct
import numpy as np
import pytest
from scipy.linalg import solve_continuous_are

from cmd_env.analysis import limits as L
from cmd_env.errors import ParameterError
from cmd_env.evaluation import suites as S
from cmd_env.model import CMDParams
from cmd_env.model.linear import linearize


def _vy_block(p):
    A8, B8 = linearize(p)
    ix = [3, 5, 7]
    return A8[np.ix_(ix, ix)], B8[ix, 1][:, None], np.array([[0.0, 1.0, 0.0]])


def test_rate_limited_follower_matches_its_closed_form():
    # a step of d at t = 0 from rest, rate a: e_k = max(0, d - a dt (k + 1)); continuous limit d^3 / (3 a T)
    d, a, dt, n = 0.8, 2.0, 0.001, 5000
    r = np.full(n, d)
    e = [max(0.0, d - a * dt * (k + 1)) for k in range(n)]
    assert L.rate_limited_rms(r, 0.0, a, dt) == pytest.approx(math.sqrt(np.mean(np.square(e))), rel=1e-12)
    assert L.rate_limited_rms(r, 0.0, a, dt) ** 2 == pytest.approx(d ** 3 / (3 * a * n * dt), rel=0.01)
    # a settled follower sees a later step the same way; a reference it already holds costs nothing
    r2 = np.concatenate([np.zeros(1000), np.full(n, d)])
    assert L.rate_limited_rms(r2, 0.0, a, dt) ** 2 * len(r2) == pytest.approx(
        L.rate_limited_rms(r, 0.0, a, dt) ** 2 * n, rel=1e-12)
    assert L.rate_limited_rms(np.full(50, 0.3), 0.3, a, dt) == 0.0
    with pytest.raises(ParameterError, match="rate"):
        L.rate_limited_rms(r, 0.0, 0.0, dt)


def test_vy_zero_agrees_with_python_control_and_is_a_transmission_zero():
    p = CMDParams.paper()
    z = L.vy_rhp_zero(p)
    A, b, c = _vy_block(p)
    zc = [w.real for w in ct.ss(A, b, c, 0).zeros() if w.real > 0]
    assert len(zc) == 1 and z == pytest.approx(zc[0], rel=1e-8)
    # the Rosenbrock system matrix loses rank at z
    R = np.block([[z * np.eye(3) - A, -b], [c, np.zeros((1, 1))]])
    assert abs(np.linalg.det(R)) < 1e-8 * np.linalg.norm(R) ** 4
    assert z == pytest.approx(6.333, abs=1e-3)  # the paper robot (Table I)
    # a taller, heavier pendulum falls slower: its zero moves towards the origin
    assert L.vy_rhp_zero(CMDParams.paper(h=2 * p.h)) < z


def test_step_ise_is_the_cheap_control_limit_of_lqr():
    """2 d^2 / z is the infimum of the ISE: the LQR cost x0' P x0 of driving the v_y block from rest
    to the steady state of v_y = d, with output weight (v_y - d)^2 and input weight eps -> 0
    (scipy's CARE, an independent computation), converges to it from above."""
    p = CMDParams.paper()
    A, b, c = _vy_block(p)
    d = 0.5
    xss = np.linalg.solve(np.block([[A, b], [c, np.zeros((1, 1))]]), [0, 0, 0, d])[:3]
    costs = [float(xss @ solve_continuous_are(A, b, c.T @ c, np.array([[eps]])) @ xss) for eps in (1e-4, 1e-7, 1e-10)]
    lim = L.nmp_step_ise(d, L.vy_rhp_zero(p))
    assert costs[0] > costs[1] > costs[2] > lim
    assert costs[2] == pytest.approx(lim, rel=1e-3)


def test_body_velocity_limits_on_a_small_suite(tmp_path):
    f = tmp_path / "s.yaml"
    f.write_text("""
name: s
version: 1
grid_dt: 0.01
tasks:
  BodyVelocity:
    duration: 4.0
    tracking_scale: [0.5, 0.5, 2.0]
    scenarios:
      - id: a
        reference: [[0.0, 1.0, 0.5, 2.0], [2.0, 1.0, -0.5, 2.0]]
        init: {p: [0, 0, 0, 0], v: [0, 0, 0, 0]}
""")
    rows = L.body_velocity_limits(S.load(f), bound_scale=0.5)
    (r,) = rows
    z = L.vy_rhp_zero(CMDParams.paper())
    assert r["rms"][1] == pytest.approx(math.sqrt((2 * 0.25 + 2 * 1.0) / z / 4.0), rel=1e-12)
    # v_x: one step of 1 m/s at half the 2 m/s^2 bound; phi_dot: 2 rad/s at half of 4 rad/s^2
    t = np.arange(1, 401) * 0.01
    assert r["rms"][0] == pytest.approx(math.sqrt(np.mean(np.maximum(0, 1 - 1.0 * t) ** 2)), rel=1e-9)
    assert r["rms"][2] == pytest.approx(math.sqrt(np.mean(np.maximum(0, 2 - 2.0 * t) ** 2)), rel=1e-9)
    assert r["score"] == pytest.approx((r["rms"][0] / 0.5 + r["rms"][1] / 0.5 + r["rms"][2] / 2.0) / 3)
    with pytest.raises(ParameterError, match="bound_scale"):
        L.body_velocity_limits(S.load(f), bound_scale=0)


def test_cli_prints_the_standard_suites_limits(capsys):
    assert L.main(["--bound-scale", "1"]) == 0
    out = capsys.readouterr().out
    assert "z = 6.333 rad/s" in out and "| fig5 |" in out and "**IQM**" in out
