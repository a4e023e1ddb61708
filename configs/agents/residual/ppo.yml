# Residual PPO on a base controller (cmd-bench train --residual backstepping --config-dir
# configs/agents/residual, or --config configs/agents/residual/ppo.yml), rl-baselines3-zoo format.
# The base acts once per agent step (agents/residual.py), so the env's control period is the
# base's: backstepping's sampled inner pitch loop refuses periods > 8.3 ms (dt K_thdp <= 0.5),
# hence dt = 5 ms here (the plain agents act at the env default, 10 ms). gamma 0.995 at 5 ms keeps
# the plain agents' horizon in seconds (1 / (1 - gamma) steps = 1 s). learning_rate 1e-4 and
# log_std_init -2 (exploration std 0.14 x residual scale 0.3 = 0.04 tau_max): with the plain
# agents' 3e-4 and -1 the learner degraded the base from the first updates on (measured,
# BodyVelocity seed 0, 100 k steps: training return 1855 -> 1669, quick evaluation 20 % falls,
# harness within-bounds 0.085 against the base's 1.00). Otherwise configs/agents/ppo.yml.
default: &ppo_res
  n_envs: 16
  n_timesteps: !!float 1e5
  policy: 'MlpPolicy'
  normalize: true
  n_steps: 256
  batch_size: 1024
  n_epochs: 10
  gamma: 0.995
  gae_lambda: 0.95
  learning_rate: !!float 1e-4
  clip_range: 0.2
  ent_coef: 0.0
  max_grad_norm: 0.5
  policy_kwargs: "dict(log_std_init=-2.0, net_arch=dict(pi=[64, 64], vf=[64, 64]))"
  env_kwargs:
    dt: 0.005

cmd_env/BodyVelocity-v0: *ppo_res
cmd_env/Position-v0: *ppo_res
