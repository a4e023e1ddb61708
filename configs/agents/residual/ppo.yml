# Residual PPO on a base controller (cmd-bench train --residual backstepping --config-dir
# configs/agents/residual, or --config configs/agents/residual/ppo.yml), rl-baselines3-zoo format.
# The base runs at the env's period, dt = 1 ms here (backstepping's own period; its sampled inner
# pitch loop refuses periods > 8.3 ms), inside every agent step; the agent acts at the task's
# default period, 10 ms (the plain agents'), its correction held for the 10 inner steps
# (agents/residual.py; the agent-step reward is the inner rewards' average, so gamma 0.99 at 10 ms
# is the plain agents' 1 s horizon). learning_rate 1e-4 and log_std_init -2 (exploration std 0.14
# x residual scale 0.3 = 0.04 tau_max): with the plain agents' 3e-4 and -1 the learner degraded
# the base from the first updates on (measured at the earlier 5 ms design, BodyVelocity seed 0,
# 100 k steps: training return 1855 -> 1669, quick evaluation 20 % falls, harness within-bounds
# 0.085 against the base's 1.00). Otherwise configs/agents/ppo.yml.
default: &ppo_res
  n_envs: 16
  n_timesteps: !!float 1e5
  policy: 'MlpPolicy'
  normalize: true
  n_steps: 256
  batch_size: 1024
  n_epochs: 10
  gamma: 0.99
  gae_lambda: 0.95
  learning_rate: !!float 1e-4
  clip_range: 0.2
  ent_coef: 0.0
  max_grad_norm: 0.5
  policy_kwargs: "dict(log_std_init=-2.0, net_arch=dict(pi=[64, 64], vf=[64, 64]))"
  env_kwargs:
    dt: 0.001

cmd_env/BodyVelocity-v0: *ppo_res
cmd_env/Position-v0: *ppo_res
