# TQC (sb3-contrib) hyperparameters in rl-baselines3-zoo's format, keyed by env ID (see ppo.yml
# for the commands that read this file). Not tuned yet; the zoo's TQC defaults.
default: &tqc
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
  policy_kwargs: "dict(net_arch=[256, 256], n_critics=2)"

cmd_env/Balance-v0: *tqc
cmd_env/BodyVelocity-v0: *tqc
cmd_env/InertialVelocity-v0: *tqc
cmd_env/Position-v0: *tqc
cmd_env/Trajectory-v0: *tqc
