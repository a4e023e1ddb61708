"""The exploratory jointless-roller model, ``MujocoOptions(rollers="jointless")``.

Known answers: the robot's mass and the wheel's inertia from ``CMDParams`` (the wheel body
carries the whole wheel), the dof count of the tree without roller hinges (6 + 4 suspension +
4 wheels), the roller axis from the builder's roller frame (``Rx(psi_k) Rz(alpha_i) b_x`` in
the wheel frame: a second derivation of the contact frame's first tangent), the drag force
``-k_vr v_s / b^2`` with ``v_s`` recomputed from MuJoCo's own ``mj_objectVelocity``, the robot's
weight, eq (7)/(8)'s Rayleigh dissipation and kinematics (``fidelity.steady_motion``), and the
Python loop as a second implementation of the compiled period (bit for bit).
"""

from __future__ import annotations

import math

import mujoco
import numpy as np
import pytest

from cmd_env.errors import ParameterError
from cmd_env.model import CMDParams
from cmd_env.mujoco import MujocoCMD
from cmd_env.mujoco.builder import MU_FREE, MujocoOptions, _roller_frame, _rx
from cmd_env.mujoco.fidelity import steady_motion

P = CMDParams.paper()


@pytest.fixture(scope="module")
def moving(moving_model):
    """A jointless model after 0.1 s of random torques from a moving, turning state."""
    return moving_model(rollers="jointless")


def test_builds_without_roller_joints():
    s = MujocoCMD(P, rollers="jointless")
    m = s.model
    assert m.nv == 6 + 2 * P.n_w and m.nbody == 2 + P.n_w  # world, pendulum, wheels
    assert s.index.roller_dof.shape == (P.n_w, 0)
    assert s.index.roller_geoms.shape == (P.n_w, 12)
    assert np.all(m.geom_bodyid[s.index.roller_geoms] == s.index.wheel_bodies[:, None])
    total = sum(m.body_mass)
    assert total == pytest.approx(P.m_p + P.n_w * P.m_w, rel=1e-12)
    for b in s.index.wheel_bodies:
        assert m.body_mass[b] == pytest.approx(P.m_w, rel=1e-12)
        assert sorted(m.body_inertia[b]) == pytest.approx(sorted([P.I_wx, P.I_wyz, P.I_wyz]), rel=1e-9)
    # at rest the roller contacts carry the robot's weight
    assert s.wheel_normal_forces().sum() == pytest.approx((P.m_p + P.n_w * P.m_w) * P.g, rel=0.01)


def test_contact_frames_are_the_free_roller_ones(moving):
    s = moving
    d, idx = s.data, s.index
    assert d.ncon > 0
    seen = 0
    for c in range(d.ncon):
        g = max(d.contact.geom[c])
        hit = np.argwhere(idx.roller_geoms == g)
        if not len(hit):
            continue
        i, k = hit[0]
        seen += 1
        fr = d.contact.frame[c].reshape(3, 3)
        n, t1, t2 = fr
        # the roller axis from the builder's frame, rotated by the wheel's pose
        ax = d.xmat[idx.wheel_bodies[i]].reshape(3, 3) @ (_rx(idx.roller_psi[k]) @ _roller_frame(P.alpha[i]))[:, 0]
        ax = ax - (ax @ n) * n
        ax /= np.linalg.norm(ax)
        np.testing.assert_allclose(t1, ax, atol=1e-12)
        np.testing.assert_allclose(t2, np.cross(n, t1), atol=1e-12)
        assert abs(t1 @ n) < 1e-12
        assert d.contact.friction[c][0] == pytest.approx(3.0)
        assert d.contact.friction[c][1] == MU_FREE
    assert seen >= P.n_w


def test_roller_drag_force_matches_objectvelocity(moving):
    s = moving
    m, d, idx = s.model, s.data, s.index
    s.forward()  # (the drag of the current state)
    b_r = np.array([g.b for g in s.geometries])
    want = np.zeros((P.n_w, 3))
    vel = np.zeros(6)
    for c in range(d.ncon):
        g = max(d.contact.geom[c])
        hit = np.argwhere(idx.roller_geoms == g)
        if not len(hit):
            continue
        i = hit[0][0]
        wb = idx.wheel_bodies[i]
        mujoco.mj_objectVelocity(m, d, mujoco.mjtObj.mjOBJ_BODY, int(wb), vel, 0)  # world frame, at xpos
        v = vel[3:] + np.cross(vel[:3], d.contact.pos[c] - d.xpos[wb])
        t2 = d.contact.frame[c][6:9]
        want[i] += -P.k_vr / b_r[i] ** 2 * (v @ t2) * t2
    np.testing.assert_allclose(d.xfrc_applied[idx.wheel_bodies, :3], want, atol=1e-12)
    assert np.abs(want).max() > 1e-4  # the state moves: a drag to compare


def test_compiled_period_is_the_python_loop():
    a = MujocoCMD(P, rollers="jointless")
    b = MujocoCMD(P, rollers="jointless", compiled_period=False)
    assert a._compiled and not b._compiled
    rng = np.random.default_rng(0)
    for s in (a, b):
        s.set_state(np.zeros(4), np.array([0.3, 0.2, 0.5, 0.0]))
    for _ in range(30):
        tau = rng.uniform(-0.3, 0.3, P.n_w)
        a.step(tau, 10)
        b.step(tau, 10)
    assert np.array_equal(a.data.qpos, b.data.qpos) and np.array_equal(a.data.qvel, b.data.qvel)


@pytest.mark.parametrize("drop", [False, True])
def test_compiled_finish_is_the_python_finish_period(drop):
    """``advance(n, finish=True)`` on the benchmark model (``finish_period`` inside the compiled
    call) = the Python loop (``compiled_period=False``) + ``finish_period()`` + (the definition of
    ``finish_period`` before the compiled finish) the rolling-friction torque applied once more
    before ``forward()``: bit for bit, accelerations, contact forces and applied forces included.
    ``drop``: the robot starts 5 mm up, so the first contacts appear mid-period (finished in
    Python) and a finish's contacts may not be bound yet (its Python fallback)."""
    from cmd_env.mujoco.builder import BENCHMARK_MODEL

    a = MujocoCMD(P, **BENCHMARK_MODEL)
    b = MujocoCMD(P, **BENCHMARK_MODEL, compiled_period=False)
    assert a._compiled and not b._compiled
    for s in (a, b):
        s.set_state(np.zeros(4), np.array([0.4, 0.6, 1.5, 0.0]))
        if drop:
            s.data.qpos[s.index.root_qpos + 2] += 0.005
            mujoco.mj_forward(s.model, s.data)
            s._cview = None
    fell_back = []
    compiled = a._advance_jointless_compiled
    a._advance_jointless_compiled = lambda n, f: fell_back.append(not compiled(n, f)) or not fell_back[-1]
    rng = np.random.default_rng(7)
    ncon = set()
    for k in range(45 if drop else 15):
        tau = rng.uniform(-0.4, 0.4, P.n_w)
        for s in (a, b):
            s.data.ctrl[s.index.actuators] = tau
        n = 1 if (drop and k < 35) else 10  # (single steps: a finish sees the landing's contacts first)
        a.advance(n, finish=True)
        b.advance(n)
        b._apply_rolling_friction()  # (what finish_period did first; forward() sets it again)
        b.finish_period()
        for f in ("qpos", "qvel", "qacc", "xfrc_applied", "qacc_warmstart"):
            np.testing.assert_array_equal(getattr(a.data, f), getattr(b.data, f), err_msg=f)
        np.testing.assert_array_equal(a.data.efc_force[:a.data.nefc], b.data.efc_force[:b.data.nefc])
        np.testing.assert_array_equal(a.wheel_normal_forces(), b.wheel_normal_forces())
        ncon.add(a.data.ncon)
    assert max(ncon) >= P.n_w  # every wheel on the floor at the end
    # drop: airborne first, and the landing's contacts appeared at a finish (its Python fallback
    # ran once: the views were bound there); otherwise every finish ran in the compiled call
    assert (0 in ncon and sum(fell_back) == 1) if drop else not any(fell_back)


def test_steady_motion_agrees_with_the_analytic_model():
    """Measured (docs/mujoco.md "Jointless rollers"): v_y 1 m/s kinematics 0.02 %, power
    1.029x; turning 3 rad/s with one contact per wheel 0.16 % / 1.035x. Tolerances: 0.5 %
    kinematics, 6 % power."""
    r = steady_motion(P, [0.0, 1.0, 0.0], rollers="jointless")
    assert r.kin_error < 0.005 and abs(r.power_ratio - 1) < 0.06
    r = steady_motion(P, [0.0, 0.0, 3.0], rollers="jointless", wheel_contacts="deepest")
    assert r.kin_error < 0.005 and abs(r.power_ratio - 1) < 0.06


def test_no_lift_off_in_straight_driving_with_the_pyramidal_cone():
    """With the elliptic cone the fixed rollers lose the floor for single steps in straight
    driving (docs: 2.3 % of the wheel-steps); with the pyramidal cone and one contact per
    wheel every wheel stays loaded, as in the analytic model (measured smallest normal force
    5.8-6.0 N of the ~7.9 N a wheel carries at rest); bound 3 N. Kinematics and power as in
    the steady test (measured 1.42 % / 0.987 along the axle: the roller drag is the main
    dissipation there)."""
    opts = dict(rollers="jointless", cone="pyramidal", wheel_contacts="deepest")
    r = steady_motion(P, [0.0, 1.0, 0.0], **opts)
    assert r.normal_force_min > 3.0 and r.kin_error < 0.005 and abs(r.power_ratio - 1) < 0.06
    r = steady_motion(P, [1.0, 0.0, 0.0], **opts)
    assert r.normal_force_min > 3.0 and r.kin_error < 0.03 and abs(r.power_ratio - 1) < 0.06


def test_option_validation_and_repr():
    with pytest.raises(ParameterError, match="rollers"):
        MujocoOptions(rollers="none")
    with pytest.raises(ParameterError, match="rollers"):
        MujocoOptions(rollers="jointless", wheel_contacts="centred")
    with pytest.raises(ParameterError, match="rollers"):
        MujocoCMD(P, rollers=1)
    # the default's repr (headings of checked-in reports) has no new field; the option's has
    assert "rollers" not in repr(MujocoOptions())
    assert "rollers='jointless'" in repr(MujocoOptions(rollers="jointless"))
    assert MujocoOptions() != MujocoOptions(rollers="jointless")
    assert math.isfinite(MU_FREE)


def test_batch_runs_the_option_like_the_single_model():
    """The batched backend (what the MuJoCo envs step) passes the option through: two envs on
    ``MujocoBatch`` follow two ``MujocoCMD`` stepped alike bit for bit, and a batch pickled
    half-way continues identically."""
    import pickle

    from cmd_env.mujoco.batch import ENV_DEFAULT_OPTIONS, MujocoBatch

    # (the envs' default is jointless too, BENCHMARK_MODEL: 12 rollers and the elliptic cone differ from it)
    opts = dict(rollers="jointless", cone="elliptic", wheel_contacts="deepest", n_rollers=12)
    batch = MujocoBatch(P, 2, 0.01, options=opts, n_threads=1)
    sims = [MujocoCMD(P, **{**ENV_DEFAULT_OPTIONS, **opts}) for _ in range(2)]
    assert batch.sims[0].index.n_rollers == 12 and batch.sims[0].options.cone == "elliptic"
    v0 = np.array([[0.3, 0.2, 0.5, 0.0], [-0.2, 0.4, -1.0, 0.0]])
    batch.reset_state(np.arange(2), np.zeros((2, 4)), v0)
    for s, v in zip(sims, v0):
        s.set_state(np.zeros(4), v)
    assert batch.sims[0].model.nv == 14
    taus = np.random.default_rng(5).uniform(-0.1, 0.1, (20, 2, P.n_w))
    clone = None
    for k, tau in enumerate(taus):
        if k == 10:
            clone = pickle.loads(pickle.dumps(batch))
        _, V = batch.step(tau)
        for s, t in zip(sims, tau):
            s.data.ctrl[s.index.actuators] = t
            s.advance(10, finish=True)
    for s, b in zip(sims, batch.sims):
        assert np.array_equal(s.data.qpos, b.data.qpos) and np.array_equal(s.data.qvel, b.data.qvel)
    np.testing.assert_array_equal(V[0], sims[0].get_state()[1])
    for tau in taus[10:]:
        clone.step(tau)
    for s, c in zip(sims, clone.sims):
        assert np.array_equal(s.data.qpos, c.data.qpos) and np.array_equal(s.data.qvel, c.data.qvel)
    batch.close()
    clone.close()
