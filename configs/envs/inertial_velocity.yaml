# InertialVelocity task defaults (cmd_env/InertialVelocity-v0): section V-B of the paper.
episode_seconds: 10.0            # s (max_episode_steps = round(episode_seconds / dt))
constraints:
  accel_mode: forced             # constrain v_x_dot - v_y phi_dot (eq 94)
reward:
  w_alive: 1.0                   # >= w_effort + w_constraint: staying up always earns >= 0
  w_track: 1.0
  w_effort: 0.05
  w_constraint: 0.5
  w_fall: 10.0
  # errors (e_x_dot [m/s], e_y_dot [m/s], e_phi_dot [rad/s]) in the inertial frame
  track_scale: [0.2, 0.2, 0.5]
task:
  segment_duration: [2.0, 4.0]
  ref_max: [0.5, 0.5, 2.0]       # |x_dot_r|, |y_dot_r| [m/s], |phi_dot_r| [rad/s]
  zero_prob: 0.1
