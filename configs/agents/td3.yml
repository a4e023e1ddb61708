# TD3 hyperparameters in rl-baselines3-zoo's format, keyed by env ID (see ppo.yml for the
# commands that read this file). Not tuned yet; the zoo's TD3 defaults for continuous control.
default: &td3
  n_envs: 4
  n_timesteps: !!float 5e5
  policy: 'MlpPolicy'
  normalize: true
  learning_rate: !!float 1e-3
  buffer_size: 300000
  batch_size: 256
  learning_starts: 10000
  train_freq: 1
  gradient_steps: -1
  gamma: 0.99
  noise_type: 'normal'
  noise_std: 0.1
  policy_kwargs: "dict(net_arch=[400, 300])"

cmd_env/Balance-v0: *td3
cmd_env/BodyVelocity-v0: *td3
cmd_env/InertialVelocity-v0: *td3
cmd_env/Position-v0: *td3
cmd_env/Trajectory-v0: *td3
