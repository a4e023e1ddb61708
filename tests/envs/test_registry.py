"""Registry-wide checks: every registered ID passes Gymnasium's and SB3's env checkers without a
warning, is deterministic under a seed, and a wrong ID gets a suggestion."""

from __future__ import annotations

import warnings

import gymnasium as gym
import numpy as np
import pytest

import cmd_env.envs as E
from cmd_env.envs.registration import env_ids

ANALYTIC = env_ids("analytic")
MUJOCO = env_ids("mujoco")
ALL = env_ids("all")


def test_three_ids_per_task_registered_after_import():
    from cmd_env.envs.registration import TASKS

    ids = env_ids("all")  # the built-in tasks and any registered since (tests/data/tasks)
    assert ids == [f"cmd_env/{t}{alias}-v0" for t in TASKS for alias in ("", "-Analytic", "-MuJoCo")]
    for eid in ids:
        assert eid in gym.registry
    # the kwarg-selected ID and its explicit aliases differ only in the backend kwarg
    spec = gym.spec("cmd_env/BodyVelocity-v0")
    assert spec.kwargs == {}
    assert gym.spec("cmd_env/BodyVelocity-MuJoCo-v0").kwargs == {"backend": "mujoco"}
    assert gym.spec("cmd_env/BodyVelocity-Analytic-v0").kwargs == {"backend": "analytic"}
    assert spec.vector_entry_point is not None
    assert gym.spec("cmd_env/BodyVelocity-MuJoCo-v0").vector_entry_point == spec.vector_entry_point  # (batched MuJoCo)


def test_register_envs_is_idempotent():
    before = len(gym.registry)
    assert E.register_envs() == ALL
    assert len(gym.registry) == before


@pytest.mark.parametrize(
    "wrong, suggestion, err",
    [
        ("cmd_env/BodyVelocty-v0", "BodyVelocity", gym.error.NameNotFound),
        ("cmd_env/Trajectroy-v0", "Trajectory", gym.error.NameNotFound),
        ("cmd_envs/Balance-v0", "cmd_env", gym.error.NamespaceNotFound),
    ],
)
def test_wrong_id_suggests_closest(wrong, suggestion, err):
    with pytest.raises(err, match=f"Did you mean: `{suggestion}`"):
        gym.make(wrong)


def test_wrong_version_lists_available():
    with pytest.raises(gym.error.VersionNotFound, match="v0"):
        gym.make("cmd_env/Balance-v3")


@pytest.mark.parametrize("env_id", ALL)
def test_gymnasium_check_env_no_warnings(env_id):
    from gymnasium.utils.env_checker import check_env

    env = gym.make(env_id)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        check_env(env.unwrapped)  # includes the rgb_array render check via env.spec
    env.close()


@pytest.mark.parametrize("env_id", ALL)
def test_sb3_check_env_no_warnings(env_id):
    from stable_baselines3.common.env_checker import check_env

    env = gym.make(env_id)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        check_env(env.unwrapped, warn=True)
    env.close()


def _rollout(env_id, seed, n, **kw):
    env = gym.make(env_id, **kw)
    env.action_space.seed(seed)
    obs, _ = env.reset(seed=seed)
    out = [obs]
    rew = []
    for _ in range(n):
        obs, r, term, trunc, info = env.step(env.action_space.sample())
        out.append(obs)
        rew.append(r)
        if term or trunc:
            obs, _ = env.reset()
            out.append(obs)
    env.close()
    return np.array(out), np.array(rew)


@pytest.mark.parametrize("env_id", ANALYTIC)
def test_seeded_determinism_analytic(env_id):
    kw = dict(robustness=dict(sensor_noise={"theta_p": 0.01, "v_x": 0.02}, push={"enabled": True, "interval": [0.2, 0.5]},
                              param_randomization={"m_p": 0.1}))
    a1, r1 = _rollout(env_id, 7, 120, **kw)
    a2, r2 = _rollout(env_id, 7, 120, **kw)
    a3, _ = _rollout(env_id, 8, 10, **kw)
    assert np.array_equal(a1, a2) and np.array_equal(r1, r2)
    assert not np.array_equal(a1[:5], a3[:5])


@pytest.mark.parametrize("env_id", MUJOCO)
def test_seeded_determinism_mujoco(env_id):
    a1, r1 = _rollout(env_id, 3, 40)
    a2, r2 = _rollout(env_id, 3, 40)
    assert np.array_equal(a1, a2) and np.array_equal(r1, r2)


def test_import_is_light_and_module_prefixed_make_works():
    """``import cmd_env.envs`` imports neither mujoco nor torch/SB3 (they load on use), and
    Gymnasium's ``module:ID`` form registers the IDs in a fresh process."""
    import subprocess
    import sys

    code = (
        "import sys, gymnasium as gym\n"
        "env = gym.make('cmd_env.envs:cmd_env/BodyVelocity-v0')\n"
        "print(env.spec.id, 'mujoco' in sys.modules, 'torch' in sys.modules, 'stable_baselines3' in sys.modules)\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120, check=True)
    assert out.stdout.split() == ["cmd_env/BodyVelocity-v0", "False", "False", "False"]
