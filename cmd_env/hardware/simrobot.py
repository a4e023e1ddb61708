"""A simulated CMD behind the wire protocol: the model in real time, on a UDP port.

``cmd-bench hw sim-robot --backend analytic|mujoco`` (or :class:`SimRobot` in-process): every
``1 / rate_hz`` seconds of wall-clock time the robot

1. applies the newest command that has *arrived* (after the configured link delay), as a real
   motor driver does: RUN -> ``clip(tau, -tau_max, tau_max)`` (the actuator's saturation; the
   adapter's safety layer keeps it inside anyway); IDLE -> zero torque; ESTOP -> zero torque,
   latched until the process restarts; no command for ``command_timeout`` -> zero torque (a
   robot-side watchdog);
2. advances the physics one period with that torque held (zero-order hold): analytic backend
   ``cmd_env.model.rk4_step`` (``substeps`` RK4 steps), MuJoCo backend
   ``cmd_env.mujoco.sim.MujocoCMD.step`` on the model the envs' MuJoCo backend steps
   (``cmd_env.mujoco.batch.ENV_DEFAULT_OPTIONS``: the benchmark model, here with its
   accelerometer for the IMU, which changes no trajectory), physics step ``period /
   ceil(period / 1 ms)`` (the envs' 1 ms wherever the period is a multiple of it: at 100, 200,
   500 or 1000 Hz a robot log is simulated as the env's ``backend="mujoco"`` episodes are);
3. measures: IMU gyro and accelerometer in the pendulum frame and the wheel encoders relative
   to the body (see :mod:`cmd_env.hardware.protocol`), plus white noise (``*_noise``, std per
   sample) and a constant bias (``gyro_bias``, ``accel_bias``); encoder angles quantised to
   ``encoder_cpr`` counts per revolution (0: not quantised);
4. queues the sensor packet (lost with probability ``loss``) and the truth packet (the true
   state, never lost) for delivery after ``latency + U(0, jitter)`` seconds. Commands from
   the adapter take the same kind of delay and loss on the way in. Packets are released at
   their due time (the loop sleeps until the next tick or the next release, whichever is
   first), so they can arrive out of order when the jitter exceeds the period.

Until the first RUN command the robot is held upright at rest (on its stand; the adapter's
safe start); after that it moves freely. A robot whose ``|theta_p|`` exceeds ``fall_angle``
has fallen: its state is frozen (lying on the floor) and ``summary["fallen"]`` is set
(``fell_while_running``: the adapter was commanding RUN then -- not merely the motors-off fall
after the adapter has stopped; ``max_abs_theta_p_running`` likewise).

Analytic IMU model (:func:`imu_model`): the IMU sits at the pendulum CoM (as the MuJoCo IMU
site does); gyro ``= (theta_p_dot, phi_dot sin theta_p, phi_dot cos theta_p)``; the specific
force is the CoM's acceleration (the axle's, ``(v_x_dot - phi_dot v_y, v_y_dot + phi_dot v_x,
0)``, plus the pendulum's tangential, centripetal, Coriolis and yaw terms) minus gravity,
rotated into the pendulum frame; ``v_dot`` from the model's single-state right-hand side
(``cmd_env.model.dynamics.scalar_rhs_u``) at the applied torque. Wheel angles are integrated from :func:`cmd_env.model.inverse_kinematics`.
"""

from __future__ import annotations

import heapq
import json
import math
import time
from dataclasses import asdict, dataclass, field

import numpy as np

from cmd_env.errors import ParameterError
from cmd_env.hardware import protocol as proto
from cmd_env.hardware.protocol import Mode, ProtocolError
from cmd_env.model import CMDParams, inverse_kinematics, rk4_step
from cmd_env.model.dynamics import scalar_rhs_u


def imu_model(p, v, v_dot, params: CMDParams):
    """``(gyro (3,), accel (3,))`` of an ideal IMU at the pendulum CoM, pendulum frame."""
    th, dth = float(p[3]), float(v[3])
    vx, vy, dphi = float(v[0]), float(v[1]), float(v[2])
    ax_, ay_, ddphi, ddth = float(v_dot[0]), float(v_dot[1]), float(v_dot[2]), float(v_dot[3])
    h, g = params.h, params.g
    c, s = math.cos(th), math.sin(th)
    # acceleration of the CoM r = h (0, -s, c) (frame B rotating at phi_dot about b_z), in B
    ax = ax_ - dphi * vy + 2 * dphi * h * dth * c + ddphi * h * s
    ay = ay_ + dphi * vx - h * ddth * c + h * dth * dth * s + dphi * dphi * h * s
    az = -h * ddth * s - h * dth * dth * c
    fz = az + g
    accel = np.array([ax, c * ay + s * fz, -s * ay + c * fz])
    gyro = np.array([dth, dphi * s, dphi * c])
    return gyro, accel


@dataclass
class SimRobotConfig:
    """Settings of the simulated robot (SI units)."""

    backend: str = "analytic"
    rate_hz: float = 500.0
    """sensor/physics rate [Hz]"""
    substeps: int = 2
    """analytic RK4 substeps per period"""
    latency: float = 0.0
    """one-way link delay [s] (each direction)"""
    jitter: float = 0.0
    """extra delay uniform in [0, jitter] [s] (each direction)"""
    loss: float = 0.0
    """probability that a sensor or command packet is lost"""
    gyro_noise: float = 0.0
    accel_noise: float = 0.0
    encoder_rate_noise: float = 0.0
    gyro_bias: tuple = (0.0, 0.0, 0.0)
    accel_bias: tuple = (0.0, 0.0, 0.0)
    encoder_cpr: int = 0
    command_timeout: float = 0.1
    fall_angle: float = 1.3
    seed: int = 0
    p0: tuple = (0.0, 0.0, 0.0, 0.0)
    v0: tuple = (0.0, 0.0, 0.0, 0.0)
    preset: str = "paper"

    def __post_init__(self):
        if self.backend not in ("analytic", "mujoco"):
            raise ParameterError("backend", self.backend, "'analytic' or 'mujoco'")
        if not 10 <= float(self.rate_hz) <= 2000:
            raise ParameterError("rate_hz", self.rate_hz, "[10, 2000] Hz")
        if not (isinstance(self.substeps, int) and self.substeps >= 1):
            raise ParameterError("substeps", self.substeps, "an integer >= 1")
        for n in ("latency", "jitter", "gyro_noise", "accel_noise", "encoder_rate_noise"):
            v = getattr(self, n)
            if not (math.isfinite(v) and 0 <= v <= 1.0):
                raise ParameterError(n, v, "finite, in [0, 1]")
        if not 0 <= self.loss < 1:
            raise ParameterError("loss", self.loss, "[0, 1)")
        for n in ("gyro_bias", "accel_bias"):
            if len(getattr(self, n)) != 3:
                raise ParameterError(n, getattr(self, n), "3 numbers")
        if not (isinstance(self.encoder_cpr, int) and self.encoder_cpr >= 0):
            raise ParameterError("encoder_cpr", self.encoder_cpr, "an integer >= 0")
        if not self.command_timeout > 0:
            raise ParameterError("command_timeout", self.command_timeout, "> 0 [s]")
        if not 0 < self.fall_angle <= 1.5:
            raise ParameterError("fall_angle", self.fall_angle, "(0, 1.5] rad")


class _AnalyticPlant:
    def __init__(self, params, cfg):
        self.params = params
        self.substeps = cfg.substeps
        self.p = np.array(cfg.p0, float)
        self.v = np.array(cfg.v0, float)
        self.wheel = np.zeros(params.n_w)  # theta_i relative to B
        self.tau = np.zeros(params.n_w)
        self._LT = params.Lambda.T  # u = Lambda tau (what cmd_env.model.rhs does)
        self._k = params.lumped

    def step(self, tau, dt):
        self.tau = np.asarray(tau, float)
        w0 = inverse_kinematics(self.v[:3], self.params)
        self.p, self.v = rk4_step(self.p, self.v, self.tau, self.params, dt, self.substeps)
        w1 = inverse_kinematics(self.v[:3], self.params)
        self.wheel = self.wheel + 0.5 * dt * (w0 + w1)

    def sensors(self):
        u = self.tau @ self._LT
        _, vd = scalar_rhs_u(self.p.tolist(), self.v.tolist(), u.tolist(), self._k)
        gyro, accel = imu_model(self.p, self.v, vd, self.params)
        wr = inverse_kinematics(self.v[:3], self.params)
        return gyro, accel, self.wheel - self.p[3], wr - self.v[3]

    def state(self):
        return self.p.copy(), self.v.copy()


class _MujocoPlant:
    def __init__(self, params, cfg):
        from cmd_env.mujoco.batch import ENV_DEFAULT_OPTIONS
        from cmd_env.mujoco.sim import MujocoCMD

        period = 1.0 / cfg.rate_hz
        self.n = max(1, int(math.ceil(period / 0.001 - 1e-9)))
        # the envs' MuJoCo model (the benchmark model; the robot measures through its IMU sensor)
        self.sim = MujocoCMD(params, timestep=period / self.n,
                             **{**ENV_DEFAULT_OPTIONS, "accelerometer_sensor": True})
        self.sim.set_state(np.array(cfg.p0, float), np.array(cfg.v0, float))

    def step(self, tau, dt):
        self.sim.step(np.asarray(tau, float), self.n)

    def sensors(self):
        s = self.sim.sensors
        return s.imu_gyro(), s.imu_accel(), s.wheel_angles(), s.wheel_rates()

    def state(self):
        p, v = self.sim.get_state()
        return np.asarray(p, float), np.asarray(v, float)


class SimRobot:
    """See the module docstring. ``run(transport, duration, silence_exit)`` returns the summary."""

    def __init__(self, config: SimRobotConfig | None = None, params: CMDParams | None = None):
        self.cfg = cfg = config or SimRobotConfig()
        self.params = params or CMDParams.preset(cfg.preset)
        self.plant = _AnalyticPlant(self.params, cfg) if cfg.backend == "analytic" else _MujocoPlant(self.params, cfg)
        self.rng = np.random.default_rng(cfg.seed)
        self.period = 1.0 / cfg.rate_hz
        self.n_w = self.params.n_w
        self._gb = np.asarray(cfg.gyro_bias, float)
        self._ab = np.asarray(cfg.accel_bias, float)
        self._warm_up()
        self.stats = dict(ticks=0, sensor_sent=0, sensor_lost=0, commands_received=0, commands_lost=0,
                          commands_applied=0, bad_packets=0, stale_commands=0, overruns=0, fallen=False,
                          estopped=False, released=False, max_abs_theta_p=0.0, command_timeouts=0,
                          max_abs_tau=0.0, fell_at=None, fell_while_running=False, max_abs_theta_p_running=0.0)

    def _warm_up(self):
        """One step and one measurement of a second plant like this one: compiles the numba
        kernels (seconds after an edit of cmd_env, ~1 min for the MuJoCo model's compiled
        period) before the real-time loop starts, so the loop's first ticks do not overrun."""
        import copy

        if self.cfg.backend == "analytic":
            plant = copy.deepcopy(self.plant)
        else:  # (a MuJoCo model is built afresh: same kernels, this plant's state untouched)
            plant = _MujocoPlant(self.params, self.cfg)
        plant.step(np.zeros(self.n_w), self.period)
        plant.sensors()
        plant.state()

    def _delay(self):
        c = self.cfg
        return c.latency + (self.rng.uniform(0.0, c.jitter) if c.jitter > 0 else 0.0)

    def _measure(self):
        c, r = self.cfg, self.rng
        gyro, accel, ang, rate = self.plant.sensors()
        gyro = gyro + self._gb + (r.normal(0, c.gyro_noise, 3) if c.gyro_noise else 0.0)
        accel = accel + self._ab + (r.normal(0, c.accel_noise, 3) if c.accel_noise else 0.0)
        if c.encoder_rate_noise:
            rate = rate + r.normal(0, c.encoder_rate_noise, self.n_w)
        if c.encoder_cpr:
            q = 2 * math.pi / c.encoder_cpr
            ang = np.round(ang / q) * q
        return gyro, accel, ang, rate

    def run(self, transport, duration: float = 60.0, silence_exit: float = 1.0, progress=None,
            realtime: int | None = None, cpu: int | None = None) -> dict:
        """The real-time loop (module docstring) until ``duration`` [s] or ``silence_exit`` [s]
        after the last command; ``realtime``: SCHED_FIFO priority (:mod:`cmd_env.hardware.rt`)."""
        from cmd_env.hardware.rt import pinned
        from cmd_env.hardware.rt import realtime as _rt

        with pinned(cpu) as where, _rt(realtime) as status:
            self.stats["scheduler"] = status if cpu is None else f"{status}, {where}"
            return self._run(transport, duration, silence_exit, progress)

    def _run(self, transport, duration, silence_exit, progress) -> dict:
        cfg, st = self.cfg, self.stats
        period = self.period
        tau_max = self.params.tau_max
        incoming, outgoing = [], []  # heaps of (due, counter, bytes)
        counter = 0
        tau = np.zeros(self.n_w)
        newest_cmd = None
        last_cmd_wall = None
        seq = 0
        t_sim = 0.0
        start = time.perf_counter()
        k = 0
        next_tick = start
        backend = cfg.backend
        while True:
            now = time.perf_counter()
            if now - start > duration or (last_cmd_wall is not None and now - last_cmd_wall > silence_exit):
                break
            for data in transport.recv_all():
                if cfg.loss and self.rng.random() < cfg.loss:
                    st["commands_lost"] += 1
                    continue
                counter += 1
                heapq.heappush(incoming, (now + self._delay(), counter, data))
            while incoming and incoming[0][0] <= now:
                _, _, data = heapq.heappop(incoming)
                try:
                    pkt = proto.decode(data)
                except ProtocolError:
                    st["bad_packets"] += 1
                    continue
                if not isinstance(pkt, proto.CommandPacket) or pkt.tau.shape != (self.n_w,):
                    st["bad_packets"] += 1
                    continue
                st["commands_received"] += 1
                if newest_cmd is not None and not proto.seq_newer(pkt.seq, newest_cmd.seq):
                    st["stale_commands"] += 1
                    continue
                newest_cmd = pkt
                last_cmd_wall = now
            while outgoing and outgoing[0][0] <= now:
                transport.send(heapq.heappop(outgoing)[2])
            if now >= next_tick:
                if now - next_tick > period:
                    st["overruns"] += 1
                # 1. the command in force
                if newest_cmd is not None and newest_cmd.mode == Mode.ESTOP:
                    st["estopped"] = True
                if st["estopped"] or newest_cmd is None or newest_cmd.mode != Mode.RUN:
                    tau = np.zeros(self.n_w)
                elif now - last_cmd_wall > cfg.command_timeout:
                    tau = np.zeros(self.n_w)
                    st["command_timeouts"] += 1
                else:
                    tau = np.clip(np.where(np.isfinite(newest_cmd.tau), newest_cmd.tau, 0.0), -tau_max, tau_max)
                    st["commands_applied"] += 1
                    st["released"] = True
                running = newest_cmd is not None and newest_cmd.mode == Mode.RUN and not st["estopped"]
                # 2. physics (held on the stand until the first RUN; frozen once fallen)
                if st["released"] and not st["fallen"]:
                    self.plant.step(tau, period)
                    p, _ = self.plant.state()
                    st["max_abs_theta_p"] = max(st["max_abs_theta_p"], abs(float(p[3])))
                    if running:
                        st["max_abs_theta_p_running"] = max(st["max_abs_theta_p_running"], abs(float(p[3])))
                    st["max_abs_tau"] = max(st["max_abs_tau"], float(np.max(np.abs(tau))))
                    if not abs(p[3]) < cfg.fall_angle:
                        st["fallen"] = True
                        st["fell_at"] = t_sim + period
                        st["fell_while_running"] = running
                t_sim += period
                # 3. measure and queue
                gyro, accel, ang, rate = self._measure()
                stamp = int(round(t_sim * 1e6))
                d = self._delay()
                counter += 1
                if cfg.loss and self.rng.random() < cfg.loss:
                    st["sensor_lost"] += 1
                else:
                    heapq.heappush(outgoing, (now + d, counter, proto.encode_sensor(seq, stamp, gyro, accel, ang, rate)))
                    st["sensor_sent"] += 1
                p, v = self.plant.state()
                counter += 1
                heapq.heappush(outgoing, (now + d + 1e-6, counter, proto.encode_truth(seq, stamp, backend, p, v, t_sim)))
                seq += 1
                k += 1
                st["ticks"] = k
                next_tick = start + k * period
                if progress is not None and k % int(cfg.rate_hz) == 0:
                    progress(k * period, st)
                while outgoing and outgoing[0][0] <= time.perf_counter():
                    transport.send(heapq.heappop(outgoing)[2])
            wake = next_tick
            if outgoing:
                wake = min(wake, outgoing[0][0])
            if incoming:
                wake = min(wake, incoming[0][0])
            transport.wait(wake - time.perf_counter())  # returns early when a command arrives
        p, v = self.plant.state()
        st["final_p"] = p.tolist()
        st["final_v"] = v.tolist()
        st["config"] = {k: (list(v) if isinstance(v, tuple) else v) for k, v in asdict(cfg).items()}
        return st


def write_summary(path, summary: dict) -> None:
    from cmd_env.provenance import write_atomic

    write_atomic(path, json.dumps(summary, indent=2, default=float) + "\n")
