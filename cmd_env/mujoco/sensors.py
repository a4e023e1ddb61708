"""Typed accessors for the sensors of the MuJoCo CMD (no code indexes qpos/sensordata by hand).

A real CMD has an IMU on the body (gyro, accelerometer, an orientation estimate) and motor
encoders that measure the wheel angle *relative to the body*; evaluation also reads the
ground-truth base pose. Every accessor returns a fresh numpy array/float in SI units.

Timing: these are MuJoCo sensors, evaluated inside ``mj_forward`` at the *start* of each
``mj_step``, so after ``MujocoCMD.step`` they describe the state one physics step (``dt``) before
``MujocoCMD.get_state()`` (which reads qpos/qvel); after ``set_state``/``mj_forward`` they agree.
"""

from __future__ import annotations

import numpy as np

import mujoco

from cmd_env.model.kinematics import inertial_to_body
from cmd_env.mujoco.bridge import yaw_pitch_roll_from_mat


class CMDSensors:
    """Sensor readings of one ``MjData`` of a built CMD model (valid after mj_step/mj_forward)."""

    def __init__(self, built, data):
        self._built = built
        self._idx = built.index
        self._data = data
        self._n_w = built.params.n_w

    def _s(self, name: str) -> np.ndarray:
        if self._built.model.opt.disableflags & int(mujoco.mjtDisableBit.mjDSBL_SENSOR):
            from cmd_env.errors import CMDError

            raise CMDError(f"sensor {name!r}: this model evaluates no sensors (mjDSBL_SENSOR: the batched "
                           "backend's models, whose envs read none); read qpos/qvel (MujocoCMD.get_state, "
                           "roll, wheel_normal_forces) or build a MujocoCMD for sensor readings")
        adr, dim = self._idx.sensor[name]
        return np.array(self._data.sensordata[adr : adr + dim])

    # ------------------------------------------------------------- IMU
    def imu_gyro(self) -> np.ndarray:
        """Angular velocity of the body in the IMU frame (= pendulum frame) [rad/s]."""
        return self._s("imu_gyro")

    def imu_accel(self) -> np.ndarray:
        """Specific force at the IMU (accelerometer, includes -gravity) in the IMU frame [m/s^2].

        Reads MuJoCo's accelerometer sensor when the model has one
        (``accelerometer_sensor=True``, the default); otherwise computes it on demand
        (``mj_rnePostConstraint`` + ``mj_objectAcceleration`` of the IMU site, what MuJoCo's
        sensor does) from the current velocities, so the cost is paid per query, not per step.
        """
        if "imu_accel" in self._idx.sensor:
            return self._s("imu_accel")
        m, d = self._built.model, self._data
        mujoco.mj_rnePostConstraint(m, d)
        res = np.zeros(6)
        mujoco.mj_objectAcceleration(m, d, mujoco.mjtObj.mjOBJ_SITE, self._idx.imu_site, res, 1)
        return res[3:].copy()

    def orientation_quat(self) -> np.ndarray:
        """Orientation of the body (w, x, y, z) in the world (an ideal attitude estimate)."""
        return self._s("imu_quat")

    def _ypr(self):
        R = np.zeros(9)
        mujoco.mju_quat2Mat(R, self.orientation_quat())
        return yaw_pitch_roll_from_mat(R.reshape(3, 3))

    def pitch(self) -> float:
        """Pendulum angle ``theta_p`` [rad] (positive leans towards -b_y)."""
        return float(self._ypr()[1])

    def roll(self) -> float:
        """Tilt of the axle out of the floor plane [rad] (zero in the analytic model).

        Positive when the ``+b_x`` end of the axle is higher. Like every sensor it lags
        ``get_state()`` by one physics step; ``MujocoCMD.roll()`` reads the current ``qpos``.
        """
        return float(self._ypr()[2])

    def pitch_rate(self) -> float:
        """``theta_p_dot`` [rad/s]: the gyro component about the axle (pendulum x axis)."""
        return float(self.imu_gyro()[0])

    # ------------------------------------------------------------- encoders
    def wheel_angles(self) -> np.ndarray:
        """Encoder angles ``theta_i - theta_p`` (wheel relative to body) [rad], (n_w,)."""
        return np.array([self._s(f"enc_pos{i}")[0] for i in range(self._n_w)])

    def wheel_rates(self) -> np.ndarray:
        """Encoder rates ``theta_i_dot - theta_p_dot`` [rad/s], (n_w,)."""
        return np.array([self._s(f"enc_vel{i}")[0] for i in range(self._n_w)])

    def wheel_rates_absolute(self) -> np.ndarray:
        """Wheel rates relative to the non-pitching frame B (the analytic ``theta_i_dot``)."""
        return self.wheel_rates() + self.pitch_rate()

    # ------------------------------------------------------------- ground truth
    def base_pose(self) -> np.ndarray:
        """Ground-truth ``(x, y, phi)`` of B [m, m, rad]."""
        pos = self._s("base_pos")
        return np.array([pos[0], pos[1], self._ypr()[0]])

    def base_height(self) -> float:
        """Ground-truth axle height [m]."""
        return float(self._s("base_pos")[2])

    def body_velocity(self) -> np.ndarray:
        """Ground-truth ``(v_x, v_y, phi_dot)`` of B in the body frame [m/s, m/s, rad/s]."""
        lin = self._s("base_linvel")
        ang = self._s("base_angvel")
        vx, vy = inertial_to_body(self._ypr()[0], lin[0], lin[1])
        return np.array([vx, vy, ang[2]])
