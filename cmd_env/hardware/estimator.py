"""State estimate for the adapter: pitch from the IMU, body velocities and pose from odometry.

Inputs per sensor packet (:class:`cmd_env.hardware.protocol.SensorPacket`): gyro and
accelerometer in the pendulum frame, wheel angles and rates relative to the body.

* **Gyro bias**: during the warm-up (``warmup_s``; the robot at rest, motors off -- the safety
  layer's safe start) the mean gyro is taken as its bias and subtracted afterwards
  (``calibrate_gyro``). The pitch starts at the mean accelerometer tilt.
* **Pitch** ``theta_p``: complementary filter with time constant ``tau_cf``:
  ``theta <- a (theta + h omega_x) + (1 - a) theta_acc``, ``a = tau_cf / (tau_cf + h)``, with
  ``h`` the sensor period from the packets' timestamps (lost packets widen ``h``). The
  accelerometer tilt ``theta_acc = atan2(f_y, f_z) - atan2(a_y, g)`` corrects for the
  forward acceleration of the axle ``a_y = v_y_dot + phi_dot v_x`` (from differentiated,
  low-passed odometry; ``accel_compensation``). The pendulum's own tangential and centripetal
  accelerations at the IMU are not compensated (zero mean; the filter's low-pass absorbs them).
* **Pitch rate** ``theta_p_dot``: gyro x minus its bias.
* **Body velocities** ``(v_x, v_y, phi_dot)``: the absolute wheel rates
  ``theta_i_dot = enc_rate_i + theta_p_dot`` mapped by the model's forward kinematics
  (:func:`cmd_env.model.forward_kinematics`; least squares for ``n_w > 3``).
* **Pose** ``(x, y, phi)``: dead reckoning from the encoder *angle* increments (the same
  kinematics applied to ``delta theta_i``, so a lost packet loses no displacement), rotated to
  the inertial frame with the midpoint heading.

The estimate is ``valid`` once the warm-up has ended.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from cmd_env.errors import ParameterError
from cmd_env.model import CMDParams, body_to_inertial, forward_kinematics


@dataclass(frozen=True)
class EstimatorConfig:
    tau_cf: float = 0.5
    """complementary-filter time constant [s]"""
    warmup_s: float = 0.2
    """safe-start warm-up (gyro bias, initial tilt) [s]"""
    calibrate_gyro: bool = True
    """subtract the mean warm-up gyro as its bias (the robot must be at rest)"""
    accel_compensation: bool = True
    """remove the axle's forward acceleration from the accelerometer tilt"""
    accel_lowpass: float = 0.02
    """time constant of the differentiated-odometry low-pass [s]"""
    max_gap: float = 0.1
    """a gap between sensor packets longer than this [s] is integrated as this long"""

    def __post_init__(self):
        for name in ("tau_cf", "warmup_s", "accel_lowpass", "max_gap"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v) or v <= 0:
                raise ParameterError(f"estimator.{name}", v, "a finite number > 0 [s]")


class StateEstimator:
    """See the module docstring. ``update(packet)`` per new sensor packet; read :attr:`p`,
    :attr:`v` (model coordinates) and :attr:`valid`."""

    def __init__(self, params: CMDParams, config: EstimatorConfig | None = None):
        self.params = params
        self.cfg = config or EstimatorConfig()
        n_w = params.n_w
        # FK as a matrix: forward_kinematics(w) = w @ F.T, so F.T = forward_kinematics(I)
        self._FT = np.asarray(forward_kinematics(np.eye(n_w), params), dtype=float)
        self.reset()

    def reset(self) -> None:
        self.p = np.zeros(4)
        self.v = np.zeros(4)
        self.valid = False
        self.bias = np.zeros(3)
        self._warm = []
        self._t0 = None
        self._last_stamp = None
        self._last_angle = None
        self._ay = 0.0
        self._vy_prev = None
        self.updates = 0

    def _accel_tilt(self, accel, ay):
        return math.atan2(accel[1], accel[2]) - math.atan2(ay, self.params.g)

    def update(self, pkt) -> None:
        """Fold in one sensor packet (newest first-come; older ones must be dropped by the caller).

        Scalar arithmetic in Python floats and two small matrix products: the adapter calls
        this once per tick, where a few microseconds per numpy call add up."""
        gyro, accel = pkt.gyro, pkt.accel
        g, acc = gyro.tolist(), accel.tolist()
        if not all(map(math.isfinite, g + acc + pkt.enc_angle.tolist() + pkt.enc_rate.tolist())):
            return  # a non-finite reading is dropped (counted by the caller as a bad packet)
        stamp = pkt.stamp_us * 1e-6
        cfg = self.cfg
        self.updates += 1
        if not self.valid:
            if self._t0 is None:
                self._t0 = pkt.stamp_us
            self._warm.append((gyro.copy(), accel.copy()))
            self._last_stamp = stamp
            self._last_angle = pkt.enc_angle.copy()
            if pkt.stamp_us - self._t0 >= round(cfg.warmup_s * 1e6):  # integer microseconds
                gm = np.mean([w[0] for w in self._warm], axis=0)
                am = np.mean([w[1] for w in self._warm], axis=0)
                self.bias = gm if cfg.calibrate_gyro else np.zeros(3)
                self.p = np.array([0.0, 0.0, 0.0, self._accel_tilt(am, 0.0)])
                self.v = np.zeros(4)
                self.v[3] = g[0] - float(self.bias[0])
                self._warm = []
                self.valid = True
            return
        h = stamp - self._last_stamp
        if not h > 0:
            return  # out-of-order or duplicate stamp
        h = min(h, cfg.max_gap)
        self._last_stamp = stamp
        thd = g[0] - float(self.bias[0])
        x0, y0, phi0, theta_prev = self.p.tolist()
        vx, vy, dphi = np.dot(pkt.enc_rate + thd, self._FT).tolist()
        # forward acceleration of the axle: d v_y / dt (low-passed) + phi_dot v_x
        if self._vy_prev is not None and cfg.accel_compensation:
            raw = (vy - self._vy_prev) / h
            k = h / (cfg.accel_lowpass + h)
            self._ay += k * (raw - self._ay)
        self._vy_prev = vy
        ay = (self._ay + dphi * vx) if cfg.accel_compensation else 0.0
        a = cfg.tau_cf / (cfg.tau_cf + h)
        theta = a * (theta_prev + h * thd) + (1.0 - a) * (math.atan2(acc[1], acc[2]) - math.atan2(ay, self.params.g))
        # odometry from angle increments: absolute wheel angle change = encoder change + pitch change
        ang = pkt.enc_angle
        dx, dy, dph = np.dot((ang - self._last_angle) + (theta - theta_prev), self._FT).tolist()
        self._last_angle = ang.copy()
        phi_mid = phi0 + 0.5 * dph
        ix, iy = body_to_inertial(phi_mid, dx, dy)
        self.p = np.array([x0 + float(ix), y0 + float(iy), phi0 + dph, theta])
        self.v = np.array([vx, vy, dphi, thd])
