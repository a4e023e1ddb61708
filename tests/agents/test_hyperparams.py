"""rl-zoo YAML entries -> SB3 arguments (agents.hyperparams), and the shipped config files."""

from __future__ import annotations

import pytest
import yaml

from agents.hyperparams import ALGOS, algo_class, default_conf_file, load_hyperparams, resolve
from cmd_env.errors import ParameterError

ENV_ID = "cmd_env/BodyVelocity-v0"


def test_zoo_strings_are_turned_into_objects():
    raw = {"n_timesteps": 1e4, "n_envs": 8, "normalize": "dict(norm_obs=True, norm_reward=False)",
           "gamma": 0.98, "policy_kwargs": "dict(log_std_init=-1.0, net_arch=dict(pi=[8], vf=[8]), "
           "activation_fn=nn.Tanh)", "learning_rate": "lin_0.001", "clip_range": 0.1, "n_steps": 32}
    hp = resolve("ppo", raw)
    assert hp.n_timesteps == 10_000 and isinstance(hp.n_timesteps, int) and hp.n_envs == 8
    assert hp.normalize and hp.normalize_kwargs == {"norm_obs": True, "norm_reward": False, "gamma": 0.98}
    import torch.nn as nn

    assert hp.model_kwargs["policy_kwargs"] == {"log_std_init": -1.0, "net_arch": {"pi": [8], "vf": [8]},
                                                "activation_fn": nn.Tanh}
    lr = hp.model_kwargs["learning_rate"]  # zoo: lin_x is x * progress_remaining
    assert lr(1.0) == pytest.approx(1e-3) and lr(0.25) == pytest.approx(2.5e-4) and lr(0.0) == 0.0
    assert hp.model_kwargs["clip_range"](0.3) == 0.1
    assert hp.model_kwargs["policy"] == "MlpPolicy"
    assert "n_timesteps" not in hp.model_kwargs and "normalize" not in hp.model_kwargs


def test_off_policy_keys():
    hp = resolve("td3", {"n_timesteps": 100, "train_freq": [1, "episode"], "noise_type": "normal", "noise_std": 0.2})
    assert hp.model_kwargs["train_freq"] == (1, "episode")
    noise = hp.make_action_noise(3)
    assert noise._sigma.tolist() == [0.2, 0.2, 0.2] and noise._mu.tolist() == [0.0, 0.0, 0.0]
    assert "noise_type" not in hp.model_kwargs


def test_cli_overrides_win():
    hp = resolve("ppo", {"n_timesteps": 100, "n_envs": 8}, n_timesteps=64, n_envs=2)
    assert (hp.n_timesteps, hp.n_envs) == (64, 2)


@pytest.mark.parametrize("raw, field", [
    ({"n_timesteps": 10, "n_step": 32}, "n_step"),                       # typo of n_steps
    ({"n_timesteps": 10, "env_wrapper": "x.Y"}, "env_wrapper"),          # refused zoo key
    ({"n_timesteps": 10, "policy_kwargs": "dict(net_arch=[8]"}, "policy_kwargs"),  # bad Python
    ({"n_timesteps": 10, "policy_kwargs": "__import__('os')"}, "policy_kwargs"),  # no builtins
    ({"n_timesteps": 10, "learning_rate": "exp_3"}, "learning_rate"),
    ({"n_timesteps": 0}, "n_timesteps"),
    ({"n_timesteps": 10, "n_envs": 0}, "n_envs"),
])
def test_bad_entries_name_the_field(raw, field):
    with pytest.raises(ParameterError) as info:
        resolve("ppo", raw)
    assert info.value.field == field


def test_typo_suggests_the_constructor_argument():
    with pytest.raises(ParameterError, match="did you mean 'n_steps'"):
        resolve("ppo", {"n_timesteps": 10, "n_step": 32})


def test_unknown_algo_suggests():
    with pytest.raises(ParameterError, match="did you mean 'ppo'"):
        algo_class("ppo2")


def test_entry_lookup_falls_back_to_default(tmp_path):
    path = tmp_path / "x.yml"
    path.write_text(yaml.safe_dump({"default": {"n_timesteps": 7}, ENV_ID: {"n_timesteps": 9}}))
    assert load_hyperparams("ppo", ENV_ID, path)["n_timesteps"] == 9
    assert load_hyperparams("ppo", "cmd_env/Position-v0", path)["n_timesteps"] == 7
    path.write_text(yaml.safe_dump({ENV_ID: {"n_timesteps": 9}}))
    with pytest.raises(ParameterError, match="BodyVelocity"):
        load_hyperparams("ppo", "cmd_env/BodyVelocty-v0", path)


@pytest.mark.parametrize("algo", ["ppo", "sac", "td3", "tqc"])
def test_shipped_files_resolve_for_every_task(algo):
    import cmd_env.envs

    path = default_conf_file(algo)
    assert path.is_file() and algo in ALGOS
    data = yaml.safe_load(path.read_text())
    for env_id in cmd_env.envs.env_ids(None):  # the 5 kwarg-selected IDs
        assert env_id in data, f"{path.name} has no entry for {env_id}"
        hp = resolve(algo, load_hyperparams(algo, env_id))
        assert hp.n_timesteps >= 1e5 and hp.normalize
