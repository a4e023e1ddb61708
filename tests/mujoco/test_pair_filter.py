"""The roller--floor pair filter of the compiled jointless period (``MujocoOptions.pair_filter``).

Known answer: a second implementation -- the same model with the filter off (MuJoCo tests every
``<pair>``) -- gives the same trajectory bit for bit (every ``qpos``/``qvel`` and the contact
list after each control period), from a rolling start, with the wheels spun fast (the rollers
turn past the bottom), and through a fall (chassis contact); also on the envs' batched backend.
The filter must actually filter (a few pairs tested per step, not 97), put the model's pair
list back after every step, and stay exact when its own kinematics is wrong (the check after
each position stage then redoes the stage with the full list).
"""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

import cmd_env.envs  # noqa: F401  (registers the IDs)
from cmd_env.model import CMDParams
from cmd_env.mujoco import MujocoCMD, _fast
from cmd_env.mujoco.batch import ENV_DEFAULT_OPTIONS
from cmd_env.mujoco.pair_filter import S_REDO, S_STEPS, S_TESTED

pytestmark = pytest.mark.skipif(_fast.c_api() is not None, reason=f"no compiled period: {_fast.c_api()}")

P = CMDParams.paper()


def _pair():
    a = MujocoCMD(P, **ENV_DEFAULT_OPTIONS)
    b = MujocoCMD(P, **{**ENV_DEFAULT_OPTIONS, "pair_filter": False})
    return a, b


def _rolling(s):
    s.set_state(np.zeros(4), np.array([0.6, 0.8, 1.0, 0.0]))


def _spinning(s):  # fast wheels, robot moving along the axle: rollers pass the bottom quickly
    s.set_state(np.zeros(4), np.array([1.5, 0.5, 1.0, 0.0]))
    for i, j in enumerate(s.index.wheel_dof):
        s.data.qvel[j] += 80.0 if i % 2 else -60.0
    s.forward()


def _falling(s):  # pitching over: the chassis box meets the floor
    s.set_state(np.zeros(4), np.array([0.0, 0.5, 0.0, 2.0]))


def _contacts(d):
    c = d.contact
    return np.c_[c.geom[: d.ncon], c.dist[: d.ncon], c.pos[: d.ncon], c.frame[: d.ncon]]


def _run_both(a, b, start, periods, tau, seed):
    start(a)
    start(b)
    rng = np.random.default_rng(seed)
    chassis = 0
    for k in range(periods):
        u = tau * rng.standard_normal(P.n_w)
        for s in (a, b):
            s.data.ctrl[s.index.actuators] = u
            s.advance(10, finish=True)
        np.testing.assert_array_equal(a.data.qpos, b.data.qpos, err_msg=f"period {k}")
        np.testing.assert_array_equal(a.data.qvel, b.data.qvel, err_msg=f"period {k}")
        np.testing.assert_array_equal(_contacts(a.data), _contacts(b.data), err_msg=f"period {k}")
        g = a.data.contact.geom[: a.data.ncon]
        chassis += bool(np.any((a._geom_roller[g[:, 0]] < 0) & (a._geom_roller[g[:, 1]] < 0)))
    return chassis


def test_the_filter_is_on_for_the_envs_model_and_off_on_request():
    a, b = _pair()
    assert a.pair_filter_off is None and a._pf[0][0] == 1
    assert b.pair_filter_off == "pair_filter=False" and b._pf[0][0] == 0
    jointed = MujocoCMD(P, n_rollers=6)
    assert not hasattr(jointed, "_pf") or jointed._pf[0][0] == 0


@pytest.mark.parametrize("start,tau,seed", [(_rolling, 0.3, 0), (_spinning, 2.0, 2), (_falling, 0.3, 4)],
                         ids=["rolling", "spinning", "falling"])
def test_trajectory_is_bit_identical_to_the_unfiltered_model(start, tau, seed):
    a, b = _pair()
    m = a.model
    orig = (m.npair, m.pair_geom1.copy(), m.pair_geom2.copy(), m.pair_signature.copy())
    chassis = _run_both(a, b, start, 60, tau, seed)
    st = a._pf[-1]
    assert st[S_STEPS] >= 600 and st[S_REDO] == 0  # (10 steps a period, and the compiled finish)
    assert st[S_TESTED] / st[S_STEPS] < 12  # (MuJoCo tests all 97 pairs without it)
    # the model's pair list is back after every call
    assert m.npair == orig[0]
    for x, y in zip(orig[1:], (m.pair_geom1, m.pair_geom2, m.pair_signature)):
        np.testing.assert_array_equal(x, y)
    if start is _falling:
        assert chassis > 0  # (a non-roller pair took part)


def test_wrong_kinematics_is_caught_and_the_step_redone():
    a, b = _pair()
    a._pf[10][:, 10] += 0.3  # every wheel angle predicted 0.3 rad off: touching rollers dropped
    _run_both(a, b, _rolling, 30, 0.3, 1)
    assert a._pf[-1][S_REDO] > 0


def test_env_episode_is_bit_identical_with_the_filter_off():
    kw = dict(dt=0.01, episode_seconds=0.3)
    envs = [gym.make("cmd_env/BodyVelocity-MuJoCo-v0", disable_env_checker=True, **kw) for _ in range(2)]
    sims = [e.unwrapped.core.backend.sims[0] for e in envs]
    assert sims[0]._pf[0][0] == 1
    sims[1]._pf[0][0] = 0  # (the same env, MuJoCo testing every pair)
    obs = [e.reset(seed=5)[0] for e in envs]
    np.testing.assert_array_equal(*obs)
    rng = np.random.default_rng(0)
    for _ in range(45):
        act = rng.uniform(-1, 1, envs[0].action_space.shape).astype(np.float32)
        r = [e.step(act) for e in envs]
        for x, y in zip(r[0][:4], r[1][:4]):
            np.testing.assert_array_equal(x, y)
        np.testing.assert_array_equal(sims[0].data.qpos, sims[1].data.qpos)
        if r[0][2] or r[0][3]:
            for e in envs:
                e.reset()
    assert sims[0]._pf[-1][S_STEPS] > 0 and sims[1]._pf[-1][S_STEPS] == 0


def test_the_npair_view_is_the_models_count():
    a, _ = _pair()
    ref = a._pf[2]  # (the view the filter writes: mjModel.npair, offset from mujoco.introspect)
    assert ref[0] == a.model.npair == 97
    ref[0] = 5
    assert a.model.npair == 5
    ref[0] = 97
