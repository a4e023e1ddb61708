"""One file per task: a task module outside the package registers itself and runs everywhere.

tests/data/tasks/spin_task.py declares a task (reference update, observation/error, reward and
termination kernels, defaults) and nothing else; no package file knows about it. It must
register its IDs, pass Gymnasium's and SB3's env checkers, run single and batched (batched == N
single envs) through the fused compiled step generated from its kernels, and score with its own
reward (checked against the formula in its docstring, written out here in numpy) and terminate
by its own rule.
"""

import importlib
import os
import sys
import warnings

import gymnasium as gym
import numpy as np
import pytest

import cmd_env.envs  # noqa: F401
from cmd_env.envs.tasks import TASKS

DATA = os.path.join(os.path.dirname(os.path.dirname(os.path.abspath(__file__))), "data", "tasks")


@pytest.fixture(scope="module")
def spin():
    from cmd_env.envs import registration

    sys.path.insert(0, DATA)
    try:
        yield importlib.import_module("spin_task")
    finally:  # unregister, so later tests see the built-in tasks only
        sys.path.remove(DATA)
        for eid in [i for i in gym.registry if i.startswith("cmd_env/SpinTest")]:
            del gym.registry[eid]
        TASKS.pop("SpinTest", None)
        registration._EXTRA.pop("SpinTest", None)


def test_one_file_task_registers(spin):
    assert TASKS["SpinTest"] is spin.SpinTestTask
    for eid in ("cmd_env/SpinTest-v0", "cmd_env/SpinTest-Analytic-v0", "cmd_env/SpinTest-MuJoCo-v0"):
        assert eid in gym.registry
    env = gym.make("cmd_env/SpinTest-v0")
    assert env.unwrapped.max_episode_steps == 300  # its own defaults: 3 s
    assert env.observation_space.shape == (7,)


def test_one_file_task_passes_both_env_checkers(spin):
    from gymnasium.utils.env_checker import check_env
    from stable_baselines3.common.env_checker import check_env as sb3_check

    with warnings.catch_warnings():
        warnings.simplefilter("error")
        check_env(gym.make("cmd_env/SpinTest-v0").unwrapped, skip_render_check=True)
        sb3_check(gym.make("cmd_env/SpinTest-v0"), warn=True)


def test_one_file_task_fused_batched_and_single(spin):
    n, steps = 3, 120  # 1.2 s from rest, tiny actions: upright throughout (checked)
    rest = {"p": np.zeros(4), "v": np.zeros(4)}
    venv = gym.make_vec("cmd_env/SpinTest-v0", num_envs=n, vectorization_mode="vector_entry_point")
    core = venv.core
    assert core.fused_module.__name__.startswith("cmd_env_fused_spin_task")  # generated from its kernels
    singles = [gym.make("cmd_env/SpinTest-v0") for _ in range(n)]
    obs_v, _ = venv.reset(seed=7, options=rest)
    for i, e in enumerate(singles):
        np.testing.assert_array_equal(e.reset(seed=7 + i, options=rest)[0], obs_v[i])
    rng = np.random.default_rng(0)
    for k in range(steps):
        a = rng.uniform(-1e-4, 1e-4, (n, 4)).astype(np.float32)
        obs_v, rew_v, term_v, trunc_v, info_v = venv.step(a)
        for i, e in enumerate(singles):
            o, r, te, tr, info = e.step(a[i])
            np.testing.assert_array_equal(o, obs_v[i])
            assert r == rew_v[i] and te == term_v[i] and not te
            # its own reward: 1 + exp(-(e / 0.5)^2) - 0.1 mean(tau / tau_max)^2, no constraint term
            want = 1 + np.exp(-(info["tracking_error"][0] / 0.5) ** 2) - 0.1 * np.mean(info["tau"] ** 2)
            assert r == pytest.approx(want, rel=1e-12, abs=1e-12)
            assert info["reward_terms"]["constraint"] == 0.0 and info["reward_terms"]["alive"] == 1.0
    # the task's reference (a step at 1 s) is what the observation and info show
    assert info["reference"][0] == 0.5 and o[5] == np.float32(0.5)
    assert info["tracking_error"][0] == pytest.approx(0.5 - info["v"][2])


def test_one_file_task_terminates_by_its_own_rule(spin):
    # its termination: |theta_p| > 1 rad (the built-in tasks' fall_threshold is 1.2 rad)
    env = gym.make("cmd_env/SpinTest-v0")
    env.reset(seed=0, options={"p": [0, 0, 0, 0.9], "v": [0, 0, 0, 0]})
    for k in range(200):
        _, r, te, tr, info = env.step(np.zeros(4, np.float32))
        if te:
            break
    assert te and info["fell"] and 1.0 < abs(info["p"][3]) <= 1.2
    assert info["reward_terms"]["fall"] == -5.0


def test_task_without_reward_or_termination_is_refused():
    from cmd_env.envs.tasks import Task, register_task

    class NoReward(Task):
        name = "NoRewardTest"

    with pytest.raises(TypeError, match="(termination|reward)_kernel is not set"):
        register_task(NoReward, gym_ids=False)
    assert "NoRewardTest" not in TASKS
