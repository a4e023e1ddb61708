"""Kinematics: closed-form wheel and roller rates, round trips, batching, shape errors.

Known answers: eq (8) with the sign of cmd_env.model.params --
``theta_i_dot = -(v_x cot(alpha_i) + v_y + l_i phi_dot) / r_w`` -- and
``Omega_i_dot = v_x / (r_r sin(alpha_i))``; and, as a second, geometric implementation, the
no-slip condition itself: the velocity of each roller's ground contact point, built here from
rigid-body kinematics, must vanish.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from cmd_env.errors import StateShapeError
from cmd_env.model import (
    CMDParams,
    body_to_inertial,
    forward_kinematics,
    inertial_to_body,
    inverse_kinematics,
    roller_rates,
)
from cmd_env.model.kinematics import inertial_inverse_kinematics


def random_design(n_w: int, seed: int) -> CMDParams:
    rng = np.random.default_rng(seed)
    l = np.sort(rng.uniform(-0.25, 0.25, n_w))
    alpha = rng.choice([-1.0, 1.0], n_w) * np.radians(rng.uniform(20.0, 70.0, n_w))
    alpha[0], alpha[1] = abs(alpha[0]), -abs(alpha[1])
    return CMDParams.paper(l=tuple(l), alpha=tuple(alpha), r_w=0.04, r_r=0.007)


DESIGNS = [
    pytest.param(lambda: CMDParams.paper(), id="paper"),
    pytest.param(lambda: CMDParams.prototype(), id="prototype"),
    pytest.param(lambda: random_design(3, 0), id="rand3"),
    pytest.param(lambda: random_design(5, 1), id="rand5"),
    pytest.param(lambda: random_design(6, 2), id="rand6"),
]


@pytest.fixture(params=DESIGNS)
def params(request) -> CMDParams:
    return request.param()


# ------------------------------------------------------------------ closed forms


def test_pure_forward_motion_turns_every_wheel_at_minus_one_over_rw(params):
    rates = inverse_kinematics([0.0, 1.0, 0.0], params)
    np.testing.assert_allclose(rates, np.full(params.n_w, -1.0 / params.r_w), rtol=1e-14)


def test_pure_axial_motion_gives_minus_cot_alpha_over_rw(params):
    rates = inverse_kinematics([1.0, 0.0, 0.0], params)
    expected = np.array([-1.0 / (math.tan(a) * params.r_w) for a in params.alpha])
    np.testing.assert_allclose(rates, expected, rtol=1e-14)


def test_pure_yaw_gives_minus_l_over_rw(params):
    rates = inverse_kinematics([0.0, 0.0, 1.0], params)
    expected = np.array([-li / params.r_w for li in params.l])
    np.testing.assert_allclose(rates, expected, rtol=1e-14, atol=0)


def test_superposition_matches_eq8(params):
    rng = np.random.default_rng(7)
    v = rng.normal(size=3)
    expected = [
        -(v[0] / math.tan(a) + v[1] + li * v[2]) / params.r_w
        for a, li in zip(params.alpha, params.l)
    ]
    np.testing.assert_allclose(inverse_kinematics(v, params), expected, rtol=1e-13)


def test_paper_prototype_numbers():
    """45-degree rollers, r_w = 0.030: v_x = 1 m/s spins the wheels at -+33.33 rad/s."""
    p = CMDParams.paper()
    np.testing.assert_allclose(
        inverse_kinematics([1.0, 0.0, 0.0], p), [-100 / 3, 100 / 3, -100 / 3, 100 / 3], rtol=1e-13
    )
    np.testing.assert_allclose(
        inverse_kinematics([0.0, 0.0, 1.0], p), [3.5, 2.1, -2.1, -3.5], rtol=1e-13
    )


def test_roller_rates_closed_form(params):
    rng = np.random.default_rng(3)
    for v in rng.normal(size=(5, 3)):
        expected = [v[0] / (params.r_r * math.sin(a)) for a in params.alpha]
        np.testing.assert_allclose(roller_rates(v, params), expected, rtol=1e-13)
    # rollers do not spin for pure forward motion or pure yaw
    np.testing.assert_array_equal(roller_rates([0.0, 2.0, -3.0], params), np.zeros(params.n_w))


def test_contact_points_do_not_slip(params):
    """Second implementation: rigid-body velocity of each roller's ground contact point is 0.

    Wheel i's centre moves with (v_x, v_y + l_i phi_dot) in B. Its spin theta_i_dot about b_x
    moves the contact point (at -r_w b_z) by r_w theta_i_dot b_y. The roller spin Omega_i about
    r_i = (cos a, sin a, 0) moves its contact point (at -r_r b_z from the roller axis) by
    -r_r Omega_i (r_i x b_z) = r_r Omega_i (-sin a, cos a).
    """
    rng = np.random.default_rng(11)
    v = rng.normal(size=(20, 3))
    th = inverse_kinematics(v, params)
    om = roller_rates(v, params)
    a = np.asarray(params.alpha)
    l = np.asarray(params.l)
    cx = v[:, :1] + params.r_r * om * (-np.sin(a))
    cy = v[:, 1:2] + l * v[:, 2:3] + params.r_w * th + params.r_r * om * np.cos(a)
    np.testing.assert_allclose(cx, 0.0, atol=1e-12)
    np.testing.assert_allclose(cy, 0.0, atol=1e-12)


# ------------------------------------------------------------------ round trips and batches


@pytest.mark.parametrize("batch", [(), (1,), (17,), (4, 6), (2, 3, 5)])
def test_forward_inverts_inverse_on_batches(params, batch):
    rng = np.random.default_rng(len(batch) + params.n_w)
    v = rng.normal(scale=2.0, size=batch + (3,))
    w = inverse_kinematics(v, params)
    assert w.shape == batch + (params.n_w,)
    back = forward_kinematics(w, params)
    assert back.shape == batch + (3,)
    np.testing.assert_allclose(back, v, rtol=0, atol=1e-12)
    om = roller_rates(v, params)
    assert om.shape == batch + (params.n_w,)


@pytest.mark.parametrize("make", [d for d in DESIGNS if d.id != "rand3"])
def test_forward_kinematics_is_least_squares_for_inconsistent_rates(make):
    """With slip (wheel rates off the range of J) forward kinematics solves J v ~= w by LSQ.

    (Only n_w > 3: with three wheels J is square and every wheel-rate vector is consistent.)
    """
    params = make()
    assert params.n_w > 3
    rng = np.random.default_rng(5)
    w = rng.normal(size=params.n_w) * 30.0
    v = forward_kinematics(w, params)
    J = params.kinematic_matrix
    residual = J @ v - w
    assert np.linalg.norm(residual) > 1e-6  # really inconsistent
    np.testing.assert_allclose(J.T @ residual, 0.0, atol=1e-9)  # normal equations


def test_three_wheel_forward_kinematics_is_the_exact_inverse():
    p = random_design(3, 4)
    w = np.random.default_rng(0).normal(size=(8, 3)) * 20.0
    np.testing.assert_allclose(inverse_kinematics(forward_kinematics(w, p), p), w, atol=1e-10)


@pytest.mark.parametrize("batch", [(), (9,), (3, 4)])
def test_inertial_body_round_trip(batch):
    rng = np.random.default_rng(2)
    phi = rng.uniform(-10, 10, size=batch)
    vx, vy = rng.normal(size=batch), rng.normal(size=batch)
    xd, yd = body_to_inertial(phi, vx, vy)
    assert np.shape(xd) == batch and np.shape(yd) == batch
    np.testing.assert_allclose(np.hypot(xd, yd), np.hypot(vx, vy), rtol=1e-13)
    bx, by = inertial_to_body(phi, xd, yd)
    np.testing.assert_allclose(bx, vx, atol=1e-13)
    np.testing.assert_allclose(by, vy, atol=1e-13)


def test_body_to_inertial_known_headings():
    # heading 0: B coincides with E
    np.testing.assert_allclose(body_to_inertial(0.0, 1.0, 2.0), (1.0, 2.0), atol=1e-15)
    # heading +90 deg about e_z: b_x -> e_y, b_y -> -e_x
    np.testing.assert_allclose(body_to_inertial(math.pi / 2, 1.0, 0.0), (0.0, 1.0), atol=1e-15)
    np.testing.assert_allclose(body_to_inertial(math.pi / 2, 0.0, 1.0), (-1.0, 0.0), atol=1e-15)
    np.testing.assert_allclose(inertial_to_body(math.pi / 2, 0.0, 1.0), (1.0, 0.0), atol=1e-15)


def test_inertial_inverse_kinematics_rotates_into_the_body_frame():
    p = CMDParams.paper()
    # heading +90 deg: moving along e_y is moving along b_x
    np.testing.assert_allclose(
        inertial_inverse_kinematics(math.pi / 2, [0.0, 1.0, 0.5], p),
        inverse_kinematics([1.0, 0.0, 0.5], p),
        atol=1e-12,
    )
    rng = np.random.default_rng(9)
    phi = rng.uniform(-4, 4, size=6)
    vel = rng.normal(size=(6, 3))
    vx, vy = inertial_to_body(phi, vel[:, 0], vel[:, 1])
    np.testing.assert_allclose(
        inertial_inverse_kinematics(phi, vel, p),
        inverse_kinematics(np.stack([vx, vy, vel[:, 2]], -1), p),
        atol=1e-12,
    )


# ------------------------------------------------------------------ shape errors


@pytest.mark.parametrize("bad", [np.zeros(2), np.zeros(4), np.zeros((5, 4)), 1.0, np.zeros((3, 0))])
def test_inverse_kinematics_wrong_shape(bad):
    with pytest.raises(StateShapeError, match="body_vel") as info:
        inverse_kinematics(bad, CMDParams.paper())
    assert isinstance(info.value, ValueError)
    assert "(..., 3)" in str(info.value)


@pytest.mark.parametrize("bad", [np.zeros(2), np.zeros(4), np.zeros((5, 1)), 0.0])
def test_roller_rates_wrong_shape(bad):
    with pytest.raises(StateShapeError, match="body_vel"):
        roller_rates(bad, CMDParams.paper())


@pytest.mark.parametrize("bad_len", [3, 5])
def test_forward_kinematics_wrong_shape(bad_len):
    with pytest.raises(StateShapeError, match=r"wheel_rates.*\(\.\.\., 4\)"):
        forward_kinematics(np.zeros((2, bad_len)), CMDParams.paper())
    with pytest.raises(StateShapeError, match="wheel_rates"):
        forward_kinematics(0.0, CMDParams.paper())


def test_inertial_inverse_kinematics_wrong_shape():
    with pytest.raises(StateShapeError, match="inertial_vel"):
        inertial_inverse_kinematics(0.0, np.zeros(2), CMDParams.paper())
