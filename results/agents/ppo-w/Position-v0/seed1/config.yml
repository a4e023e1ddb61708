algo: ppo
env_id: cmd_env/Position-v0
seed: 1
timesteps: 300000
n_envs: 16
dt: 0.01
conf_file: configs/agents/w/ppo.yml
hyperparams:
  n_envs: 16
  n_timesteps: 300000.0
  policy: MlpPolicy
  normalize: true
  n_steps: 256
  batch_size: 1024
  n_epochs: 10
  gamma: 0.99
  gae_lambda: 0.95
  learning_rate: 0.0003
  clip_range: 0.2
  ent_coef: 0.0
  max_grad_norm: 0.5
  policy_kwargs: dict(log_std_init=-1.0, net_arch=dict(pi=[64, 64], vf=[64, 64]))
  env_kwargs:
    action_mode: w
    w_scale:
    - 2.0
    - 4.0
    - 20.0
env_kwargs:
  action_mode: w
  w_scale:
  - 2.0
  - 4.0
  - 20.0
residual: null
residual_scale: 0.3
cost_budget: null
lagrangian_lr: 0.05
lambda_init: 0.0
lambda_max: null
checkpoint_freq: 10000
keep_checkpoints: 2
eval_episodes: 5
eval_seed: 1000
commit: 92d6003
versions:
  cmd_env: 0.1.0
  stable_baselines3: 2.9.2
  torch: 2.13.0+cpu
  sb3_contrib: 2.9.2
resumes: []
