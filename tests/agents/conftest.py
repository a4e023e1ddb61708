"""Shared fixtures of the agents tests: tiny rl-zoo YAML files and a linear base policy."""

from __future__ import annotations

import os

import numpy as np
import pytest
import yaml

os.environ.setdefault("OMP_NUM_THREADS", "1")

ENV_ID = "cmd_env/BodyVelocity-v0"

TINY = {
    "ppo": {"n_envs": 4, "n_timesteps": 512, "policy": "MlpPolicy", "normalize": True, "n_steps": 64,
            "batch_size": 128, "n_epochs": 2, "learning_rate": "lin_3e-4",
            "policy_kwargs": "dict(net_arch=dict(pi=[16, 16], vf=[16, 16]))"},
    "sac": {"n_envs": 2, "n_timesteps": 300, "policy": "MlpPolicy", "normalize": True, "buffer_size": 5000,
            "learning_starts": 100, "batch_size": 32, "train_freq": 1, "gradient_steps": 1,
            "policy_kwargs": "dict(net_arch=[16, 16])"},
    "td3": {"n_envs": 2, "n_timesteps": 300, "policy": "MlpPolicy", "buffer_size": 5000,
            "learning_starts": 100, "batch_size": 32, "noise_type": "normal", "noise_std": 0.1,
            "policy_kwargs": "dict(net_arch=[16, 16])"},
}


@pytest.fixture
def tiny_conf(tmp_path):
    """``tiny_conf(algo, **overrides)`` -> path of a zoo YAML file with a tiny entry for ENV_ID."""

    def make(algo, **overrides):
        entry = dict(TINY[algo], **overrides)
        path = tmp_path / f"{algo}.yml"
        path.write_text(yaml.safe_dump({ENV_ID: entry}))
        return str(path)

    return make


class LinearBase:
    """A fixed linear feedback on the observation, batched: ``a = clip(K o + b)`` -- a stand-in
    base controller for the residual machinery (any Policy with a batched predict)."""

    dt = 0.01

    def __init__(self, obs_dim=11, act_dim=4, seed=0, fail_theta=None):
        rng = np.random.default_rng(seed)
        self.K = 0.3 * rng.standard_normal((act_dim, obs_dim))
        self.b = 0.1 * rng.standard_normal(act_dim)
        self.fail_theta = fail_theta
        self.calls = 0

    def predict(self, observation, state=None, episode_start=None, deterministic=True):
        from cmd_env.errors import InfeasibleError

        obs = np.asarray(observation, dtype=np.float64)
        self.calls += 1
        if self.fail_theta is not None and np.any(np.abs(obs[..., 0]) > self.fail_theta):
            raise InfeasibleError(f"|theta_p| > {self.fail_theta}")
        return np.clip(obs @ self.K.T + self.b, -1.0, 1.0), None

    def reset(self):
        return None


@pytest.fixture
def linear_base():
    return LinearBase
