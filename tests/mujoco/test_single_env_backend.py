"""The single MuJoCo env runs on ``MujocoBatch(n_envs=1)`` (``make_backend``), not ``MujocoBackend``.

Known answer: ``MujocoBackend`` -- the plain single-model backend with its own Python read-out of
the state, the derivative and the constraint values (contact forces looped through
``mujoco.mj_contactForce``, warnings read through the bindings) -- is the reference; the batch of
one must reproduce it bit for bit: every state, derivative, constraint value and tip flag over
an episode with clipped torques, a push (``set_state``), a fall and a reset, and at env level
every observation, reward, flag and constraint value.
"""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

import cmd_env.envs  # noqa: F401  (registers the IDs)
from cmd_env.envs import backends
from cmd_env.envs.backends import MujocoBackend, make_backend
from cmd_env.errors import StateShapeError
from cmd_env.model.params import CMDParams
from cmd_env.mujoco.batch import ENV_DEFAULT_OPTIONS, MujocoBatch

P = CMDParams.paper()


def _same(a, b):
    np.testing.assert_array_equal(np.asarray(a), np.asarray(b))


def test_make_backend_gives_the_batch_for_one_env():
    be = make_backend("mujoco", P, 1, 0.01, 1, None)
    assert isinstance(be, MujocoBatch) and be.n_envs == 1 and be.n_threads == 1
    assert be.sim is be.sims[0]
    with pytest.raises(AttributeError, match="n_envs == 1"):
        MujocoBatch(P, 2, 0.01, n_threads=1).sim


def test_batch_of_one_equals_the_single_model_backend():
    opts = dict(ENV_DEFAULT_OPTIONS)
    ref = MujocoBackend(P, 1, 0.01, 1, opts)
    new = MujocoBatch(P, 1, 0.01, 1, opts)
    rng = np.random.default_rng(3)
    p0, v0 = np.array([[0.1, -0.2, 0.3, 0.02]]), np.array([[0.4, 0.6, 0.8, 0.0]])
    for be in (ref, new):
        be.reset_state([0], p0, v0)
    _same(ref.get_state(), new.get_state())
    ncon, clipped, pitch = set(), False, 0.0
    for k in range(70):
        if k == 20:  # a push mid-episode
            p, v = ref.get_state()
            v = v + np.array([[0.5, -0.3, 1.0, 0.2]])
            for be in (ref, new):
                be.set_state([0], p, v)
        if k == 50:  # a reset (after the fall below)
            for be in (ref, new):
                be.reset_state([0], p0, v0)
        # torques up to 1.5 tau_max (clipped by the motors); k in [30, 50): a hard push over
        scale = 4.0 * P.tau_max if 30 <= k < 50 else 0.5 * P.tau_max
        tau = np.clip(scale * rng.standard_normal((1, P.n_w)), -1.5 * P.tau_max, 1.5 * P.tau_max)
        if 30 <= k < 50:
            tau = np.abs(tau) * np.array([[1, 1, -1, -1]])
        a, b = ref.step(tau), new.step(tau)
        _same(a[0], b[0])
        _same(a[1], b[1])
        _same(ref.get_state(), new.get_state())
        _same(ref.state_derivative(), new.state_derivative())
        _same(ref.extra_constraints(), new.extra_constraints())
        _same(ref.tipped(), new.tipped())
        assert ref.sim.data.ncon == new.sim.data.ncon
        assert ref.sim.last_clipped == new.sim.last_clipped
        ncon.add(int(ref.sim.data.ncon))
        clipped |= ref.sim.last_clipped
        pitch = max(pitch, abs(float(ref.get_state()[0][0, 3])))
    # the episode covered what the read-outs treat differently: no contact at all (airborne
    # while falling over), several contacts, clipped torques, a fall (|theta_p| > 1 rad)
    assert 0 in ncon and max(ncon) >= 4 and clipped and pitch > 1.0
    ref.close()
    new.close()


@pytest.mark.parametrize("task", ["BodyVelocity", "Balance"])
def test_single_mujoco_env_equals_the_single_model_backend(monkeypatch, task):
    env_id = f"cmd_env/{task}-MuJoCo-v0"
    kw = dict(dt=0.01, episode_seconds=0.25, disable_env_checker=True)
    new = gym.make(env_id, **kw)
    assert isinstance(new.unwrapped.core.backend, MujocoBatch)

    def old_make_backend(name, params, n_envs, dt, substeps, options=None):  # main before this change
        return MujocoBackend(params, n_envs, dt, substeps, {**ENV_DEFAULT_OPTIONS, **(options or {})})

    monkeypatch.setattr(backends, "make_backend", old_make_backend)
    monkeypatch.setattr("cmd_env.envs.core.make_backend", old_make_backend)
    ref = gym.make(env_id, **kw)
    assert isinstance(ref.unwrapped.core.backend, MujocoBackend)
    o1, _ = new.reset(seed=5)
    o2, _ = ref.reset(seed=5)
    _same(o1, o2)
    rng = np.random.default_rng(7)
    resets = 0
    for _ in range(40):
        a = rng.uniform(-0.8, 0.8, new.action_space.shape).astype(np.float32)
        r1, r2 = new.step(a), ref.step(a)
        for x, y in zip(r1[:4], r2[:4]):
            _same(x, y)
        c1, c2 = r1[4]["constraint_values"], r2[4]["constraint_values"]
        assert c1.keys() == c2.keys() and {"roll", "lift_off"} <= set(c1)
        for k in c1:
            _same(c1[k], c2[k])
        if r1[2] or r1[3]:
            resets += 1
            _same(new.reset()[0], ref.reset()[0])
    assert resets >= 1
    new.close()
    ref.close()


def test_compiled_read_out_equals_the_per_call_readers_on_random_states():
    """``MujocoCMD.read_rows`` (what the batch reads at the end of every period: one compiled call)
    against the per-call readers ``get_state`` (``bridge.qpos_qvel_to_state``),
    ``body_acceleration``, ``roll`` and ``wheel_normal_forces`` (Python), bit for bit, on random
    orientations (any heading, pitch and roll, also upside down), velocities and accelerations,
    and through the batch (``MujocoBatch`` rows after a state change)."""
    import mujoco

    n = 6
    b = MujocoBatch(P, n, 0.01, n_threads=1)
    rng = np.random.default_rng(11)
    for _ in range(40):
        for s in b.sims:
            d, r, dof = s.data, s.index.root_qpos, s.index.root_dof
            q = rng.standard_normal(4)
            d.qpos[r + 3 : r + 7] = q / np.linalg.norm(q)
            d.qpos[r : r + 3] = rng.uniform(-5, 5, 3)
            d.qvel[:] = rng.standard_normal(d.qvel.shape)
            mujoco.mj_forward(s.model, d)
        Pr, Vr, Dr, Er = (np.full((n, k), np.nan) for k in (4, 4, 4, 2))
        for i, s in enumerate(b.sims):
            s.read_rows(i, Pr, Vr, Dr, Er)
            p, v = s.get_state()
            _same(Pr[i], p)
            _same(Vr[i], v)
            _same(Dr[i], s.body_acceleration())
            _same(Er[i], [abs(s.roll()), s.wheel_normal_forces().min()])
    b.close()


def test_compiled_read_out_takes_the_smallest_force_and_propagates_nan():
    """The lift-off column is numpy's ``min`` of the wheel forces: the smallest, NaN if any is
    NaN (a blown-up state must not read as a valid force)."""
    from cmd_env.mujoco.sim import _read_rows

    R = np.eye(3)
    z3, z6 = np.zeros(3), np.zeros(6)
    for forces in ([3.0, 1.0, 2.0, 0.5], [0.5, 3.0, 1.0, 2.0], [3.0, np.nan, 1.0, 2.0], [np.nan, 1.0, 2.0, 0.0],
                   [1.0, 2.0, 0.0, np.nan], [2.0, 2.0]):
        f = np.array(forces)
        P4, E2 = np.zeros((1, 4)), np.zeros((1, 2))
        _read_rows(R, z6, z6, z3[:2], z3, 0.0, z3, f, 0, P4, P4.copy(), P4.copy(), E2)
        _same(E2[0, 1], f.min())


def test_reset_to_is_reset_then_set_state():
    """``MujocoCMD.reset_to(p, v)`` (the batch's env reset) = ``reset()`` then ``set_state(p, v)``
    bit for bit, from a used model (moved, wheels turned, contacts bound), on both models."""
    from cmd_env.mujoco import MujocoCMD
    from cmd_env.mujoco.builder import BENCHMARK_MODEL

    rng = np.random.default_rng(11)
    for opts in ({}, BENCHMARK_MODEL):
        a, b = MujocoCMD(P, **opts), MujocoCMD(P, **opts)
        for s in (a, b):
            s.set_state(np.zeros(4), np.array([0.5, -0.3, 1.0, 0.0]))
            s.step(np.full(P.n_w, 0.2), 30)
        for _ in range(3):
            p0 = np.r_[rng.uniform(-1, 1, 2), rng.uniform(-4, 4), rng.uniform(-0.2, 0.2)]
            v0 = rng.uniform(-1, 1, 4)
            a.reset()
            a.set_state(p0, v0)
            b.reset_to(p0, v0)
            for f in ("qpos", "qvel", "qacc", "xfrc_applied", "qacc_warmstart", "time"):
                np.testing.assert_array_equal(getattr(a.data, f), getattr(b.data, f), err_msg=f)
            np.testing.assert_array_equal(a.get_state(unwrap=True)[0], b.get_state(unwrap=True)[0])
            tau = rng.uniform(-0.3, 0.3, P.n_w)
            for s in (a, b):
                s.step(tau, 10)
            np.testing.assert_array_equal(a.data.qpos, b.data.qpos)


def test_reset_writes_of_the_envs_model_are_the_bridges():
    """``reset_to`` on the envs' model (no roller joints, with suspension) writes the state in
    one compiled call (``_fast.write_reset_state``, constants from ``qpos0``): the bridge's
    ``state_to_qpos_qvel`` values bit for bit (``reset()`` then ``set_state``), over headings
    past +-pi, both signs of every velocity and after ``z_offset`` changes (the constants are
    remade); on data that are not freshly reset it writes nothing and says so; the jointed
    reference model (roller joints) keeps the bridge."""
    from cmd_env.mujoco import MujocoCMD
    from cmd_env.mujoco.builder import BENCHMARK_MODEL

    a, b = MujocoCMD(P, **BENCHMARK_MODEL), MujocoCMD(P, **BENCHMARK_MODEL)
    assert a.index.susp_qpos.size and not a.index.roller_dof.size
    rng = np.random.default_rng(3)
    for k in range(40):
        if k == 20:
            a.z_offset = b.z_offset = a.z_offset - 1e-4
        p0 = np.r_[rng.uniform(-3, 3, 2), rng.uniform(-9, 9), rng.uniform(-0.4, 0.4)]
        v0 = rng.uniform(-2, 2, 4) * [1, 1, 3, 2]
        a.reset_to(p0, v0)
        b.reset()
        b.set_state(p0, v0)
        assert a._rc is not None and a._rc[-1] == a.z_offset  # (its constants, made for this z_offset)
        for f in ("qpos", "qvel", "qacc", "qacc_warmstart"):
            np.testing.assert_array_equal(getattr(a.data, f), getattr(b.data, f), err_msg=f)
        assert a._phi == b._phi == p0[2]
    before = a.data.qpos.copy(), a.data.qvel.copy()
    assert not a._write_reset_state(p0 + 0.1, v0)  # (not fresh from mj_resetData)
    np.testing.assert_array_equal(a.data.qpos, before[0])
    np.testing.assert_array_equal(a.data.qvel, before[1])
    with pytest.raises(StateShapeError, match="v contains NaN"):
        a.reset_to(p0, np.array([0.0, np.nan, 0.0, 0.0]))
    assert MujocoCMD(P)._reset_constants() is None  # (roller joints: the bridge writes them)


def test_period_is_ctrl_advance_finish_and_read_rows():
    """``MujocoCMD.period`` (the batch's per-env call) = ``data.ctrl``, ``advance(n,
    finish=True)``, ``read_rows``: the same rows, data and continuous heading bit for bit, while
    the robot spins through +-pi several times, and the blow-up flag of ``warning_count``."""
    from cmd_env.mujoco import MujocoCMD
    from cmd_env.mujoco.builder import BENCHMARK_MODEL

    a, b = MujocoCMD(P, **BENCHMARK_MODEL), MujocoCMD(P, **BENCHMARK_MODEL)
    # (the compiled read-out inside the period's call, numpy's BLAS through ctypes, is what runs
    # here; b reads with numpy: the second implementation)
    assert a._read_compiled
    for s in (a, b):
        s.set_state(np.array([0.0, 0.0, 3.0, 0.0]), np.array([0.0, 0.0, 6.0, 0.0]))
    rows = [tuple(np.zeros((1, k)) for k in (4, 4, 4, 2)) for _ in range(2)]
    spin = np.array([1, -1, 1, -1]) * 0.3 * P.tau_max  # (a yawing torque: the heading winds up)
    for _ in range(60):
        assert a.period(spin, 10, 0, *rows[0]) is False
        b.data.ctrl[b.index.actuators] = spin
        b.advance(10, finish=True)
        b.read_rows(0, *rows[1])
        for x, y in zip(*rows):
            np.testing.assert_array_equal(x, y)
        np.testing.assert_array_equal(a.data.qpos, b.data.qpos)
        assert a._phi == b._phi
    # the heading went through +pi (the wrapped one jumped to -pi and on): 3.0 -> past 2 pi
    assert a.get_state(unwrap=True)[0][2] > 2 * np.pi > a.get_state()[0][2] + np.pi
    # the blow-up flag: 1e6 N m (no motor limit) makes MuJoCo warn and reset; period says so,
    # as warning_count does, and the next period (from the reset data) is quiet again
    c = MujocoCMD(P.replace(tau_max=1e6), **BENCHMARK_MODEL)
    w0 = c.warning_count()
    assert c.period(np.full(P.n_w, 1e6), 10, 0, *rows[0]) is True and c.warning_count() > w0
    assert c.period(np.zeros(P.n_w), 10, 0, *rows[0]) is False
