"""Regression tests of the env-level defects of issue #9 (each reproduces one report)."""

import copy
import os
import pickle
import subprocess
import sys
import time

import gymnasium as gym
import numpy as np
import pytest

import cmd_env.envs  # noqa: F401
from cmd_env.envs import make_sb3_vec_env
from cmd_env.errors import ParameterError, StateShapeError

ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))


def _vec(n=3, **kw):
    return gym.make_vec("cmd_env/BodyVelocity-v0", num_envs=n, vectorization_mode="vector_entry_point", **kw)


# ---------------------------------------------------------------------------- batched actions
@pytest.mark.parametrize("kind", ["gym", "sb3"])
def test_batched_envs_refuse_transposed_and_flat_actions(kind):
    n, m = 3, 4
    venv = _vec(n) if kind == "gym" else make_sb3_vec_env("cmd_env/BodyVelocity-v0", n)
    venv.reset()
    step = venv.step
    good = np.zeros((n, m), np.float32)
    for bad in (good.T, good.ravel(), np.zeros((n, m + 1)), np.zeros((n, m), dtype=object)):
        with pytest.raises(StateShapeError, match="action"):
            step(bad)
    step(good)  # (and a correct one still works)


# ---------------------------------------------------------------------------- pickling / deepcopy
def _same_after_copy(env, make_copy, action, n=5):
    clone = make_copy(env)
    for _ in range(n):
        a = env.step(action)
        b = clone.step(action)
        np.testing.assert_array_equal(a[0], b[0])
        np.testing.assert_array_equal(a[1], b[1])


@pytest.mark.parametrize("make_copy", [lambda e: pickle.loads(pickle.dumps(e)), copy.deepcopy],
                         ids=["pickle", "deepcopy"])
def test_envs_pickle_and_deepcopy(make_copy, robust):
    env = gym.make("cmd_env/Balance-v0", robustness=robust)
    env.reset(seed=4)
    env.step(np.full(4, 0.1, np.float32))
    _same_after_copy(env, make_copy, np.full(4, 0.2, np.float32))
    venv = _vec(2, robustness=robust)
    venv.reset(seed=2)
    _same_after_copy(venv, make_copy, np.full((2, 4), 0.1, np.float32))
    sb3 = make_sb3_vec_env("cmd_env/Position-v0", 2, seed=1)
    sb3.reset()
    clone = make_copy(sb3)
    for _ in range(3):
        np.testing.assert_array_equal(sb3.step(np.full((2, 4), 0.1))[0], clone.step(np.full((2, 4), 0.1))[0])


def test_mujoco_env_pickles():
    env = gym.make("cmd_env/BodyVelocity-MuJoCo-v0")
    env.reset(seed=0)
    for _ in range(3):
        env.step(np.full(4, 0.1, np.float32))
    _same_after_copy(env, lambda e: pickle.loads(pickle.dumps(e)), np.full(4, 0.1, np.float32), n=3)


# ---------------------------------------------------------------------------- configuration
def test_push_enabled_must_be_a_bool():
    for bad in ("no", "false", 0, 1, None):
        with pytest.raises(ParameterError, match="robustness.push.enabled"):
            gym.make("cmd_env/Balance-v0", robustness={"push": {"enabled": bad}})


def test_reference_range_is_bounded_by_the_observation():
    with pytest.raises(ParameterError, match=r"task.ref_max\[0\].*observation 'v_x_ref'"):
        gym.make("cmd_env/BodyVelocity-v0", task={"ref_max": [1e9] * 3})
    with pytest.raises(ParameterError, match=r"task.ref_max\[2\].*phi_dot_ref"):
        gym.make("cmd_env/InertialVelocity-v0", task={"ref_max": [1, 1, 500]})
    gym.make("cmd_env/BodyVelocity-v0", task={"ref_max": [50, 50, 200]})  # the bounds themselves


def test_action_delay_longer_than_the_episode_is_refused():
    # action_delay is in seconds: 0.1 s is the whole 10-period episode, 0.09 s leaves one period
    with pytest.raises(ParameterError, match="robustness.action_delay"):
        gym.make("cmd_env/BodyVelocity-v0", episode_seconds=0.1, robustness={"action_delay": 0.1})
    gym.make("cmd_env/BodyVelocity-v0", episode_seconds=0.1, robustness={"action_delay": 0.09})
    with pytest.raises(ParameterError, match="robustness.action_delay"):
        gym.make("cmd_env/BodyVelocity-v0", robustness={"action_delay": 2})  # > 1 s: periods, not seconds


def test_max_episode_steps_is_not_an_env_option():
    from cmd_env.envs.body_velocity import BodyVelocityEnv

    with pytest.raises(ParameterError, match="episode_seconds"):
        BodyVelocityEnv(max_episode_steps=10)


def test_malformed_configs_yaml_fails_at_make_not_at_import(tmp_path, monkeypatch):
    (tmp_path / "envs").mkdir()
    bad = tmp_path / "envs" / "body_velocity.yaml"
    bad.write_text("reward: [1, 2\n  w_alive: {")
    env = dict(os.environ, CMD_BENCH_CONFIGS=str(tmp_path))
    r = subprocess.run([sys.executable, "-c", "import cmd_env.envs, gymnasium; gymnasium.spec('cmd_env/Position-v0')"],
                       env=env, cwd=ROOT, capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr
    monkeypatch.setenv("CMD_BENCH_CONFIGS", str(tmp_path))
    with pytest.raises(ParameterError, match="body_velocity.yaml"):
        gym.make("cmd_env/BodyVelocity-v0")


# ---------------------------------------------------------------------------- reset
def test_vector_env_stepped_before_reset_raises():
    from cmd_env.envs.vector import ResetNeeded

    with pytest.raises(ResetNeeded):
        _vec(2).step(np.zeros((2, 4)))
    with pytest.raises(ResetNeeded):
        make_sb3_vec_env("cmd_env/BodyVelocity-v0", 2).step(np.zeros((2, 4)))


def test_vector_reset_options_are_checked_like_the_single_env():
    with pytest.raises(ParameterError, match="options.foo"):
        gym.make("cmd_env/BodyVelocity-v0").reset(options={"foo": 1})
    with pytest.raises(ParameterError, match="options.foo"):
        _vec(2).reset(options={"foo": 1})
    venv = _vec(2)
    obs, _ = venv.reset(seed=0, options={"p": [0, 0, 0, 0.1], "v": [0.2, 0, 0, 0]})
    np.testing.assert_allclose(obs[:, 0], 0.1, rtol=1e-6)  # theta_p
    np.testing.assert_allclose(obs[:, 2], 0.2, rtol=1e-6)  # v_x


@pytest.mark.parametrize("env_id", ["cmd_env/BodyVelocity-v0", "cmd_env/BodyVelocity-MuJoCo-v0"])
def test_reset_state_is_range_checked(env_id):
    env = gym.make(env_id)
    with pytest.raises(ParameterError, match=r"options\['p'\]\[3\].*fall_threshold = 1.2"):
        env.reset(options={"p": [0, 0, 0, 100.0]})
    with pytest.raises(ParameterError, match=r"options\['v'\]\[0\].*50"):
        env.reset(options={"v": [60.0, 0, 0, 0]})
    with pytest.raises(StateShapeError, match="options\\['p'\\]"):
        env.reset(options={"p": "abcd"})
    obs, _ = env.reset(options={"p": [0, 0, 0, 0.3]})
    assert obs[0] == pytest.approx(0.3, abs=1e-3)


# ---------------------------------------------------------------------------- actions
def test_single_env_reports_the_shape_passed():
    env = gym.make("cmd_env/BodyVelocity-v0")
    env.reset(seed=0)
    with pytest.raises(StateShapeError, match=r"shape \(4,\).*got shape \(3,\)") as e:
        env.step(np.zeros(3))
    assert "(1, 3)" not in str(e.value)


def test_read_only_action_is_copied_not_recompiled():
    env = gym.make("cmd_env/BodyVelocity-v0").unwrapped
    step = env.core.fused_module.step  # the task's generated fused step
    env.reset(seed=0)
    env.step(np.zeros(4, np.float64))
    env.step(np.zeros(4, np.float32))
    n_sig = len(step.signatures)
    a = np.full(4, 0.3)
    a.flags.writeable = False
    env2 = copy.deepcopy(env)
    r1 = env.step(a)
    r2 = env2.step(a.copy())
    assert len(step.signatures) == n_sig  # no new specialisation compiled
    np.testing.assert_array_equal(r1[0], r2[0])


# ---------------------------------------------------------------------------- import / registration
def test_import_cmd_env_registers_when_gymnasium_is_imported():
    code = ("import importlib, sys, gymnasium; importlib.import_module('cmd_env');"  # rl-zoo3's --gym-packages
            "s = gymnasium.spec('cmd_env/BodyVelocity-v0'); assert s.vector_entry_point;"
            "assert 'numba' not in sys.modules, 'registration imported numba'")
    r = subprocess.run([sys.executable, "-c", code], cwd=ROOT, capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr
    r = subprocess.run([sys.executable, "-c", "import sys, cmd_env; assert 'gymnasium' not in sys.modules"],
                       cwd=ROOT, capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr


def test_rl_zoo3_finds_the_ids():
    import importlib.util

    if importlib.util.find_spec("rl_zoo3") is None:  # (not imported here: its import has global side effects)
        pytest.skip("rl_zoo3 not installed")
    code = ("import gymnasium; from rl_zoo3.utils import get_wrapper_class; import importlib;"
            "importlib.import_module('cmd_env'); from rl_zoo3.utils import ALGOS;"
            "assert 'cmd_env/Balance-v0' in gymnasium.registry")
    r = subprocess.run([sys.executable, "-c", code], cwd=ROOT, capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr


@pytest.mark.slow
def test_first_mujoco_reset_and_steps_say_they_compile(tmp_path):
    """A fresh numba cache (what an install or an edit of cmd_env leaves): the first MuJoCo
    reset compiles the MuJoCo kernels for ~20-30 s and the first steps for ~15 s more. Each
    such call prints the compile notice instead of staying silent: the single env's reset,
    control period and the step after it, and the vector env's batched step."""
    code = ("import numpy as np, gymnasium as gym, cmd_env.envs\n"
            "e = gym.make('cmd_env/BodyVelocity-MuJoCo-v0'); e.reset(seed=0)\n"
            "e.step(np.zeros(e.action_space.shape, np.float32))\n"
            "v = gym.make_vec('cmd_env/BodyVelocity-MuJoCo-v0', num_envs=2, vectorization_mode='vector_entry_point')\n"
            "v.reset(seed=0); v.step(np.zeros(v.action_space.shape, np.float32))\n")
    # (every first call that compiles for more than 0.2 s announces itself: the batch step's ~2 s too)
    env = dict(os.environ, NUMBA_CACHE_DIR=str(tmp_path / "numba"), CMD_BENCH_COMPILE_NOTICE_AFTER="0.2")
    r = subprocess.run([sys.executable, "-c", code], cwd=ROOT, env=env, capture_output=True, text=True, timeout=900)
    assert r.returncode == 0, r.stderr
    for what in ("reset of a MuJoCo model", "control period of a MuJoCo model",
                 "step of BodyVelocity after a MuJoCo step", "step of a MuJoCo batch"):
        assert f"({what}; first use after an install" in r.stderr, (what, r.stderr)
    assert r.stderr.count("compiled in") >= 4, r.stderr


def test_compile_notice_on_slow_first_calls(capfd):
    from cmd_env.envs.core import _CompileNotice

    with _CompileNotice("test-slow", after=0.05):
        time.sleep(0.3)
    err = capfd.readouterr().err
    assert "compiling the environment kernels" in err and "compiled in" in err
    with _CompileNotice("test-fast", after=5.0):
        pass
    assert capfd.readouterr().err == ""
