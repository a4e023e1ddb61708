algo: ppo
env_id: cmd_env/Position-v0
seed: 2
timesteps: 3000000
n_envs: 256
dt: 0.01
conf_file: configs/agents/position/ppo.yml
hyperparams:
  n_envs: 256
  n_timesteps: 6000000.0
  policy: MlpPolicy
  normalize: true
  n_steps: 64
  batch_size: 4096
  n_epochs: 3
  gamma: 0.995
  gae_lambda: 0.95
  learning_rate: lin_6e-4
  clip_range: 0.2
  ent_coef: 0.0
  max_grad_norm: 0.5
  policy_kwargs: dict(log_std_init=-1.0, net_arch=dict(pi=[64, 64], vf=[64, 64]))
  env_kwargs:
    reward:
      track_scale:
      - 0.5
      - 0.5
      - 1.0
      track_form: l1
    task:
      phi_max: 6.3
env_kwargs:
  reward:
    track_scale:
    - 0.5
    - 0.5
    - 1.0
    track_form: l1
  task:
    phi_max: 6.3
residual: null
residual_scale: 0.3
residual_agent_dt: null
cost_budget: null
lagrangian_lr: 0.05
lambda_init: 0.0
lambda_max: null
safety: project
safety_rate: 10.0
safety_margin: 0.25
safety_torque_margin: 0.25
safety_penalty: 0.4
init_from:
  path: runs/pos/seed2
  timesteps: 6000000
  commit: 621135c
  safety: null
  residual: null
  cost_budget: null
checkpoint_freq: 500000
keep_checkpoints: 2
eval_episodes: 0
eval_seed: 1000
commit: 621135c
versions:
  cmd_env: 0.1.0
  stable_baselines3: 2.9.2
  torch: 2.13.0+cpu
  sb3_contrib: 2.9.2
resumes:
- timesteps_done: 1015808
  commit: 621135c
