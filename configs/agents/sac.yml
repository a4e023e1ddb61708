# SAC hyperparameters in rl-baselines3-zoo's format, keyed by env ID (see ppo.yml for the
# commands that read this file). Not tuned yet; the zoo's SAC defaults for continuous control,
# with 4 envs (one gradient step per env step: gradient_steps = -1 does as many as env steps).
default: &sac
  n_envs: 4
  n_timesteps: !!float 5e5
  policy: 'MlpPolicy'
  normalize: true
  learning_rate: !!float 3e-4
  buffer_size: 300000
  batch_size: 256
  learning_starts: 10000
  train_freq: 1
  gradient_steps: -1
  gamma: 0.99
  tau: 0.005
  ent_coef: 'auto'
  policy_kwargs: "dict(net_arch=[256, 256])"

cmd_env/Balance-v0: *sac
# BodyVelocity and Position: the setting of the trained leaderboard entries (results/agents/sac),
# sized for 2 shared CPU cores: 16 batched envs, 4 gradient steps per 16 env steps (update-to-data
# ratio 1/4: env steps are cheap, gradient steps are not), small networks (the artifact stays well
# under 1 MB: SB3's model file holds the critics, target critics and optimizer states). The
# committed artifacts were trained with --timesteps 10000 (the CPU budget of that session; see
# docs/agents.md), far below this file's n_timesteps.
cmd_env/BodyVelocity-v0: &sac_budget
  <<: *sac
  n_envs: 16
  n_timesteps: !!float 1e5
  buffer_size: 100000
  learning_starts: 2000
  gradient_steps: 4
  policy_kwargs: "dict(net_arch=[64, 64])"
cmd_env/InertialVelocity-v0: *sac
cmd_env/Position-v0: *sac_budget
cmd_env/Trajectory-v0: *sac
