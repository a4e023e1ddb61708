"""configs/agents/fast/ppo.yml (the wall-clock PPO config of ``bench_agents.py --time-to-lqr``):
its values reach the learner and the env through ``cmd-bench train``'s own construction, and its
training-reward change is what the reward's closed form says (the task yaml's other weights kept)."""

from __future__ import annotations

import math

import gymnasium
import numpy as np
import pytest

from agents.hyperparams import load_hyperparams, resolve
from agents.train import TrainConfig, _Training
from cmd_env import configs_dir

FAST = configs_dir() / "agents" / "fast" / "ppo.yml"
ENV = "cmd_env/BodyVelocity-v0"
SCALE = (0.2, 0.2, 0.8)  # the config's tracking scales (the harness's 0.5 : 0.5 : 2 proportions)


def test_fast_config_builds_the_batched_learner(tmp_path):
    tr = _Training(TrainConfig(algo="ppo", env_id=ENV, seed=0, conf_file=str(FAST), n_envs=8, timesteps=1024,
                               run_dir=str(tmp_path / "run"), progress=False, tensorboard=False))
    venv = tr.build_env(0)
    try:
        model = tr.build_model(venv)
        assert (model.n_steps, model.batch_size, model.n_epochs) == (64, 4096, 3)
        assert model.learning_rate(1.0) == pytest.approx(6e-4) and model.learning_rate(0.5) == pytest.approx(3e-4)
        # VecNormalize(VecMonitor(the batched analytic VecEnv)) with the config's reward
        core_env = venv.venv.venv
        assert type(core_env).__name__ == "CMDSB3VecEnv"
        rw = core_env.config.reward
        assert tuple(rw.track_scale) == SCALE
        # the task yaml's other weights (configs/envs/body_velocity.yaml) are untouched
        assert (rw.w_alive, rw.w_track, rw.w_effort, rw.w_constraint, rw.w_fall) == (1.0, 1.0, 0.05, 0.5, 10.0)
    finally:
        venv.close()


def test_fast_config_tracking_reward_closed_form():
    hp = resolve("ppo", load_hyperparams("ppo", ENV, FAST))
    assert hp.n_envs == 256 and hp.env_kwargs == {"reward": {"track_scale": list(SCALE)}}
    env = gymnasium.make_vec(ENV, num_envs=6, vectorization_mode="vector_entry_point", **hp.env_kwargs)
    env.reset(seed=3)
    acts = np.random.default_rng(0).uniform(-0.3, 0.3, (5, 6, 4)).astype(np.float32)
    for a in acts:
        _, _, term, trunc, info = env.step(a)
        e = info["tracking_error"]
        expect = [math.exp(-sum((e[j, i] / SCALE[i]) ** 2 for i in range(3))) for j in range(6)]
        np.testing.assert_allclose(info["reward_terms"]["tracking"], expect, rtol=1e-12, atol=1e-15)
        assert not (term | trunc).any()
    env.close()
