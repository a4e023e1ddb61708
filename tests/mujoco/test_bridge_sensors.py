"""State bridge and sensors: round trips, no-slip consistency, IMU/encoder known answers."""

import math

import mujoco
import numpy as np
import pytest

from cmd_env.errors import StateShapeError
from cmd_env.model.kinematics import inverse_kinematics
from cmd_env.model.params import CMDParams
from cmd_env.mujoco import MujocoCMD, set_analytic_pose


@pytest.fixture(scope="module")
def sim():
    return MujocoCMD(CMDParams.paper(), n_rollers=12)


def _random_states(n, seed=1):
    rng = np.random.default_rng(seed)
    for _ in range(n):
        p = np.array([rng.uniform(-2, 2), rng.uniform(-2, 2), rng.uniform(-np.pi, np.pi),
                      rng.uniform(-3.0, 3.0)])
        v = rng.uniform(-1, 1, 4)
        yield p, v


def test_set_get_state_round_trip(sim):
    for p, v in _random_states(20):
        sim.set_state(p, v)
        p2, v2 = sim.get_state()
        np.testing.assert_allclose(p2, p, atol=1e-12)
        np.testing.assert_allclose(v2, v, atol=1e-12)


def test_sensors_lag_get_state_by_one_physics_step():
    sim = MujocoCMD(CMDParams.paper(), n_rollers=8)
    sim.set_state(np.array([0, 0, 0, 0.05]), np.array([0.0, 0.3, 0.5, 0.2]))
    p0, _ = sim.get_state()
    sim.step(np.zeros(4))
    assert sim.sensors.pitch() == pytest.approx(p0[3], abs=1e-12)  # the pre-step state
    mujoco.mj_forward(sim.model, sim.data)
    assert sim.sensors.pitch() == pytest.approx(sim.get_state()[0][3], abs=1e-12)


def test_sensors_read_the_state(sim):
    prm = sim.params
    for p, v in _random_states(10, seed=2):
        sim.set_state(p, v)
        s = sim.sensors
        assert s.pitch() == pytest.approx(p[3], abs=1e-9)
        assert s.pitch_rate() == pytest.approx(v[3], abs=1e-9)
        np.testing.assert_allclose(s.body_velocity(), v[:3], atol=1e-9)
        np.testing.assert_allclose(s.base_pose(), p[:3], atol=1e-9)
        # gyro in the pendulum frame: phi_dot e_z + theta_dot p_x
        np.testing.assert_allclose(
            s.imu_gyro(), [v[3], v[2] * math.sin(p[3]), v[2] * math.cos(p[3])], atol=1e-9)
        # encoders read the wheel relative to the body: eq (8) minus the pitch rate
        np.testing.assert_allclose(
            s.wheel_rates(), inverse_kinematics(v[:3], prm) - v[3], atol=1e-9)
        np.testing.assert_allclose(s.wheel_rates_absolute(), inverse_kinematics(v[:3], prm), atol=1e-9)


def test_accelerometer_at_rest_reads_minus_gravity():
    sim = MujocoCMD(CMDParams.paper())
    for _ in range(200):
        sim.step(np.zeros(4))  # upright equilibrium is unstable but 0.2 s from exact rest is still
    np.testing.assert_allclose(sim.sensors.imu_accel(), [0, 0, sim.params.g], atol=2e-2)


def test_set_state_has_no_slip_at_the_contacts(sim):
    """The roller point touching the floor is at rest after set_state (eq 7 and 8 in MuJoCo).

    After reset every wheel has roller 0 exactly at the bottom, where eq (7)'s roller rate is
    exact; the point checked is the roller's own deepest surface point (MuJoCo's contact
    position is midway into the penetration). The only slip left is the known one: the bridge
    uses eq (8)'s r_w, the roller at the bottom reaches H(0) = R_c + b, the top of the designed
    envelope (its ripple), so the contact moves at (H(0) - r_w) |theta_dot|.
    """
    m, d = sim.model, sim.data
    dr = abs(float(sim.geometries[0].height(0.0)) - sim.params.r_w)
    assert dr < 2e-5
    for p, v in _random_states(6, seed=3):
        sim.reset()
        p = p.copy()
        p[3] = 0.1 * p[3]
        sim.set_state(p, v)
        assert d.ncon >= sim.params.n_w
        for k in range(d.ncon):
            c = d.contact[k]
            assert c.geom[0] == sim.index.floor_geom  # the plane is geom[0]: normal points up
            n = c.frame[:3]
            surf = c.pos + 0.5 * c.dist * n
            jacp = np.zeros((3, m.nv))
            mujoco.mj_jac(m, d, jacp, None, surf, m.geom_bodyid[c.geom[1]])
            vel = jacp @ d.qvel
            wmax = np.max(np.abs(inverse_kinematics(v[:3], sim.params)))
            assert np.linalg.norm(vel[:2]) < dr * wmax * 1.05 + 1e-9, vel


def test_set_analytic_pose_draws_without_stepping(sim):
    t0 = sim.data.time
    set_analytic_pose(sim.built, sim.data, np.array([0.5, -0.2, 1.0, 0.3]))
    assert sim.data.time == t0
    assert sim.sensors.pitch() == pytest.approx(0.3)
    np.testing.assert_allclose(sim.sensors.base_pose(), [0.5, -0.2, 1.0], atol=1e-12)
    # the simulator itself is accepted too (then its measured contact height is used)
    set_analytic_pose(sim, sim.data, np.array([0.1, 0.2, -1.0, -0.2]))
    assert sim.sensors.pitch() == pytest.approx(-0.2)
    assert sim.data.time == t0


def test_reset_is_upright_at_origin_at_rest(sim):
    sim.set_state(np.array([1, 2, 3, 0.4]), np.ones(4))
    sim.reset()
    p, v = sim.get_state()
    np.testing.assert_allclose(p, 0, atol=1e-12)
    np.testing.assert_allclose(v, 0, atol=1e-12)
    assert sim.data.time == 0.0


def test_torques_are_clipped_by_the_actuator_and_reported():
    sim = MujocoCMD(CMDParams.paper())
    tmax = sim.params.tau_max
    sim.step(np.array([5.0, -5.0, 0.5, 0.0]))
    assert sim.last_clipped
    np.testing.assert_allclose(sim.applied_torque(), [tmax, -tmax, 0.5, 0.0])
    sim.step(np.array([0.1, 0.1, 0.1, 0.1]))
    assert not sim.last_clipped


@pytest.mark.parametrize("tau", [np.zeros(3), np.zeros((2, 4)), np.array([np.nan, 0, 0, 0])])
def test_bad_torques_raise(tau):
    sim = MujocoCMD(CMDParams.paper(), n_rollers=8)
    with pytest.raises(StateShapeError):
        sim.step(tau)


def test_bad_states_raise(sim):
    with pytest.raises(StateShapeError):
        sim.set_state(np.zeros(3), np.zeros(4))
    with pytest.raises(StateShapeError):
        sim.set_state(np.zeros(4), np.array([0, np.inf, 0, 0]))


def test_rolling_friction_torque_is_minus_k_rw_times_the_absolute_wheel_rate():
    """Lifted robot, wheels spinning: the extra generalised force equals -k_rw theta_dot."""
    prm = CMDParams.paper()
    sim = MujocoCMD(prm, rolling_friction="torque")
    v = np.array([0.0, 0.2, 0.0, 0.5])
    sim.set_state(np.zeros(4), v)
    sim.data.qpos[sim.index.root_qpos + 2] += 0.05  # in the air
    mujoco.mj_forward(sim.model, sim.data)
    sim._apply_rolling_friction()
    qfrc = np.zeros(sim.model.nv)
    for i, b in enumerate(sim.index.wheel_bodies):
        mujoco.mj_applyFT(sim.model, sim.data, np.zeros(3), sim.data.xfrc_applied[b, 3:],
                          sim.data.xipos[b], b, qfrc)
    theta_abs = inverse_kinematics(v[:3], prm)
    np.testing.assert_allclose(qfrc[sim.index.wheel_dof], -prm.k_rw * theta_abs, rtol=1e-9)
    # the reaction is on the ground, not on the pendulum: pitch gets the same generalised force
    assert qfrc[sim.index.root_dof + 3] == pytest.approx(-prm.k_rw * theta_abs.sum(), rel=1e-9)


def test_bad_substeps_raise():
    from cmd_env.errors import ParameterError

    sim = MujocoCMD(CMDParams.paper(), n_rollers=8)
    for n in (0, -1, 1.5):
        with pytest.raises(ParameterError) as e:
            sim.step(np.zeros(4), n_substeps=n)
        assert e.value.field == "n_substeps"


def test_step_advances_time_by_n_substeps_dt():
    sim = MujocoCMD(CMDParams.paper(), n_rollers=8)
    sim.step(np.zeros(4), n_substeps=5)
    assert sim.time == pytest.approx(5 * sim.dt)


def test_on_demand_accelerometer_equals_mujocos_sensor():
    prm = CMDParams.paper()
    sims = [MujocoCMD(prm, n_rollers=8, accelerometer_sensor=flag) for flag in (False, True)]
    # right after set_state both read the same instant: exact agreement
    for s in sims:
        s.set_state(np.array([0, 0, 0, 0.05]), np.array([0.1, 0.2, 0.5, 0.3]))
    np.testing.assert_allclose(sims[0].sensors.imu_accel(), sims[1].sensors.imu_accel(), atol=1e-12)
    assert "imu_accel" not in sims[0].index.sensor and "imu_accel" in sims[1].index.sensor
    for s in sims:
        s.set_state(np.array([0, 0, 0, 0.05]), np.array([0.1, 0.2, 0.5, 0.3]))
        for _ in range(50):
            s.step(np.array([0.05, -0.02, 0.03, 0.04]))
    a0, a1 = sims[0].sensors.imu_accel(), sims[1].sensors.imu_accel()
    assert np.linalg.norm(a1 - [0, 0, prm.g]) > 0.05  # really accelerating, not just gravity
    # after steps the sensor is from the start of the last step, the on-demand value uses the
    # current velocities: they differ by O(dt)
    np.testing.assert_allclose(a0, a1, rtol=0, atol=5e-3)


def test_applied_torque_is_the_generalised_force_on_each_wheel_hinge():
    """applied_torque() is what MuJoCo applied: the clipped command, equal to the actuator's
    generalised force on the wheel hinge (gear 1) -- the figure the envs report."""
    sim = MujocoCMD(CMDParams.paper(), n_rollers=8)
    tmax = sim.params.tau_max
    cmd = np.array([0.3 * tmax, -2.0 * tmax, 1.5 * tmax, -0.1 * tmax])
    sim.step(cmd)
    expected = np.clip(cmd, -tmax, tmax)
    np.testing.assert_allclose(sim.applied_torque(), expected, rtol=1e-12)
    np.testing.assert_allclose(sim.data.qfrc_actuator[sim.index.wheel_dof], expected, rtol=1e-12)
    assert sim.last_clipped and sim.diagnostics()["clipped"]
    np.testing.assert_allclose(sim.diagnostics()["applied_torque"], expected, rtol=1e-12)


def test_roll_is_read_from_the_orientation_and_the_sensor_agrees(sim):
    """A pose rotated about the forward axis: roll() reads the axle's tilt (known answer), the
    analytic state drops it, sensors.roll() agrees after mj_forward."""
    sim.reset()
    r = sim.index.root_qpos
    for a in (0.05, -0.3, 0.25):
        # orientation Rz(phi) Ry(-a): the +b_x end of the axle rises by a
        phi = 0.4
        qz = np.array([math.cos(phi / 2), 0, 0, math.sin(phi / 2)])
        qy = np.array([math.cos(-a / 2), 0, math.sin(-a / 2), 0])
        q = np.zeros(4)
        mujoco.mju_mulQuat(q, qz, qy)
        sim.data.qpos[r + 3 : r + 7] = q
        mujoco.mj_forward(sim.model, sim.data)
        assert sim.roll() == pytest.approx(a, abs=1e-12)
        assert sim.sensors.roll() == pytest.approx(a, abs=1e-9)
        assert sim.tipped() == (abs(a) > 0.2)
        assert sim.tipped(threshold=0.04)
        p, _ = sim.get_state()
        assert p[2] == pytest.approx(phi, abs=1e-12) and p[3] == pytest.approx(0.0, abs=1e-12)
    sim.reset()
    assert sim.roll() == 0.0 and not sim.tipped()


@pytest.mark.parametrize("bad", [0.0, -0.1, 2.0, float("nan"), "0.2", True])
def test_tipped_threshold_is_validated(sim, bad):
    from cmd_env.errors import ParameterError

    with pytest.raises(ParameterError) as e:
        sim.tipped(threshold=bad)
    assert e.value.field == "threshold"


def test_diagnostics_report_heave_at_rest():
    sim = MujocoCMD(CMDParams.paper(), n_rollers=12)
    dg = sim.diagnostics()
    assert set(dg) == {"roll", "axle_height", "heave", "n_contacts", "applied_torque", "clipped",
                       "wheel_normal_forces"}
    assert dg["wheel_normal_forces"].shape == (4,)
    # at rest the axle sits at the roller envelope plus the measured static penetration
    top = float(sim.geometries[0].wheel_height(0.0))
    assert dg["axle_height"] == pytest.approx(top + sim.z_offset, abs=1e-12)
    assert dg["heave"] == pytest.approx(dg["axle_height"] - sim.params.r_w, abs=1e-15)
    assert -2e-4 < sim.z_offset < 0  # penetration, tens of um
    assert dg["n_contacts"] >= sim.n_w


def test_roller_rates_after_set_state_are_eq7_at_the_roller_radius():
    """Barrels: b = r_r, so every roller spins at cmd_env.model.kinematics.roller_rates; spheres:
    the same no-slip rate at the sphere radius."""
    from cmd_env.model.kinematics import roller_rates

    prm = CMDParams.paper()
    v = np.array([0.25, -0.1, 0.4, 0.2])
    for shape in ("ellipsoid", "sphere"):
        s = MujocoCMD(prm, n_rollers=8, roller_shape=shape)
        s.set_state(np.zeros(4), v)
        om = s.data.qvel[s.index.roller_dof]
        b = s.geometries[0].b
        expected = roller_rates(v[:3], prm) * prm.r_r / b
        np.testing.assert_allclose(om, np.repeat(expected[:, None], 8, axis=1), rtol=1e-12)
        if shape == "ellipsoid":
            assert b == prm.r_r
        # and independent of the model: |v_x| / (b |sin alpha|)
        np.testing.assert_allclose(np.abs(om[:, 0]), 0.25 / (b * np.abs(np.sin(prm.alpha_arr))), rtol=1e-12)
