"""Agents in PFL coordinates (env ``action_mode: w``): the shipped config, the run tag, and an
artifact evaluated by the harness in the interface it was trained in, scored against the same
constraint spec as every other entry."""

from __future__ import annotations

import numpy as np
import pytest

from cmd_env.errors import ParameterError

ENV_ID = "cmd_env/BodyVelocity-v0"
W_ENV = {"action_mode": "w", "w_scale": [2.0, 4.0, 20.0]}
A_CONST = [0.25, -0.25, 0.0]  # w = (0.5 m/s^2, -1 rad/s^2, 0): 1/4 of the v_x_dot and phi_ddot bounds


def test_the_w_config_is_read_by_the_zoo_reader_and_its_box_is_the_constraint_spec():
    from agents.hyperparams import load_hyperparams, resolve
    from cmd_env import repo_root
    from cmd_env.envs import constraints

    conf = repo_root() / "configs" / "agents" / "w" / "ppo.yml"
    for env_id in (ENV_ID, "cmd_env/Position-v0"):
        hp = resolve("ppo", load_hyperparams("ppo", env_id, conf))
        assert hp.env_kwargs["action_mode"] == "w"
        # the action box of v_x_dot and phi_ddot is the spec's w_bar_1, w_bar_2 (paper Fig. 5: 2, 4)
        assert list(hp.env_kwargs["w_scale"][:2]) == [constraints.V_X_DOT, constraints.PHI_DDOT] == [2.0, 4.0]
        assert set(hp.env_kwargs) == {"action_mode", "w_scale"}  # nothing that would change the scoring


def test_the_run_tag_names_the_action_mode():
    from agents.sweep import make_jobs
    from agents.train import run_tag
    from cmd_env import repo_root

    assert run_tag("ppo", action_mode="w") == "ppo-w"
    assert run_tag("ppo", action_mode="torque") == run_tag("ppo") == "ppo"
    assert run_tag("ppo", None, True, "w") == "ppo-w-lag"
    jobs = make_jobs(["ppo"], [ENV_ID], [1], "out", config_dir=str(repo_root() / "configs" / "agents" / "w"),
                     export="results/agents")
    assert jobs[0]["run_dir"].endswith("out/ppo-w/BodyVelocity-v0/seed1")
    assert jobs[0]["export"].endswith("results/agents/ppo-w/BodyVelocity-v0/seed1")


@pytest.fixture
def w_run(tmp_path, tiny_conf):
    """A tiny w-mode PPO run whose action layer is then set to the constant A_CONST (weights 0,
    bias A_CONST): its deterministic action is w = A_CONST * w_scale, a known answer."""
    import torch as th
    from stable_baselines3 import PPO

    from agents.residual import zero_init_last_layer
    from agents.train import TrainConfig, train

    conf = tiny_conf("ppo", n_timesteps=128, n_envs=2, n_steps=64, batch_size=64, env_kwargs=W_ENV)
    run = tmp_path / "agents" / "seed0"
    train(TrainConfig(algo="ppo", env_id=ENV_ID, seed=0, conf_file=conf, run_dir=str(run), progress=False,
                      tensorboard=False, eval_episodes=0, checkpoint_freq=64))
    model = PPO.load(run / "final" / "model.zip", device="cpu")
    zero_init_last_layer(model)
    with th.no_grad():
        model.policy.action_net.bias.copy_(th.as_tensor(A_CONST))
    model.save(run / "final" / "model.zip")
    return run


def test_a_w_artifact_is_evaluated_in_w_mode_with_the_common_constraint_spec(w_run, tmp_path):
    import gymnasium as gym

    from agents.policy import load_policy
    from cmd_env.evaluation.entries import agent_entry, agent_policy
    from cmd_env.evaluation.runner import baseline, evaluate, make_env
    from cmd_env.evaluation.suites import load

    entry = agent_entry(str(w_run))
    assert entry.name == "ppo-w" and entry.env == W_ENV and entry.dt == 0.01
    suite = load("smoke")
    sc = suite.task("BodyVelocity").scenarios[0]
    env = make_env("BodyVelocity", "analytic", entry.dt, sc.duration, {**(sc.env or {}), **entry.env})
    ref = make_env("BodyVelocity", "analytic", baseline("backstepping").dt, sc.duration, sc.env)
    assert env.unwrapped.config.action_mode == "w" and env.action_space.shape == (3,)
    assert list(env.unwrapped.config.w_scale) == W_ENV["w_scale"]
    # scored against the same bounds (and reward) as the baselines' env
    assert env.unwrapped.constraint_spec == ref.unwrapped.constraint_spec
    assert env.unwrapped.config.reward == ref.unwrapped.config.reward

    res = evaluate(entry, suite, "BodyVelocity", out_dir=tmp_path / "res", progress=False)
    assert res["entry"]["env"] == W_ENV
    m = [r for r in res["scenarios"] if r["id"] == sc.id][0]["metrics"]
    # second route: the same policy rolled out by hand in a w-mode env
    hand = gym.make(ENV_ID, dt=entry.dt, episode_seconds=sc.duration, **(sc.env or {}), **W_ENV)
    bounds = hand.unwrapped.constraint_spec.bounds()
    pol = load_policy(w_run)
    obs, _ = hand.reset(seed=sc.seed, options=sc.reset_options())
    worst = dict.fromkeys(bounds, 0.0)
    start, steps = True, 0
    while True:
        a, _ = pol.predict(obs, episode_start=np.array([start]), deterministic=True)
        np.testing.assert_allclose(a, A_CONST, rtol=0, atol=1e-7)
        start = False
        obs, _, term, trunc, info = hand.step(np.asarray(a))
        steps += 1
        for c in bounds:
            worst[c] = max(worst[c], info["constraint_values"][c] / bounds[c])
        if term or trunc:
            break
    assert not term and steps == round(sc.duration / entry.dt) and m["fell"] is False
    for c in bounds:
        assert m["constraint_max_ratio"][c] == pytest.approx(worst[c], rel=1e-12, abs=1e-15)
    # the PFL realises w at the start of each period: |v_x_dot| / 2 and |phi_ddot| / 4 are 1/4,
    # up to the drift within the 10 ms period under the held torque (the harness samples the end
    # of the period; measured 0.231 for v_x_dot), where a torque-mode env could not even take
    # this 3-vector
    assert m["constraint_max_ratio"]["v_x_dot"] == pytest.approx(0.25, rel=0.15)
    assert m["constraint_max_ratio"]["phi_ddot"] == pytest.approx(0.25, rel=0.15)
    assert m["within_bounds_frac"] == 1.0

    # an env of another interface is refused, naming the field
    with pytest.raises(ParameterError, match="action_mode"):
        agent_policy(gym.make(ENV_ID), str(w_run))
    with pytest.raises(ParameterError, match="w_scale"):
        agent_policy(gym.make(ENV_ID, action_mode="w"), str(w_run))
