"""The idealised Mecanum wheel, ``MujocoOptions.wheel_contacts="centred"`` (issue #10).

Known answers: the contact geometry the analytic model assumes (one contact per wheel under
the wheel centre, force only along the roller axis ``Rz(alpha_i) b_x``), eq (7)'s roller
dissipation ``k_vr Omega^2`` with ``Omega = v_x / (r_r sin alpha_i)``, the analytic model's
steady yaw torques (``cmd_env.model.rhs`` holds ``phi_dot`` under them, tested in
``test_turning_drag.py``), eq (7)/(8)'s Rayleigh dissipation, the robot's weight. The drag
force is also recomputed here from MuJoCo's own ``mj_objectVelocity`` (a second
implementation of the kernel's point velocity).
"""

from __future__ import annotations

import math

import mujoco
import numpy as np
import pytest

from cmd_env.errors import ParameterError
from cmd_env.model import CMDParams
from cmd_env.model.kinematics import roller_rates
from cmd_env.mujoco import MujocoCMD
from cmd_env.mujoco.builder import MU_FREE, MujocoOptions
from cmd_env.mujoco.drag import open_loop_yaw, power_decomposition
from cmd_env.mujoco.fidelity import analytic_dissipation, steady_motion

P = CMDParams.paper()


@pytest.fixture(scope="module")
def moving(moving_model):
    """A centred model after 0.1 s of random torques from a moving, turning state."""
    s = moving_model(wheel_contacts="centred")
    s.forward()
    return s


def test_only_the_treads_touch_the_floor_and_the_rollers_keep_their_mass():
    s = MujocoCMD(P, wheel_contacts="centred")
    m, idx = s.model, s.index
    assert len(idx.tread_geoms) == P.n_w
    np.testing.assert_allclose(m.geom_size[idx.tread_geoms, 0], P.r_w)
    paired = set(m.pair_geom1) | set(m.pair_geom2)
    assert set(idx.tread_geoms) <= paired
    assert not paired & set(idx.roller_geoms.ravel())
    assert np.all(m.geom_contype[idx.roller_geoms] == 0) and np.all(m.geom_conaffinity[idx.roller_geoms] == 0)
    # the same bodies and masses as the roller model (hub + rollers = m_w)
    r = MujocoCMD(P)
    np.testing.assert_array_equal(m.body_mass, r.model.body_mass)
    assert len(MujocoCMD(P).index.tread_geoms) == 0


def test_one_contact_per_wheel_under_its_centre_along_the_roller_axis(moving):
    s = moving
    d, idx = s.data, s.index
    tread = {int(g): w for w, g in enumerate(idx.tread_geoms)}
    seen = []
    R = d.xmat[idx.pendulum_body].reshape(3, 3)
    for c in range(d.ncon):
        g = [int(x) for x in d.contact.geom[c]]
        if idx.floor_geom not in g or not set(g) & set(tread):
            continue
        w = tread[(set(g) & set(tread)).pop()]
        seen.append(w)
        wc = d.xpos[idx.wheel_bodies[w]]
        np.testing.assert_allclose(d.contact.pos[c][:2], wc[:2], atol=1e-12)  # under the centre
        fr = d.contact.frame[c].reshape(3, 3)
        np.testing.assert_allclose(fr[0], [0, 0, 1], atol=1e-12)
        # the roller axis Rz(alpha) b_x in the non-pitching frame B (x the axle, y horizontal)
        x = R[:, 0]
        y = np.cross([0, 0, 1.0], x)
        y /= np.linalg.norm(y)
        a = math.cos(P.alpha[w]) * x + math.sin(P.alpha[w]) * y
        a -= a[2] * np.array([0, 0, 1.0])
        np.testing.assert_allclose(fr[1], a / np.linalg.norm(a), atol=1e-12)  # roller axis
        np.testing.assert_allclose(fr[2], np.cross(fr[0], fr[1]), atol=1e-12)
        assert d.contact.friction[c][0] == s.options.friction and d.contact.friction[c][1] == MU_FREE
    assert sorted(seen) == list(range(P.n_w))
    assert s.warning_count() == 0


def test_roller_drag_is_eq7s_dissipation_and_matches_mj_objectVelocity():
    """Pure v_x, no slip: each wheel's drag force is ``k_vr v_x / (r_r^2 sin alpha)`` along the
    roller's rolling direction and the forces' power is ``-k_vr sum Omega_i^2`` (eq 7)."""
    s = MujocoCMD(P, wheel_contacts="centred")
    v_x = 0.8
    s.set_state(np.zeros(4), np.array([v_x, 0.0, 0.0, 0.0]))
    m, d, idx = s.model, s.data, s.index
    b = s.geometries[0].b
    power = 0.0
    v6 = np.zeros(6)
    for w in range(P.n_w):
        body = int(idx.wheel_bodies[w])
        c = int(s._cw[w])
        F = d.xfrc_applied[body, :3]
        t2 = d.contact.frame[c][6:9]
        p = d.contact.pos[c]
        mujoco.mj_objectVelocity(m, d, mujoco.mjtObj.mjOBJ_BODY, body, v6, 0)
        vp = v6[3:] + np.cross(v6[:3], p - d.xpos[body])  # (xpos = xipos: the hub's CoM is its centre)
        np.testing.assert_allclose(F, -P.k_vr / b**2 * (vp @ t2) * t2, rtol=1e-9, atol=1e-12)
        np.testing.assert_allclose(np.linalg.norm(F), P.k_vr * v_x / (b**2 * abs(math.sin(P.alpha[w]))),
                                   rtol=2e-3)
        power += F @ vp
    np.testing.assert_allclose(-power, P.k_vr * np.sum(roller_rates(np.array([v_x, 0, 0]), P) ** 2), rtol=4e-3)


def test_static_load_is_the_weight_and_the_wheels_are_round():
    s = MujocoCMD(P, wheel_contacts="centred")
    fn = s.wheel_normal_forces()
    np.testing.assert_allclose(fn.sum(), (P.m_p + P.n_w * P.m_w) * P.g, rtol=1e-4)
    assert np.all(fn > 0)
    # round: at every wheel angle set_state puts the axle at r_w + the static penetration and
    # the contacts are equally deep (the roller model's envelope: 18 um peak-to-peak, designed)
    h, dist = [], []
    for th in np.linspace(0.0, 2 * math.pi / 12, 7):
        s.data.qpos[s.index.wheel_qpos] = th
        s.set_state(np.zeros(4), np.zeros(4))
        h.append(s.sensors.base_height())
        dist.append(sorted(s.data.contact.dist[: s.data.ncon]))
    np.testing.assert_allclose(h, P.r_w + s.z_offset, atol=1e-12)
    np.testing.assert_allclose(dist, np.broadcast_to(dist[0], np.shape(dist)), atol=1e-12)
    assert -2e-5 < s.z_offset < 0


def test_steady_motion_matches_the_analytic_kinematics_and_dissipation():
    for bv in ((1.0, 0.0, 0.0), (0.0, 0.0, 4.0)):
        r = steady_motion(P, bv, t_end=0.5, t_skip=0.2, wheel_contacts="centred")
        assert r.kin_error < 0.005, (bv, r.kin_error)
        assert abs(r.power_ratio - 1) < 0.01, (bv, r.power_ratio)
        assert r.normal_force_min > 5.0
        np.testing.assert_allclose(r.power_analytic, analytic_dissipation(bv, P))


def test_open_loop_yaw_keeps_the_analytic_rate_per_torque():
    """The analytic steady yaw torques for 4 rad/s hold 4 rad/s (analytic closed form): within
    0.5 % after 2 s (the roller model: -3 % with one contact per wheel, -22 % with all)."""
    r = open_loop_yaw(P, 4.0, t_end=2.0, wheel_contacts="centred")
    assert abs(r["rate_per_torque_ratio"] - 1) < 0.005


def test_centred_option_validation_and_unsupported_decomposition():
    assert MujocoOptions(wheel_contacts="centred").wheel_contacts == "centred"
    with pytest.raises(ParameterError, match="wheel_contacts"):
        MujocoOptions(wheel_contacts="center")
    with pytest.raises(ParameterError, match="wheel_contacts"):
        power_decomposition(P, (0.0, 0.0, 2.0), t_end=0.01, t_skip=0.0, wheel_contacts="centred")
