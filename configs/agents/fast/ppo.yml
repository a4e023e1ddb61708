# PPO tuned for wall-clock learning on the batched analytic env, in rl-baselines3-zoo's format
# keyed by env ID (read unchanged by
#   cmd-bench train --algo ppo --env cmd_env/BodyVelocity-v0 --config configs/agents/fast/ppo.yml
#   python benchmarks/bench_agents.py --time-to-lqr --config configs/agents/fast/ppo.yml
#   python -m rl_zoo3.train --algo ppo --env cmd_env/BodyVelocity-v0 --gym-packages cmd_env.envs \
#       --conf-file configs/agents/fast/ppo.yml --log-folder runs/zoo
# ). Against configs/agents/ppo.yml (16 envs x 256 steps, batch 1024, 10 epochs: 40 gradient
# steps per 4 k samples): many cheap envs (256 x 64 = 16 k samples per rollout) and few updates
# per sample (3 epochs of 4 minibatches of 4096: 12 per 16 k samples), a larger, linearly
# annealed learning rate for the larger batches -- the update phase is most of PPO's time on
# this env (docs/agents.md, "Throughput"). Measured (the harness's 9 BodyVelocity scenarios,
# LQR's IQM 0.1876): reached at 1.0 / 1.0 / 0.75 M env steps for seeds 0 / 1 / 2 (IQM 0.169 /
# 0.179 / 0.183); with 4 epochs at 1.25-1.5 / 1.5 / 1.0 M; with 4 epochs and the task's own
# training reward not at all (0.188 at 2 M, then up to 0.196 at 4 M). See docs/agents.md,
# "Time for PPO to reach LQR's tracking". Tuned for BodyVelocity only: the default entry is the
# same learner with the task's own reward, untried on other tasks.
default: &ppo
  n_envs: 256
  n_timesteps: !!float 8e6          # the horizon of the lin_ schedule
  policy: 'MlpPolicy'
  normalize: true
  n_steps: 64
  batch_size: 4096
  n_epochs: 3
  gamma: 0.99
  gae_lambda: 0.95
  learning_rate: lin_6e-4
  clip_range: 0.2
  ent_coef: 0.0
  max_grad_norm: 0.5
  policy_kwargs: "dict(log_std_init=-1.0, net_arch=dict(pi=[64, 64], vf=[64, 64]))"

cmd_env/BodyVelocity-v0:
  <<: *ppo
  # Training reward only (the harness scores tracking RMS whatever the reward): the tracking
  # term's scales s_j in the proportions of the harness's tracking_scale (0.5 m/s, 0.5 m/s,
  # 2 rad/s), where the task's default [0.2, 0.2, 0.5] weighs the yaw-rate error 1.6x more
  # than the score does. Everything else of the reward is the task's default.
  env_kwargs: {reward: {track_scale: [0.2, 0.2, 0.8]}}
