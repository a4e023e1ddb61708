# Trajectory task defaults (cmd_env/Trajectory-v0): paths of cmd_env/envs/trajectories.py.
episode_seconds: 20.0            # s
constraints:
  accel_mode: forced
reward:
  w_alive: 1.0                   # >= w_effort + w_constraint: staying up always earns >= 0
  w_track: 1.0
  w_effort: 0.05
  w_constraint: 0.5
  w_fall: 10.0
  # errors (e_x [m], e_y [m], e_phi [rad])
  track_scale: [0.2, 0.2, 0.5]
task:
  paths: [sideways, circle, figure8, pirouette, gap]
  ramp: 2.0                      # s of smooth start
  ranges:                        # [[A lo, hi], [period lo, hi] s, [W lo, hi]]
    sideways: [[0.3, 0.8], [6.0, 10.0], [0.0, 0.0]]
    circle: [[0.3, 0.8], [8.0, 12.0], [0.0, 0.0]]
    figure8: [[0.4, 0.8], [10.0, 14.0], [0.0, 0.0]]
    pirouette: [[0.2, 0.5], [8.0, 12.0], [1.0, 3.0]]   # W: spin rate [rad/s]
    gap: [[0.2, 0.4], [10.0, 12.0], [1.0, 2.0]]        # A: speed [m/s]; W: turn time [s]
