# PPO in PFL coordinates (env action_mode "w"), rl-baselines3-zoo format keyed by env ID:
#   cmd-bench sweep --algos ppo --config-dir configs/agents/w ...   (run tag / entry name: ppo-w)
#   python -m rl_zoo3.train --algo ppo --env <ID> --gym-packages cmd_env.envs --conf-file configs/agents/w/ppo.yml
# The action a in [-1, 1]^3 is w = a * w_scale = (v_x_dot, phi_ddot, theta_p_ddot), realised by the
# env's partial feedback linearisation (eqs 51-54, cmd_env.envs.core.pfl_body_inputs) at the start of
# each control period, the torque held over the period.
# w_scale[0:2] = (2, 4) = the constraint spec's bounds (w_bar_1 = 2 m/s^2, w_bar_2 = 4 rad/s^2,
# cmd_env/envs/constraints.py): the action box IS the acceleration bounds at the start of each
# period (they drift within the period as the state moves under the held torque: measured up to
# 1.04x at the period's end under random actions, docs/agents.md).
# w_scale[2] = 20 rad/s^2 (theta_p_ddot): the agent must balance the pitch itself through this
# channel; 20 rad/s^2 changes theta_p_dot by 0.2 rad/s per 10 ms period at full action, ample for
# |theta_p| <= 0.6 rad, and half the env default 40, which halves the pitch noise of exploration.
# Measured with uniform random actions (3 episodes): max demanded torque 0.50 tau_max at 20
# against 0.55 at 40 and 0.38 at 10; the torque bound is not at risk while the robot tracks the
# tasks' references (it is when the velocities grow past them, docs/agents.md).
# Rewards: the task defaults (w_alive = 1), as the other trained entries; no env_kwargs but the
# action interface, so the harness scores the entry exactly like every other (its Entry.env
# carries only action_mode / w_scale). Other values: configs/agents/ppo.yml (the plain entries).
default: &ppo_w
  n_envs: 16
  n_timesteps: !!float 3e5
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
  env_kwargs:
    action_mode: w
    w_scale: [2.0, 4.0, 20.0]

cmd_env/BodyVelocity-v0: *ppo_w
cmd_env/Position-v0: *ppo_w
