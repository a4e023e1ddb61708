"""The analytic IMU model against MuJoCo's sensors (a second implementation), and the state
estimate against the true state of a simulated run."""

import math

import numpy as np
import pytest

from cmd_env.hardware import protocol as proto
from cmd_env.hardware.estimator import EstimatorConfig, StateEstimator
from cmd_env.hardware.simrobot import SimRobot, SimRobotConfig, imu_model
from cmd_env.model import CMDParams, rhs


def test_imu_at_rest_measures_gravity_in_the_pendulum_frame():
    par = CMDParams.paper()
    th = 0.3
    p, v = np.array([0, 0, 0, th]), np.zeros(4)
    # held still (v_dot = 0): specific force = +g along the world vertical, seen from the tilted frame
    gyro, acc = imu_model(p, v, np.zeros(4), par)
    np.testing.assert_allclose(acc, [0.0, par.g * math.sin(th), par.g * math.cos(th)], atol=1e-12)
    np.testing.assert_allclose(gyro, 0.0)
    # turning in place at phi_dot: the gyro sees phi_dot about the vertical, split by the lean
    gyro, _ = imu_model(p, np.array([0, 0, 2.0, 0.5]), np.zeros(4), par)
    np.testing.assert_allclose(gyro, [0.5, 2.0 * math.sin(th), 2.0 * math.cos(th)], atol=1e-12)


@pytest.mark.parametrize("p, v", [
    pytest.param((0.0, 0.0, 0.0, 0.2), (0.0, 0.3, 0.0, -0.5), marks=pytest.mark.slow),  # lean, drive, pitch
    pytest.param((0.0, 0.0, 0.4, 0.2), (0.0, 0.0, 0.8, 0.0), marks=pytest.mark.slow),   # lean, turn in place
    ((0.0, 0.0, 0.4, 0.2), (0.0, 0.3, 0.8, -0.5)),   # all of it
])
def test_imu_model_agrees_with_mujoco_sensors(p, v):
    """Same state, zero torque: the analytic IMU (with v_dot from the reduced model) against
    MuJoCo's gyro and accelerometer at its IMU site. Not compared: states with v_x != 0 -- there
    the two models' v_x_dot differ (MuJoCo's roller contacts damp sliding along the axle more than
    the reduced model's k_vr; e.g. v_x = 0.1 m/s: -1.49 vs -0.81 m/s^2), which is the model
    difference docs/mujoco.md describes, not the IMU's."""
    pytest.importorskip("mujoco")
    from cmd_env.mujoco.sim import MujocoCMD

    par = CMDParams.paper()
    sim = _mujoco(par)
    sim.set_state(np.array(p), np.array(v))  # mj_forward: sensors and state agree
    g_mj, a_mj = sim.sensors.imu_gyro(), sim.sensors.imu_accel()
    p2, v2 = sim.get_state()
    _, vd = rhs(p2, v2, np.zeros(4), par)
    g_an, a_an = imu_model(p2, v2, vd, par)
    np.testing.assert_allclose(g_an, g_mj, atol=1e-6)  # kinematics: exact
    np.testing.assert_allclose(a_an, a_mj, atol=0.1)  # two dynamics models: within 1 % of g


_SIM = {}


def _mujoco(par):
    from cmd_env.mujoco.sim import MujocoCMD

    if "sim" not in _SIM:
        # a rigid axle, as the analytic model has: with the default wheel suspension the springs
        # hold their static preload at the instant the state is set, so the pendulum's vertical
        # acceleration under a pitch rate differs (0.32 m/s^2 at the 'all of it' state) -- a
        # model difference, not the IMU's
        _SIM["sim"] = MujocoCMD(par, suspension_stiffness=None)
    return _SIM["sim"]


def test_estimate_follows_the_true_state():
    """Noise-free sensors of the analytic robot, driven by the backstepping controller on the true
    state (lean, drive, turn): the odometry velocities are exact (forward kinematics of exact
    wheel rates), the complementary-filter pitch and the dead-reckoned pose close to the truth."""
    from baselines.backstepping import BodyVelocityController
    from baselines.config import load_gains

    par = CMDParams.paper()
    dt = 0.005
    robot = SimRobot(SimRobotConfig(rate_hz=200, substeps=4), par)
    plant = robot.plant
    ctrl = BodyVelocityController(par, load_gains("body_velocity", {"dt": dt}), (0.1, 0.3, 0.5))
    est = StateEstimator(par, EstimatorConfig(calibrate_gyro=False))
    err_v, err_th = [], []
    for k in range(800):
        if k * dt >= 0.25:  # after the warm-up at rest
            pt, vt = plant.state()
            plant.step(np.asarray(ctrl.control(np.r_[pt, vt])), dt)
        g, a, ang, rate = plant.sensors()
        est.update(proto.SensorPacket(k, int(round(k * dt * 1e6)), g, a, ang, rate))
        if est.valid:
            pt, vt = plant.state()
            err_v.append(np.abs(est.v - vt).max())
            err_th.append(abs(est.p[3] - pt[3]))
    pt, vt = plant.state()
    assert abs(vt[1] - 0.3) < 0.05 and abs(pt[2]) > 0.5  # it did drive and turn
    assert max(err_v) < 1e-9
    assert max(err_th) < 0.01
    np.testing.assert_allclose(est.p[:3], pt[:3], atol=2e-3)
