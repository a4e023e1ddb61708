# Defaults of `cmd-bench hw run` and `cmd-bench hw sim-robot` (docs/hardware.md). SI units.
adapter:
  duration: 10.0        # seconds of RUN after the safe start
  spin_s: 0.0002        # busy-wait before each deadline [s]
  max_safe_start: 5.0   # give up when no valid estimate after this long [s]
safety:
  rate_limit: 200.0     # [N m/s] per wheel
  tilt_cutoff: 0.8      # |theta_p| latch [rad]
  watchdog_periods: 2   # ticks without a sensor packet -> zero torque
estimator:
  tau_cf: 0.5           # complementary filter time constant [s]
  warmup_s: 0.2         # safe start: gyro bias and initial tilt [s]
# reference schedules per task: [t_start [s], [r0, r1, r2]] (the task's reference triple)
reference:
  BodyVelocity: [[0.0, [0.0, 0.0, 0.0]], [1.0, [0.0, 0.3, 0.0]], [4.0, [0.2, 0.3, 0.5]], [7.0, [0.0, 0.0, 0.0]]]
  Balance: [[0.0, [0.0, 0.0, 0.0]]]
  InertialVelocity: [[0.0, [0.0, 0.0, 0.0]], [1.0, [0.0, 0.3, 0.0]], [5.0, [0.0, 0.0, 0.0]]]
  Position: [[0.0, [0.0, 0.0, 0.0]], [1.0, [0.0, 0.5, 0.0]]]
sim_robot:
  backend: analytic
  rate_hz: 500.0
  substeps: 2
  latency: 0.0
  jitter: 0.0
  loss: 0.0
  gyro_noise: 0.002     # [rad/s] per sample
  accel_noise: 0.02     # [m/s^2] per sample
  encoder_rate_noise: 0.01  # [rad/s]
  gyro_bias: [0.003, -0.002, 0.001]
  accel_bias: [0.0, 0.0, 0.0]
  encoder_cpr: 4096
  command_timeout: 0.1
