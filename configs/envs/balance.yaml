# Balance task defaults (cmd_env/Balance-v0). Keys are EnvConfig fields (cmd_env/envs/config.py);
# keyword arguments of gymnasium.make override them (nested sections are merged).
episode_seconds: 10.0            # s (max_episode_steps = round(episode_seconds / dt))
reward:
  # r = w_alive + w_track exp(-sum (e_j/s_j)^2) - w_effort mean((tau/tau_max)^2)
  #     - w_constraint mean_c min(1, excess_c) - w_fall [fall or divergence]
  w_alive: 1.0                   # >= w_effort + w_constraint: staying up always earns >= 0
  w_track: 1.0
  w_effort: 0.05
  w_constraint: 0.5
  w_fall: 10.0
  # errors (e_x [m], e_y [m], e_phi [rad], theta_p [rad])
  track_scale: [0.2, 0.2, 0.3, 0.2]
robustness:
  push:                          # "under pushes": on by default for this task
    enabled: true
    interval: [2.0, 4.0]         # s between pushes
    dv_max: [0.2, 0.2, 0.5]      # |dv_x| [m/s], |dv_y| [m/s], |d theta_p_dot| [rad/s]
