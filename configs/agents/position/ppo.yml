# PPO for the Position task, in rl-baselines3-zoo's format keyed by env ID: the fast setting's
# learner (configs/agents/fast/ppo.yml: 256 envs x 64 steps, batch 4096, 3 epochs) with a longer
# discount and a training reward whose gradient does not vanish away from the waypoint. Used by
# the `ppo-proj-m0.25-t0.25` entry (docs/agents.md, "Position within backstepping's margins"):
#   cmd-bench train --algo ppo --env cmd_env/Position-v0 --config configs/agents/position/ppo.yml \
#       --seed 0 --timesteps 6000000 --run-dir runs/pos/seed0
#   cmd-bench train --algo ppo --env cmd_env/Position-v0 --config configs/agents/position/ppo.yml \
#       --seed 0 --timesteps 1000000 --init-from runs/pos/seed0 --safety project \
#       --safety-margin 0.25 --safety-torque-margin 0.25 --run-dir runs/pos-q/seed0
#   cmd-bench train --algo ppo --env cmd_env/Position-v0 --resume --timesteps 3000000 \
#       --run-dir runs/pos-q/seed0 --export results/agents/ppo-proj-m0.25-t0.25/Position-v0/seed0
# Measured (standard suite, Position, analytic, seed 0): with the task's own Gaussian tracking
# term the agent circles the waypoints (heading RMS 7-16 rad, score 4.1-4.4 at scales
# (0.5, 0.5, 1), (1, 1, 2.5), (2, 2, 6)); the l1 form at gamma 0.99: 3.25; at gamma 0.995: 2.35
# (mean over the 8 scenarios).
default: &ppo
  n_envs: 256
  n_timesteps: !!float 6e6          # the horizon of the lin_ schedule
  policy: 'MlpPolicy'
  normalize: true
  n_steps: 64
  batch_size: 4096
  n_epochs: 3
  gamma: 0.995                      # a 2 s horizon at 10 ms: a heading turn within the bounds takes seconds
  gae_lambda: 0.95
  learning_rate: lin_6e-4
  clip_range: 0.2
  ent_coef: 0.0
  max_grad_norm: 0.5
  policy_kwargs: "dict(log_std_init=-1.0, net_arch=dict(pi=[64, 64], vf=[64, 64]))"

cmd_env/Position-v0:
  <<: *ppo
  # Training env only (the harness evaluates every entry on the same env, whatever these are):
  # the tracking term 1 / (1 + sum |e_j / s_j|) at the harness's scales (0.5 m, 0.5 m, 1 rad),
  # and waypoint headings in [-2 pi, 2 pi] (the suite's Fig 11 turns 2 pi; the task's default
  # draws [-pi, pi]).
  env_kwargs: {reward: {track_scale: [0.5, 0.5, 1.0], track_form: l1}, task: {phi_max: 6.3}}
