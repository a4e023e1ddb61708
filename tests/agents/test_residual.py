"""Residual policies: zero-initialised agent == base (1e-9), base failures end one episode."""

from __future__ import annotations

import numpy as np
import pytest

from agents.policy import ResidualPolicy, SB3Policy
from agents.residual import ResidualVecEnv, zero_init_last_layer
from agents.vec import make_gym_vector_env

ENV_ID = "cmd_env/BodyVelocity-v0"
N = 3


def _model(algo, venv):
    from agents.hyperparams import algo_class

    kw = {"policy_kwargs": {"net_arch": [16, 16]}, "seed": 0, "device": "cpu"}
    if algo == "ppo":
        kw.update(n_steps=32, batch_size=32)
    else:
        kw.update(buffer_size=1000, learning_starts=10)
    return algo_class(algo)("MlpPolicy", venv, **kw)


@pytest.mark.parametrize("algo", ["ppo", "sac", "td3"])
def test_zero_initialised_residual_is_exactly_the_base(algo, linear_base):
    """Second route: the same seeded envs driven by the base alone (plain Gymnasium vector env)."""
    base_a, base_b = linear_base(), linear_base()
    venv = ResidualVecEnv(make_gym_vector_env(ENV_ID, N), base=base_a, scale=0.5, env_dt=0.01)
    model = _model(algo, venv)
    with pytest.raises(AssertionError):  # a fresh SB3 actor does not output 0 ...
        np.testing.assert_allclose(model.predict(venv.reset(), deterministic=True)[0], 0.0, atol=1e-9)
    zero_init_last_layer(model)  # ... the zero-initialised one does
    venv.seed(7)
    obs = venv.reset()
    ref = make_gym_vector_env(ENV_ID, N)
    obs_ref, _ = ref.reset(seed=7)
    np.testing.assert_array_equal(obs, obs_ref)
    eval_policy = ResidualPolicy(linear_base(), SB3Policy(model), scale=0.5)
    n_done = 0
    for _ in range(300):
        action, _ = model.predict(obs, deterministic=True)
        assert np.all(action == 0.0)
        a_ref, _ = base_b.predict(obs_ref)
        a_eval, _ = eval_policy.predict(obs)
        np.testing.assert_allclose(a_eval, a_ref, rtol=0, atol=1e-9)
        obs, rew, done, infos = venv.step(action)
        obs_ref, rew_ref, term, trunc, _ = ref.step(a_ref)  # (float64: the residual env passes its own)
        np.testing.assert_allclose(obs, obs_ref, rtol=0, atol=1e-9)
        np.testing.assert_array_equal(rew, rew_ref.astype(np.float32))  # SB3 rewards are float32
        np.testing.assert_array_equal(done, term | trunc)
        n_done += int(done.sum())
    assert n_done > 0  # the comparison crossed episode boundaries (auto-reset)
    venv.close()
    ref.close()


def test_zero_init_only_touches_the_action_layer(linear_base):
    venv = ResidualVecEnv(make_gym_vector_env(ENV_ID, N), base=linear_base(), env_dt=0.01)
    model = _model("ppo", venv)
    before = {k: v.clone() for k, v in model.policy.state_dict().items()}
    zero_init_last_layer(model)
    after = model.policy.state_dict()
    changed = {k for k in before if not np.array_equal(before[k].numpy(), after[k].numpy())}
    assert changed == {"action_net.weight"}  # SB3 already starts the action bias at 0
    assert not after["action_net.weight"].any() and not after["action_net.bias"].any()


def test_a_failing_per_env_base_ends_only_that_episode(linear_base):
    venv = ResidualVecEnv(make_gym_vector_env(ENV_ID, N), base_factory=lambda: linear_base(fail_theta=0.2),
                          env_dt=0.01)
    venv.seed(0)
    obs = venv.reset()
    seen = 0
    for _ in range(400):
        theta = np.abs(obs[:, 0]).copy()
        prev = obs.copy()
        obs, rew, done, infos = venv.step(np.zeros((N, 4), dtype=np.float32))
        for i in range(N):
            if theta[i] > 0.2:  # this env's base raised on this observation
                seen += 1
                assert done[i] and rew[i] == 0.0 and "InfeasibleError" in infos[i]["base_failed"]
                assert infos[i]["TimeLimit.truncated"] is False
                np.testing.assert_array_equal(infos[i]["terminal_observation"], prev[i])
                assert abs(obs[i, 0]) <= 0.05 + 1e-6  # reset: fresh episode, init_theta_p = 0.05
            else:
                assert "base_failed" not in infos[i]
    assert seen > 0 and venv.n_base_failures == seen


def test_a_failing_batched_base_ends_every_episode_of_the_call(linear_base):
    venv = ResidualVecEnv(make_gym_vector_env(ENV_ID, N), base=linear_base(fail_theta=0.2), env_dt=0.01)
    venv.seed(0)
    obs = venv.reset()
    hit = False
    for _ in range(400):
        fail = bool(np.any(np.abs(obs[:, 0]) > 0.2))
        obs, rew, done, infos = venv.step(np.zeros((N, 4), dtype=np.float32))
        if fail:
            hit = True
            assert done.all() and all("base_failed" in d for d in infos)
            break
    assert hit


def test_base_period_must_match_the_env(linear_base):
    from cmd_env.errors import ParameterError

    b = linear_base()
    b.dt = 0.001
    with pytest.raises(ParameterError, match="dt"):
        ResidualVecEnv(make_gym_vector_env(ENV_ID, N), base=b, env_dt=0.01)


def test_residual_training_run_with_a_custom_base(tmp_path, tiny_conf, linear_base):
    from agents.policy import load_policy
    from agents.train import TrainConfig, train

    conf = tiny_conf("ppo", n_timesteps=128, n_envs=2, n_steps=64, batch_size=64)
    s = train(TrainConfig(algo="ppo", env_id=ENV_ID, conf_file=conf, run_dir=str(tmp_path / "res"),
                          progress=False, tensorboard=False, eval_episodes=1), base_policy=linear_base())
    assert s["timesteps"] == 128
    pol = load_policy(tmp_path / "res", base=linear_base())
    assert isinstance(pol, ResidualPolicy) and pol.scale == 0.3 and pol.dt == 0.01
    obs = np.zeros((2, 11), dtype=np.float32)
    a, _ = pol.predict(obs)
    assert a.shape == (2, 4) and np.all(np.abs(a) <= 1.0)
