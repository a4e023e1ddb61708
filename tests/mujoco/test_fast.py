"""The compiled per-step roller work (cmd_env/mujoco/_fast.py) against a second implementation.

``_numpy_pre_step`` below is the numpy version that ``MujocoCMD`` ran before the kernel (main at
6899c7f, ``MujocoCMD._apply_rolling_friction`` and ``_massless_rollers``), kept here as the
reference: a model stepped with it and one stepped by ``MujocoCMD.step`` must follow the same
trajectory bit for bit. These comparisons run ``wheel_contacts="all"`` (every roller contact,
as ``mj_step`` has them); the contact selection of the default ``"deepest"`` is tested in
``test_turning_drag.py``.
"""

from __future__ import annotations

import mujoco
import numpy as np
import pytest

from cmd_env.model.params import CMDParams
from cmd_env.mujoco import MujocoCMD

P = CMDParams.paper()


def _numpy_pre_step(s: MujocoCMD) -> None:
    d, idx = s.data, s.index
    # rolling friction: -k_rw theta_i_dot about the axle, as a body torque on the wheel
    thd = d.qvel[idx.wheel_dof] + d.qvel[idx.root_dof + 3]
    axle = d.xmat[idx.pendulum_body].reshape(3, 3)[:, 0]
    d.xfrc_applied[idx.wheel_bodies, 3:6] = (-s.params.k_rw * thd)[:, None] * axle[None, :]
    # massless rollers
    geom_roller = np.full(s.model.ngeom, -1, dtype=np.int64)
    geom_roller[idx.roller_geoms.ravel()] = np.arange(idx.roller_geoms.size)
    b = np.array([g.b for g in s.geometries])
    spin_per_vx = np.repeat(1.0 / (b * np.sin(s.params.alpha_arr)), idx.n_rollers)
    inv_b2 = np.repeat(1.0 / b**2, idx.n_rollers)
    roller_body = s.model.geom_bodyid[idx.roller_geoms.ravel()]
    free = np.ones(idx.roller_geoms.size, dtype=bool)
    damp = np.zeros(idx.roller_geoms.size)
    n = d.ncon
    if n:
        con = d.contact
        r = geom_roller[con.geom[:n]].max(axis=1)
        ok = r >= 0
        r = r[ok]
        free[r] = False
        body = roller_body[r]
        rel = con.pos[:n][ok] - d.xpos[body]
        ax = d.xmat[body][:, [0, 3, 6]]
        perp = rel - np.sum(rel * ax, axis=1)[:, None] * ax
        damp[r] = s.params.k_vr * np.sum(perp * perp, axis=1) * inv_b2[r]
    v_x = float(axle @ d.qvel[idx.root_dof: idx.root_dof + 3])
    dofs = idx.roller_dof.ravel()
    d.qvel[dofs[free]] = v_x * spin_per_vx[free]
    s.model.dof_damping[dofs] = damp


def _pair(**options):
    a, b = MujocoCMD(P, **options), MujocoCMD(P, **options)
    for s in (a, b):
        s.set_state(np.array([0.1, -0.2, 0.3, 0.05]), np.array([0.6, 0.3, 1.5, 0.0]))
    return a, b


def _reference_steps(s, tau, n):
    s.data.ctrl[s.index.actuators] = tau
    for _ in range(n):
        _numpy_pre_step(s)
        mujoco.mj_step(s.model, s.data)


def test_compiled_pre_step_follows_the_numpy_trajectory_bit_for_bit():
    fast, ref = _pair(roller_contacts="previous", wheel_contacts="all")
    rng = np.random.default_rng(5)
    for _ in range(40):  # 0.4 s of random torques, 10 physics steps each
        tau = rng.uniform(-1, 1, P.n_w)
        fast.step(tau, 10)
        _reference_steps(ref, tau, 10)
    assert fast.data.ncon > 0 and np.abs(fast.data.qvel[fast.index.roller_dof]).max() > 10  # rollers spin
    np.testing.assert_array_equal(fast.data.qpos, ref.data.qpos)
    np.testing.assert_array_equal(fast.data.qvel, ref.data.qvel)
    np.testing.assert_array_equal(fast.model.dof_damping, ref.model.dof_damping)
    np.testing.assert_array_equal(fast.data.xfrc_applied, ref.data.xfrc_applied)


def test_compiled_pre_step_binds_contacts_that_appear_mid_period():
    """Dropped from 5 mm above the floor: no contact at the first physics steps, then landing
    within the period (the contact views are bound lazily)."""
    fast, ref = _pair(roller_contacts="previous", wheel_contacts="all")
    for s in (fast, ref):
        s.data.qpos[s.index.root_qpos + 2] += 0.005
        mujoco.mj_forward(s.model, s.data)
        assert s.data.ncon == 0
    fast._cview = None  # (as a fresh model that has never had a contact)
    fast.step(np.full(P.n_w, 0.2), 60)
    _reference_steps(ref, np.full(P.n_w, 0.2), 60)
    assert fast.data.ncon > 0
    np.testing.assert_array_equal(fast.data.qpos, ref.data.qpos)
    np.testing.assert_array_equal(fast.data.qvel, ref.data.qvel)


def test_accelerometer_off_changes_no_trajectory():
    """The envs build their models without the accelerometer (a sensor: it feeds nothing back)."""
    a = MujocoCMD(P)
    b = MujocoCMD(P, accelerometer_sensor=False)  # (with the default roller_contacts)
    rng = np.random.default_rng(1)
    for s in (a, b):
        s.set_state(np.zeros(4), np.array([0.5, 0.2, 1.0, 0.0]))
    for _ in range(20):
        tau = rng.uniform(-1, 1, P.n_w)
        a.step(tau, 10)
        b.step(tau, 10)
    np.testing.assert_array_equal(a.data.qpos, b.data.qpos)
    np.testing.assert_array_equal(a.data.qvel, b.data.qvel)


@pytest.mark.parametrize("compiled_period", [False, True], ids=["python-loop", "compiled-period"])
def test_current_contacts_equal_forward_then_pre_step_then_mj_step(compiled_period):
    """``roller_contacts="current"`` (mj_step split at the position stage; the Python loop or the
    compiled control period) against the plain way to give the pre-step the current contacts:
    ``mj_forward``, pre-step, ``mj_step``."""
    fast, ref = _pair(roller_contacts="current", wheel_contacts="all", compiled_period=compiled_period)
    rng = np.random.default_rng(9)
    for _ in range(30):
        tau = rng.uniform(-1, 1, P.n_w)
        fast.step(tau, 10)
        ref.data.ctrl[ref.index.actuators] = tau
        for _ in range(10):
            mujoco.mj_forward(ref.model, ref.data)
            _numpy_pre_step(ref)
            mujoco.mj_step(ref.model, ref.data)
    np.testing.assert_array_equal(fast.data.qpos, ref.data.qpos)
    np.testing.assert_array_equal(fast.data.qvel, ref.data.qvel)
    # and it is a different model from "previous" (stale contacts), not a relabelling
    prev, _ = _pair(roller_contacts="previous", wheel_contacts="all")
    rng = np.random.default_rng(9)
    for _ in range(30):
        prev.step(rng.uniform(-1, 1, P.n_w), 10)
    assert not np.array_equal(prev.data.qpos, fast.data.qpos)


def test_env_at_the_physics_step_is_the_same_for_both_contact_modes():
    """An env whose period is one physics step (1 ms, the baselines' period) refreshes the
    contacts every step (the end-of-period ``mj_forward``), so ``roller_contacts`` changes
    nothing there (bit for bit); at 10 ms (ten physics steps per period) it does."""
    import gymnasium as gym

    import cmd_env.envs  # noqa: F401

    for dt, same in ((0.001, True), (0.01, False)):
        obs = []
        for mode in ("previous", "current"):
            env = gym.make("cmd_env/BodyVelocity-MuJoCo-v0", dt=dt, episode_seconds=100 * dt,
                           mujoco={"roller_contacts": mode}, disable_env_checker=True)
            o, _ = env.reset(seed=3, options={"v": [0.5, 0.3, 1.0, 0.0]})
            rng = np.random.default_rng(2)
            for _ in range(60):
                o, *_ = env.step(rng.uniform(-0.8, 0.8, env.action_space.shape).astype(np.float32))
            obs.append(o)
            env.close()
        assert np.array_equal(obs[0], obs[1]) == same, dt
