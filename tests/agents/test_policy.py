"""The Policy adapter: a trained run is evaluated like a baseline (same protocol)."""

from __future__ import annotations

import numpy as np

from baselines.policy import Policy

ENV_ID = "cmd_env/BodyVelocity-v0"


def test_sb3_policy_equals_sb3s_own_loading_route(tmp_path, tiny_conf, monkeypatch):
    """Second route: SB3's VecNormalize.load on an env + model.predict on normalised obs."""
    import tempfile

    from stable_baselines3 import PPO
    from stable_baselines3.common.vec_env import VecNormalize

    from agents.policy import load_policy
    from agents.train import TrainConfig, train
    from agents.vec import make_base_venv

    conf = tiny_conf("ppo", n_timesteps=256, n_envs=4, n_steps=32)  # 128 per rollout
    tmp = tmp_path / "systemp"
    tmp.mkdir()
    monkeypatch.setattr(tempfile, "tempdir", str(tmp))  # SB3's default logger writes SB3-<date> here
    train(TrainConfig(algo="ppo", env_id=ENV_ID, conf_file=conf, run_dir=str(tmp_path / "p"), progress=False,
                      tensorboard=False, eval_episodes=0, checkpoint_freq=128))
    train(TrainConfig(algo="ppo", env_id=ENV_ID, run_dir=str(tmp_path / "p"), resume=True, timesteps=384,
                      progress=False, tensorboard=False, eval_episodes=0, checkpoint_freq=128))
    # without TensorBoard the logger writes nothing outside the run directory (SB3's default
    # creates an empty SB3-<date> directory in the temp dir on every learn)
    assert [d.name for d in tmp.glob("SB3-*")] == []
    pol = load_policy(tmp_path / "p")
    assert isinstance(pol, Policy) and pol.dt == 0.01
    venv = VecNormalize.load(str(tmp_path / "p" / "final" / "vecnormalize.pkl"), make_base_venv(ENV_ID, 4, seed=0))
    venv.training = False
    model = PPO.load(tmp_path / "p" / "final" / "model.zip")
    obs = make_base_venv(ENV_ID, 4, seed=9).reset()
    assert venv.obs_rms.count > 256  # statistics were learned, so normalising changes obs
    a_ref, _ = model.predict(venv.normalize_obs(obs), deterministic=True)
    a, state = pol.predict(obs, episode_start=np.ones(4, dtype=bool))
    np.testing.assert_array_equal(a, a_ref)
    assert state is None
    pol.reset()
    latest = load_policy(tmp_path / "p", which="latest")  # a checkpoint (before the resumed final)
    assert latest.model.num_timesteps < model.num_timesteps


def test_quick_evaluate_scores_a_baseline_shaped_policy(linear_base):
    from agents.evaluate import quick_evaluate

    ev = quick_evaluate(linear_base(), ENV_ID, n_episodes=3, seed=1000)
    ev2 = quick_evaluate(linear_base(), ENV_ID, n_episodes=3, seed=1000)
    assert ev == ev2  # seeded
    assert len(ev["return"]) == 3 and all(1 <= n <= 1000 for n in ev["length"])
    assert all(f or n == 1000 for f, n in zip(ev["fell"], ev["length"]))  # an episode ends by a fall or time
    assert len(ev["mean_tracking_rms"]) == 3
