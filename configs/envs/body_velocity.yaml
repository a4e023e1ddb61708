# BodyVelocity task defaults (cmd_env/BodyVelocity-v0): section V-A of the paper.
episode_seconds: 10.0            # s (max_episode_steps = round(episode_seconds / dt))
reward:
  w_alive: 1.0                   # >= w_effort + w_constraint: staying up always earns >= 0
  w_track: 1.0
  w_effort: 0.05
  w_constraint: 0.5
  w_fall: 10.0
  # errors (e_v_x [m/s], e_v_y [m/s], e_phi_dot [rad/s])
  track_scale: [0.2, 0.2, 0.5]
task:
  segment_duration: [2.0, 4.0]   # s per constant reference
  ref_max: [0.5, 0.5, 2.0]       # |v_xr| [m/s], |v_yr| [m/s], |phi_dot_r| [rad/s]
  zero_prob: 0.1
