"""The batched MuJoCo backend behind the Gymnasium VectorEnv and the SB3 VecEnv.

Known answer: env ``i`` of a batch equals a single MuJoCo env seeded the same way (Gymnasium's
``SyncVectorEnv`` / SB3's ``DummyVecEnv`` of single envs), bit for bit, including the
constraint values (roll, wheel lift-off) that only the MuJoCo backend has.
"""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

import cmd_env.envs  # noqa: F401  (registers the IDs)
from cmd_env.mujoco.batch import MujocoBatch

ID = "cmd_env/BodyVelocity-MuJoCo-v0"
KW = dict(dt=0.01, episode_seconds=0.3)  # 30 periods: one autoreset inside the run


def _actions(rng, n, shape):
    return [rng.uniform(-0.6, 0.6, (n,) + shape).astype(np.float32) for _ in range(45)]


def test_gymnasium_vector_env_on_mujoco_equals_single_envs():
    n = 3
    vec = gym.make_vec(ID, num_envs=n, vectorization_mode="vector_entry_point", **KW)
    ref = gym.vector.SyncVectorEnv([lambda: gym.make(ID, disable_env_checker=True, **KW) for _ in range(n)])
    assert isinstance(vec.unwrapped.core.backend, MujocoBatch)
    assert vec.unwrapped.constraint_spec.roll is not None
    o1, _ = vec.reset(seed=11)
    o2, _ = ref.reset(seed=11)
    np.testing.assert_array_equal(o1, o2)
    done_seen = False
    for a in _actions(np.random.default_rng(0), n, vec.single_action_space.shape):
        r1 = vec.step(a)
        r2 = ref.step(a)
        for x, y in zip(r1[:4], r2[:4]):
            np.testing.assert_array_equal(x, y)
        m = r2[4]["_constraint_values"]  # (the envs that stepped; a reset env has no values)
        np.testing.assert_array_equal(r1[4]["_constraint_values"], m)
        for k in ("roll", "lift_off", "phi_ddot", "v_x_dot"):
            np.testing.assert_array_equal(r1[4]["constraint_values"][k][m], r2[4]["constraint_values"][k][m])
        done_seen |= bool(np.any(r1[2] | r1[3]))
    assert done_seen
    vec.close()
    ref.close()


def test_sb3_vec_env_on_mujoco_equals_dummy_vec_env():
    from stable_baselines3.common.vec_env import DummyVecEnv

    from cmd_env.envs.sb3 import CMDSB3VecEnv

    n = 2
    vec = CMDSB3VecEnv(ID, n, **KW)
    ref = DummyVecEnv([lambda: gym.make(ID, disable_env_checker=True, **KW) for _ in range(n)])
    vec.seed(4)
    ref.seed(4)
    np.testing.assert_array_equal(vec.reset(), ref.reset())
    for a in _actions(np.random.default_rng(1), n, vec.action_space.shape):
        o1, r1, d1, i1 = vec.step(a)
        o2, r2, d2, i2 = ref.step(a)
        np.testing.assert_array_equal(o1, o2)
        np.testing.assert_array_equal(r1, r2)
        np.testing.assert_array_equal(d1, d2)
        for a_, b_ in zip(i1, i2):
            if "terminal_observation" in b_:
                np.testing.assert_array_equal(a_["terminal_observation"], b_["terminal_observation"])
    vec.close()
    ref.close()


def test_batch_results_do_not_depend_on_the_thread_count_and_it_pickles():
    import pickle

    from cmd_env.model.params import CMDParams

    P = CMDParams.paper()
    tau = np.array([[0.3, -0.2, 0.1, 0.4], [-0.3, 0.2, 0.5, -0.1], [0.1, 0.1, -0.1, -0.1]])
    outs = []
    for nt in (1, 2, 3):
        b = MujocoBatch(P, 3, 0.01, n_threads=nt)
        b.reset_state(np.arange(3), np.zeros((3, 4)), np.array([[0.3, 0, 0, 0], [0, 0.3, 0.5, 0], [0.2, 0.2, 0.2, 0]]))
        for _ in range(4):
            b.step(tau)
        outs.append((b.get_state(), b.state_derivative(), b.extra_constraints()))
        if nt == 2:
            c = pickle.loads(pickle.dumps(b))
            np.testing.assert_array_equal(c.step(tau)[0], b.step(tau)[0])
            c.close()
        b.close()
    for o in outs[1:]:
        for x, y in zip(o[0] + o[1:], outs[0][0] + outs[0][1:]):
            np.testing.assert_array_equal(x, y)


def test_batch_rejects_bad_options():
    from cmd_env.errors import ParameterError
    from cmd_env.model.params import CMDParams

    with pytest.raises(ParameterError, match="mujoco"):
        MujocoBatch(CMDParams.paper(), 2, 0.01, options=[("timestep", 0.001)])
    with pytest.raises(ParameterError, match="n_threads"):
        MujocoBatch(CMDParams.paper(), 2, 0.01, n_threads=0)


def test_the_batch_evaluates_no_sensors_and_says_so():
    """The batch's models skip MuJoCo's sensors and island discovery (the envs read neither;
    bit-identity with the single-model backend, which evaluates both, is
    tests/mujoco/test_single_env_backend.py); a sensor read there is a clear error, not the
    stale value MuJoCo leaves in ``sensordata``."""
    import mujoco

    from cmd_env.errors import CMDError
    from cmd_env.model import CMDParams
    from cmd_env.mujoco import MujocoCMD

    P = CMDParams.paper()
    b = MujocoBatch(P, 1, 0.01)
    flags = b.sims[0].model.opt.disableflags
    assert flags & mujoco.mjtDisableBit.mjDSBL_SENSOR and flags & mujoco.mjtDisableBit.mjDSBL_ISLAND
    with pytest.raises(CMDError, match="imu_gyro.*evaluates no sensors"):
        b.sims[0].sensors.imu_gyro()
    b.close()
    s = MujocoCMD(P)  # a model of its own reads them
    assert not s.model.opt.disableflags & mujoco.mjtDisableBit.mjDSBL_SENSOR
    assert s.sensors.base_height() > 0.0


def test_step_rows_equals_the_five_calls_including_a_blown_up_env():
    """``MujocoBatch.step_rows`` (the env core's one call per MuJoCo step) returns what
    ``get_state``, ``step``, ``state_derivative``, ``extra_constraints`` and ``tipped`` return,
    bit for bit -- including the NaN rows of an env whose state blew up (MuJoCo's reset) and
    the rows of an env whose state was set between steps (read when asked for)."""
    from cmd_env.model import CMDParams

    p = CMDParams.paper().replace(tau_max=1e6)
    a, b = (MujocoBatch(p, 3, 0.01) for _ in range(2))
    v0 = np.array([[0.3, 0.4, 1.0, 0.0], [0.0, 0.8, -2.0, 0.0], [0.5, 0.0, 0.0, 0.0]])
    for x in (a, b):
        x.reset_state([0, 1, 2], np.zeros((3, 4)), v0)
    rng = np.random.default_rng(3)
    flagged = False
    for k in range(12):
        tau = rng.uniform(-0.4, 0.4, (3, p.n_w))
        if k == 6:
            tau[1] = 1e6  # (env 1 blows up: MuJoCo warns and resets its data)
        if k == 9:
            for x in (a, b):
                x.set_state([2], np.zeros((1, 4)), np.array([[0.0, 0.2, 0.0, 0.0]]))
        got = a.step_rows(tau)
        want = (*b.get_state(), *b.step(tau), b.state_derivative(), b.extra_constraints(), b.tipped())
        for g, w in zip(got, want):
            np.testing.assert_array_equal(g, w)
        flagged |= bool(np.isnan(got[2][1]).all())
    assert flagged  # (the blown-up env's rows were NaN in that step)


def test_each_envs_last_clipped_is_its_rows_clip_flag_through_steps_new_params_and_pickling():
    """``MujocoCMD.last_clipped`` of a batch's env is the batch's clip flag of that env (set by
    the step's torque check, no per-env work): true exactly for the envs commanded beyond their
    ``tau_max``, untouched by a step refused for a NaN torque, kept after ``set_params`` rebuilds an
    env with a lower limit and after pickling; and a single model's own ``step`` sets its flag."""
    import pickle

    from cmd_env.errors import StateShapeError
    from cmd_env.model.params import CMDParams

    P = CMDParams.paper()
    b = MujocoBatch(P, 3, 0.01, n_threads=2)
    b.reset_state(np.arange(3), np.zeros((3, 4)), np.zeros((3, 4)))
    tau = np.zeros((3, P.n_w))
    tau[1, 2] = 1.5 * P.tau_max
    b.step(tau)
    assert [s.last_clipped for s in b.sims] == [False, True, False]
    assert b.sims[1].diagnostics()["clipped"] is True
    bad = tau.copy()
    bad[0, 0] = np.nan
    bad[2, 0] = 2 * P.tau_max
    with pytest.raises(StateShapeError, match="NaN"):
        b.step(bad)
    assert [s.last_clipped for s in b.sims] == [False, True, False]
    low = P.replace(tau_max=0.5 * P.tau_max)
    b.set_params([2], [low])
    tau = np.full((3, P.n_w), 0.75 * P.tau_max)
    b.step(tau)
    assert [s.last_clipped for s in b.sims] == [False, False, True]
    # (the rebuilt env's own model was stepped: the batch took its new chunk item)
    assert b.sims[2].data.time > 0 and b.sims[2] is not None
    np.testing.assert_array_equal(b.get_state()[1][2], b.sims[2].get_state()[1])
    c = pickle.loads(pickle.dumps(b))
    c.step(tau)
    assert [s.last_clipped for s in c.sims] == [False, False, True]
    s = b.sims[0]
    s.step(np.full(P.n_w, 2.0 * P.tau_max))
    assert s.last_clipped and b._clipped[0]
    b.close()
    c.close()


def _step_in_child(b, tau, conn):
    conn.send(b.step(tau)[0])
    conn.close()


def test_a_forked_child_steps_its_copy_of_a_threaded_batch_on_new_workers():
    """A batch made before a fork (``multiprocessing``'s fork start, which SB3's
    ``SubprocVecEnv`` may use) is stepped in the child on workers started there: the child has
    none of the parent's threads, so a step queued to them would wait forever. The child's rows
    equal the parent's for the same torques (the parent still steps on its own workers)."""
    import multiprocessing as mp

    from cmd_env.model.params import CMDParams

    b = MujocoBatch(CMDParams.paper(), 3, 0.01, n_threads=2)
    b.reset_state(np.arange(3), np.zeros((3, 4)), np.array([[0.3, 0, 0, 0], [0, 0.3, 0.5, 0], [0.2, 0.2, 0.2, 0]]))
    tau = np.array([[0.3, -0.2, 0.1, 0.4], [-0.3, 0.2, 0.5, -0.1], [0.1, 0.1, -0.1, -0.1]])
    b.step(tau)  # (the parent's workers have run)
    parent_workers = b._pool
    ctx = mp.get_context("fork")
    recv, send = ctx.Pipe(duplex=False)
    child = ctx.Process(target=_step_in_child, args=(b, tau, send))
    child.start()
    send.close()
    finished = recv.poll(120)
    if not finished:
        child.kill()  # (waiting on workers it does not have)
        child.join()
    assert finished, "the forked child's step did not finish"
    got = recv.recv()
    child.join(30)
    assert child.exitcode == 0
    np.testing.assert_array_equal(got, b.step(tau)[0])
    assert b._pool is parent_workers  # (the parent keeps its workers)
    b.close()


def test_the_workers_hand_a_jobs_exception_to_its_waiter():
    from cmd_env.mujoco.batch import _Workers

    w = _Workers(2)
    try:
        ok = w.submit(1, divmod, 7, 2)
        bad = w.submit(0, divmod, 1, 0)
        assert ok.result() == (3, 1)
        with pytest.raises(ZeroDivisionError):
            bad.result()
        assert w.submit(0, pow, 2, 5).result() == 32  # (the worker goes on after a failed job)
    finally:
        w.shutdown()
    assert not any(t.is_alive() for t in w._threads)


def test_a_dropped_batch_is_collected_and_its_workers_stop():
    """A batch dropped without ``close()`` (the per-env path, whose jobs are the batch's bound
    method) is garbage-collected, and its worker threads end: between jobs a worker holds
    nothing of the batch, and the collected pool stops its queues."""
    import gc
    import weakref

    from cmd_env.model.params import CMDParams

    b = MujocoBatch(CMDParams.paper(), 3, 0.01, n_threads=2)
    b._items = None  # (the per-env path: a worker runs b._advance)
    b.reset_state(np.arange(3), np.zeros((3, 4)), np.zeros((3, 4)))
    b.step(np.zeros((3, b.n_w)))
    threads, ref = b._pool._threads, weakref.ref(b)
    del b
    gc.collect()
    assert ref() is None
    for t in threads:
        t.join(10)
        assert not t.is_alive()


def test_a_step_waits_for_every_worker_before_raising():
    """``_wait_all``: the first job's exception is raised only after every job has finished (no
    worker is left in its call when a step raises)."""
    import time

    from cmd_env.mujoco.batch import _wait_all, _Workers

    def slow():
        time.sleep(0.3)
        return "slow"

    w = _Workers(2)
    try:
        jobs = [w.submit(0, divmod, 1, 0), w.submit(1, slow)]
        with pytest.raises(ZeroDivisionError):
            _wait_all(jobs)
        assert jobs[1].finished and jobs[1].value == "slow"
    finally:
        w.shutdown()
        w.shutdown()  # (a second shutdown does nothing)
