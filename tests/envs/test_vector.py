"""The batched analytic env equals N independent single envs step for step.

Second implementations: Gymnasium's ``SyncVectorEnv`` (autoreset logic, seeding ``s + i``) and
SB3's ``DummyVecEnv`` (``terminal_observation``, ``TimeLimit.truncated``) over N single envs
made by ``gymnasium.make`` (with its ``TimeLimit``). Every robustness option is on, so the
per-env random streams (noise, bias, pushes, parameters) are compared too.
"""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.vector import AutoresetMode

import cmd_env.envs  # noqa: F401
from cmd_env.envs.registration import TASKS



def _compare(env_id, mode, n_envs, n_steps, kw, seed=3, action_mode="torque"):
    kw = dict(kw, action_mode=action_mode)
    venv = gym.make_vec(env_id, num_envs=n_envs, vectorization_mode="vector_entry_point", autoreset_mode=mode, **kw)
    ref = gym.make_vec(env_id, num_envs=n_envs, vectorization_mode="sync", vector_kwargs={"autoreset_mode": mode}, **kw)
    o1, _ = venv.reset(seed=seed)
    o2, _ = ref.reset(seed=seed)
    assert np.array_equal(o1, o2)
    rng = np.random.default_rng(0)
    dones = 0
    for k in range(n_steps):
        a = rng.uniform(-1.1, 1.1, venv.action_space.shape).astype(np.float32)
        r1, r2 = venv.step(a), ref.step(a)
        for x, y in zip(r1[:4], r2[:4]):
            assert np.array_equal(x, y), f"step {k}"
        for key in ("cost", "fell"):
            m = r2[4].get(f"_{key}", np.zeros(n_envs, dtype=bool))  # absent: every env was reset
            assert np.array_equal(r1[4][f"_{key}"], m)
            if m.any():
                assert np.array_equal(r1[4][key][m], r2[4][key][m])
        if mode == AutoresetMode.SAME_STEP and "final_obs" in r2[4]:
            m = r2[4]["_final_obs"]
            assert np.array_equal(r1[4]["_final_obs"], m)
            for i in np.nonzero(m)[0]:
                assert np.array_equal(r1[4]["final_obs"][i], r2[4]["final_obs"][i])
        dones += int(np.sum(r1[2] | r1[3]))
    venv.close()
    ref.close()
    return dones


@pytest.mark.parametrize("task", list(TASKS))
@pytest.mark.parametrize("mode", [AutoresetMode.NEXT_STEP, AutoresetMode.SAME_STEP])
def test_batched_equals_sync_vector_env(task, mode, robust):
    dones = _compare(f"cmd_env/{task}-v0", mode, 4, 90, dict(max_episode_steps=25, robustness=robust))
    assert dones >= 4  # resets (falls and time limits) were exercised


@pytest.mark.parametrize("action_mode", ["u", "w"])
def test_batched_equals_sync_other_action_modes(action_mode, robust):
    dones = _compare("cmd_env/BodyVelocity-v0", AutoresetMode.NEXT_STEP, 4, 80,
                     dict(max_episode_steps=25, robustness=robust), action_mode=action_mode)
    assert dones >= 4


def test_batched_equals_sync_without_robustness():
    # the compiled-model path (uniform parameters) rather than the per-env-constant path
    dones = _compare("cmd_env/Trajectory-v0", AutoresetMode.NEXT_STEP, 6, 150, dict(max_episode_steps=40))
    assert dones >= 6


def test_seed_list_and_partial_reset():
    venv = gym.make_vec("cmd_env/Balance-v0", num_envs=3, vectorization_mode="vector_entry_point")
    ref = gym.make_vec("cmd_env/Balance-v0", num_envs=3, vectorization_mode="sync")
    o1, _ = venv.reset(seed=[5, 9, 2])
    o2, _ = ref.reset(seed=[5, 9, 2])
    assert np.array_equal(o1, o2)
    mask = np.array([False, True, False])
    o1, i1 = venv.reset(seed=[None, 11, None], options={"reset_mask": mask})
    o2, i2 = ref.reset(seed=[None, 11, None], options={"reset_mask": mask.copy()})
    assert np.array_equal(o1, o2)
    assert np.array_equal(i1["_t"], mask)


def test_sb3_vec_env_equals_dummy_vec_env(robust):
    from stable_baselines3.common.vec_env import DummyVecEnv

    from cmd_env.envs.sb3 import make_sb3_vec_env

    env_id = "cmd_env/Position-v0"
    kw = dict(robustness=robust)
    n = 4
    ref = DummyVecEnv([lambda: gym.make(env_id, max_episode_steps=35, **kw) for _ in range(n)])
    ref.seed(11)
    venv = make_sb3_vec_env(env_id, n, seed=11, max_episode_steps=35, **kw)
    o1, o2 = venv.reset(), ref.reset()
    assert np.array_equal(o1, o2)
    rng = np.random.default_rng(1)
    n_term = n_trunc = 0
    for k in range(100):
        a = rng.uniform(-1, 1, (n, 4)).astype(np.float32)
        s1, r1, d1, inf1 = venv.step(a)
        s2, r2, d2, inf2 = ref.step(a)
        assert np.array_equal(s1, s2) and np.array_equal(r1, r2) and np.array_equal(d1, d2), k
        for a_i, b_i in zip(inf1, inf2):
            assert a_i["TimeLimit.truncated"] == b_i["TimeLimit.truncated"]
            assert ("terminal_observation" in a_i) == ("terminal_observation" in b_i)
            if "terminal_observation" in a_i:
                assert np.array_equal(a_i["terminal_observation"], b_i["terminal_observation"])
                n_trunc += a_i["TimeLimit.truncated"]
                n_term += not a_i["TimeLimit.truncated"]
            assert a_i["cost"] == b_i["cost"]
    assert n_term > 0 and n_trunc > 0  # both kinds of episode end were compared


def test_sb3_vec_env_works_with_sb3_algorithms():
    from stable_baselines3 import PPO
    from stable_baselines3.common.vec_env import VecMonitor

    from cmd_env.envs.sb3 import make_sb3_vec_env

    venv = VecMonitor(make_sb3_vec_env("cmd_env/Balance-v0", 8, seed=0))
    model = PPO("MlpPolicy", venv, n_steps=32, batch_size=64, n_epochs=1, verbose=0, seed=0, device="cpu")
    model.learn(256)
    obs = venv.reset()
    act, _ = model.predict(obs, deterministic=True)
    assert act.shape == (8, 4) and np.all(np.abs(act) <= 1)


def test_vector_env_spaces_and_metadata():
    venv = gym.make_vec("cmd_env/Trajectory-v0", num_envs=7, vectorization_mode="vector_entry_point")
    single = gym.make("cmd_env/Trajectory-v0")
    assert venv.single_observation_space == single.observation_space
    assert venv.single_action_space == single.action_space
    assert venv.observation_space.shape == (7, single.observation_space.shape[0])
    assert venv.metadata["autoreset_mode"] == AutoresetMode.NEXT_STEP
    # default registration: the vector entry point is the default vectorization mode
    venv2 = gym.make_vec("cmd_env/Trajectory-v0", num_envs=2)
    assert type(venv2).__name__ == "TrajectoryVectorEnv"


@pytest.mark.parametrize("task,action_mode", [("Balance", "torque"), ("BodyVelocity", "u"), ("InertialVelocity", "w"),
                                              ("Position", "torque")])
def test_batched_equals_sync_without_robustness_each_task(task, action_mode):
    # the option-off fast paths of the core (no saturation branch in torque mode, segment
    # schedule of the piecewise references, no noise / delay / lag / push code) against N single envs
    dones = _compare(f"cmd_env/{task}-v0", AutoresetMode.NEXT_STEP, 4, 70, dict(max_episode_steps=20),
                     action_mode=action_mode)
    assert dones >= 4


def test_segment_schedule_equals_direct_count():
    # the incremental segment lookup (re-evaluated only when the next start is reached) against
    # the direct definition seg = #(starts <= t + 1e-9) - 1, over several episodes with resets
    from cmd_env.envs.body_velocity import BodyVelocityTask
    from cmd_env.envs.tasks import NO_INDEX, PiecewiseOptions

    n, dt = 5, 0.01
    opts = PiecewiseOptions(segment_duration=(0.05, 0.2))
    opts.validate("task")
    task = BodyVelocityTask(n, opts, dt, horizon=1.0)
    rng_ = np.random.default_rng(0)
    t = np.zeros(n)
    idx = np.arange(n)
    task.reset(idx, rng_.integers(0, 2**63, n, dtype=np.uint64))
    type(task).update_kernel(task.R, idx, t)
    for _ in range(300):
        t += dt
        ends = np.nonzero(rng_.uniform(size=n) < 0.01)[0]
        type(task).update_kernel(task.R, NO_INDEX, t)  # (empty index: every env whose next start is due)
        seg = np.sum(task.starts <= t[:, None] + 1e-9, axis=1) - 1
        assert np.array_equal(task.ref, task.values[np.arange(n), seg])
        if ends.size:  # a reset mid-run, as the vector env's autoreset does
            t[ends] = 0.0
            task.reset(ends, rng_.integers(0, 2**63, ends.size, dtype=np.uint64))
            type(task).update_kernel(task.R, ends, t)
    assert t.max() > 1.0  # past the horizon too: the last segment holds


def test_segment_draws_equal_one_draw_per_segment():
    # the compiled schedule draw against its definition in numpy: segment c uses draw number
    # c + 1 of the reference stream (u_0 duration, u_1..3 values, u_4 < zero_prob zeroes them)
    from cmd_env.envs import rng
    from cmd_env.envs.tasks import draw_segments

    keys = np.array([3, 2**63 + 5, 77], dtype=np.uint64)
    K, lo, hi, scale, zp = 6, 0.5, 2.0, np.array([0.5, 0.4, 2.0]), 0.3
    starts, values = np.full((5, K), -1.0), np.full((5, K, 3), -1.0)
    idx = np.array([4, 0, 2])
    draw_segments(keys, idx, 5, lo, hi, scale, zp, starts, values)
    u = np.stack([rng.uniform(keys, rng.STREAM_REFERENCE, c + 1, 5) for c in range(K)], axis=1)
    dur = lo + (hi - lo) * u[:, :, 0]
    want_starts = np.concatenate([np.zeros((3, 1)), np.cumsum(dur[:, :-1], axis=1)], axis=1)
    want_values = (2 * u[:, :, 1:4] - 1) * scale
    want_values[u[:, :, 4] < zp] = 0.0
    assert np.array_equal(starts[idx], want_starts) and np.array_equal(values[idx], want_values)
    assert (starts[[1, 3]] == -1).all() and (values[[1, 3]] == -1).all()  # other envs untouched
    assert (want_values == 0).all(axis=2).any()  # the zero_prob branch was exercised


@pytest.mark.parametrize("n_w", [3, 5])
def test_batched_equals_sync_other_wheel_counts_privileged(n_w, robust):
    # 3- and 5-wheel designs (the kernels size every wheel loop from n_w) with the privileged
    # observation, in the torque and u modes
    from cmd_env.errors import ParameterError
    from cmd_env.model import CMDParams

    rng_ = np.random.default_rng(n_w)
    while True:  # a valid asymmetric design, as tests/model/test_dynamics.py draws them
        alpha = rng_.uniform(0.3, 1.2, n_w) * rng_.choice([-1, 1], n_w)
        try:
            prm = CMDParams.paper(alpha=tuple(alpha), l=tuple(np.sort(rng_.uniform(-0.2, 0.2, n_w))))
            break
        except ParameterError:
            continue
    for action_mode in ("torque", "u"):
        kw = dict(max_episode_steps=25, robustness=robust, params=prm, privileged=True)
        dones = _compare("cmd_env/Position-v0", AutoresetMode.NEXT_STEP, 3, 60, kw, action_mode=action_mode)
        assert dones >= 3
    env = gym.make("cmd_env/Position-v0", params=prm, privileged=True)
    assert env.action_space.shape == (n_w,) and env.observation_space.shape == (5 + 6 + 9,)
