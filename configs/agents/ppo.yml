# PPO hyperparameters in rl-baselines3-zoo's format, keyed by env ID (read unchanged by
#   cmd-bench train --algo ppo --env <ID>
#   python -m rl_zoo3.train --algo ppo --env <ID> --gym-packages cmd_env.envs --conf-file configs/agents/ppo.yml
# ). `default` serves IDs without an entry. Not tuned yet (the tuned entries come with the
# trained leaderboard entries); the values follow the zoo's PPO entries for continuous control
# with the batched env's many cheap envs (16 envs x 256 steps per rollout).
default: &ppo
  n_envs: 16
  n_timesteps: !!float 2e6
  policy: 'MlpPolicy'
  normalize: true
  n_steps: 256
  batch_size: 1024
  n_epochs: 10
  gamma: 0.99
  gae_lambda: 0.95
  learning_rate: !!float 3e-4
  clip_range: 0.2
  ent_coef: 0.0
  max_grad_norm: 0.5
  policy_kwargs: "dict(log_std_init=-1.0, net_arch=dict(pi=[64, 64], vf=[64, 64]))"

cmd_env/Balance-v0: *ppo
cmd_env/BodyVelocity-v0: *ppo
cmd_env/InertialVelocity-v0: *ppo
cmd_env/Position-v0:
  <<: *ppo
  n_timesteps: !!float 4e6
cmd_env/Trajectory-v0:
  <<: *ppo
  n_timesteps: !!float 4e6
