# Position task defaults (cmd_env/Position-v0): section V-C of the paper.
episode_seconds: 15.0            # s
constraints:
  accel_mode: forced
reward:
  w_alive: 1.0                   # >= w_effort + w_constraint: staying up always earns >= 0
  w_track: 1.0
  w_effort: 0.05
  w_constraint: 0.5
  w_fall: 10.0
  # errors (e_x [m], e_y [m], e_phi [rad])
  track_scale: [0.5, 0.5, 1.0]
task:
  radius: 1.5                    # waypoints in [-1.5, 1.5]^2 m
  phi_max: 3.141592653589793     # headings in [-pi, pi]
  hold_time: [4.0, 6.0]          # s per waypoint
