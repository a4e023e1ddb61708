"""The reference-path generator: derivatives against finite differences, smooth start at rest,
and each path's defining geometry."""

from __future__ import annotations

import numpy as np
import pytest

from cmd_env.envs import trajectories as trj


def _eval(name, A, w, W, t, ramp=2.0):
    n = len(t)
    code = np.full(n, trj.PATH_CODES[name])
    return trj.evaluate(code, np.full(n, A), np.full(n, w), np.full(n, W), t, ramp)


@pytest.mark.parametrize("name", trj.PATHS)
def test_derivatives_match_central_differences(name):
    A, w, W = (0.3, 2 * np.pi / 10.0, 1.5) if name == "gap" else (0.6, 2 * np.pi / 8.0, 2.0)
    t = np.linspace(0.05, 19.0, 1500)
    h = 1e-5
    pos, vel, acc = _eval(name, A, w, W, t)
    pp, vp, _ = _eval(name, A, w, W, t + h)
    pm, vm, _ = _eval(name, A, w, W, t - h)
    np.testing.assert_allclose(vel, (pp - pm) / (2 * h), atol=2e-6)
    # atol: one-sided C2 points (the gap turns start/end) give an O(h S''') difference error
    np.testing.assert_allclose(acc, (vp - vm) / (2 * h), atol=2e-4)


@pytest.mark.parametrize("name", trj.PATHS)
def test_starts_at_rest_at_the_origin(name):
    pos, vel, acc = _eval(name, 0.5, 1.0, 1.0 if name != "gap" else 0.5, np.array([0.0]))
    np.testing.assert_allclose(pos, 0, atol=1e-15)
    np.testing.assert_allclose(vel, 0, atol=1e-15)
    np.testing.assert_allclose(acc, 0, atol=1e-15)


def test_time_warp_is_c2_at_the_ramp_end():
    T = 2.0
    s0, sd0, sdd0 = trj.time_warp(np.array([T - 1e-9]), T)
    s1, sd1, sdd1 = trj.time_warp(np.array([T + 1e-9]), T)
    assert s0[0] == pytest.approx(s1[0], abs=1e-8) and sd0[0] == pytest.approx(1.0, abs=1e-8)
    assert sdd0[0] == pytest.approx(0.0, abs=1e-8) and sdd1[0] == 0.0


def test_path_geometry():
    t = np.linspace(3.0, 30.0, 2000)  # after the ramp
    R = 0.7
    pos, vel, _ = _eval("circle", R, 0.8, 0.0, t)
    np.testing.assert_allclose(np.hypot(pos[:, 0], pos[:, 1] - R), R, rtol=1e-12)
    np.testing.assert_allclose(pos[:, 2], 0)  # constant heading: holonomic circle
    np.testing.assert_allclose(np.hypot(vel[:, 0], vel[:, 1]), R * 0.8, rtol=1e-12)
    pos, _, _ = _eval("sideways", 0.5, 0.8, 0.0, t)
    np.testing.assert_allclose(pos[:, 1:], 0)  # along the axle b_x = e_x only
    assert pos[:, 0].max() == pytest.approx(0.5, rel=1e-3)
    pos, _, _ = _eval("figure8", 0.6, 0.5, 0.0, t)
    # lemniscate of Gerono: y^2 = x^2 (1 - x^2/A^2) / ... -> (2y/A)^2 = (2x/A)^2 (1 - (x/A)^2)
    x, y = pos[:, 0] / 0.6, pos[:, 1] / 0.6
    np.testing.assert_allclose((2 * y) ** 2, 4 * x**2 * (1 - x**2), atol=1e-12)
    _, vel, _ = _eval("pirouette", 0.3, 0.6, 2.5, t)
    np.testing.assert_allclose(vel[:, 2], 2.5)  # spinning at W while translating


def test_gap_turns_the_axle_into_the_travel_direction():
    period = 10.0
    v, turn = 0.3, 1.5
    t = np.linspace(0, 40, 4001)
    pos, vel, _ = _eval("gap", v, 2 * np.pi / period, turn, t)
    s, _, _ = trj.time_warp(t, 2.0)
    tau = np.mod(s, period)
    a, b = 0.2 * period, 0.2 * period + turn + 0.3 * period
    inside = (tau > a + turn) & (tau < b)
    outside = (tau < a) | (tau > b + turn)
    np.testing.assert_allclose(pos[inside, 2], np.pi / 2, atol=1e-12)  # b_x along e_y: sideways
    np.testing.assert_allclose(pos[outside, 2], 0, atol=1e-12)
    np.testing.assert_allclose(pos[t > 2.0, 0], 0)
    np.testing.assert_allclose(vel[t > 2.0, 1], v)
