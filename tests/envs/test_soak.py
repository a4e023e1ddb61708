"""Random-action soaks: no NaN/inf in observations, rewards or info; observations stay in the
observation space.

The 10^6-step soak per analytic ID runs on the batched env (1000 envs x 1000 steps): it runs the
same ``CMDCore.step`` as the single env (the single env is its N = 1 case; bitwise equality of
the two is tested in test_vector.py); only the model's RK4 kernel differs (the compiled batch
loop vs the compiled single-state call of the same generated code). A short single-env soak per
ID runs the single-state path itself.
"""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

import cmd_env.envs  # noqa: F401
from cmd_env.envs.registration import env_ids


def _finite_tree(d):
    for v in d.values():
        if isinstance(v, dict):
            _finite_tree(v)
        else:
            assert np.all(np.isfinite(np.asarray(v, dtype=float)))


def _soak_batched(env_id, n_envs, n_steps, seed=0, **kw):
    venv = gym.make_vec(env_id, num_envs=n_envs, vectorization_mode="vector_entry_point", **kw)
    obs, _ = venv.reset(seed=seed)
    low, high = venv.single_observation_space.low, venv.single_observation_space.high
    rng = np.random.default_rng(seed)
    shape = venv.action_space.shape
    ends = 0
    for k in range(n_steps):
        a = rng.uniform(-1.2, 1.2, shape).astype(np.float32)
        obs, rew, term, trunc, info = venv.step(a)
        assert np.all(np.isfinite(obs)) and np.all(np.isfinite(rew))
        assert np.all(obs >= low) and np.all(obs <= high)
        if k % 50 == 0:
            _finite_tree({key: val for key, val in info.items() if not key.startswith("_")})
        ends += int(np.sum(term | trunc))
    venv.close()
    return ends


@pytest.mark.parametrize("env_id", env_ids(None))
@pytest.mark.parametrize("mode", ["torque", "u", "w"])
def test_short_batched_soak(env_id, mode):
    ends = _soak_batched(env_id, 32, 150, action_mode=mode, robustness={
        "sensor_noise": {"theta_p": 0.01}, "push": {"enabled": True}, "action_delay": 0.01})
    assert ends > 0


@pytest.mark.parametrize("env_id", env_ids("analytic"))
def test_short_single_env_soak(env_id):
    env = gym.make(env_id)
    obs, _ = env.reset(seed=1)
    env.action_space.seed(1)
    for _ in range(1500):
        obs, r, term, trunc, info = env.step(env.action_space.sample())
        assert np.all(np.isfinite(obs)) and np.isfinite(r) and obs in env.observation_space
        if term or trunc:
            obs, _ = env.reset()


@pytest.mark.slow
@pytest.mark.parametrize("env_id", env_ids("analytic"))
def test_million_step_soak_analytic(env_id):
    ends = _soak_batched(env_id, 1000, 1000, seed=2)  # 10^6 env steps
    assert ends > 1000


@pytest.mark.slow
@pytest.mark.parametrize("env_id", env_ids("mujoco"))
def test_soak_mujoco(env_id):
    env = gym.make(env_id)
    obs, _ = env.reset(seed=3)
    env.action_space.seed(3)
    ends = 0
    for _ in range(100_000):
        obs, r, term, trunc, info = env.step(env.action_space.sample())
        assert np.all(np.isfinite(obs)) and np.isfinite(r) and obs in env.observation_space
        if term or trunc:
            ends += 1
            obs, _ = env.reset()
    assert ends > 0
