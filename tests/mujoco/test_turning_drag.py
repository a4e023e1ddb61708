"""Turning drag of the roller model (issue #10): one load-carrying contact per wheel.

Known answers: the analytic model's closed form for pure yaw (``cmd_env.model.rhs``: the
torques ``(k_vw + k_rw) J (0, 0, phi_dot)`` hold ``phi_dot``), energy conservation (the power
decomposition's balance), and MuJoCo's own ``mj_fwdPosition`` (the constraint rebuild after the
contact selection must reproduce it bit for bit when nothing is dropped).
"""

from __future__ import annotations

import mujoco
import numpy as np
import pytest

from cmd_env.errors import ParameterError
from cmd_env.model import CMDParams, rhs
from cmd_env.mujoco import MujocoCMD, _fast
from cmd_env.mujoco.checks import hold_upright
from cmd_env.mujoco.drag import handover_jumps, open_loop_yaw, power_decomposition, yaw_torques
from cmd_env.mujoco.sim import _STAGE_POS

P = CMDParams.paper()


def test_yaw_torques_hold_pure_yaw_in_the_analytic_model():
    for w in (-3.0, 2.0, 6.0):
        tau = yaw_torques(P, w)
        _, vdot = rhs(np.zeros(4), np.array([0.0, 0.0, w, 0.0]), tau, P)
        np.testing.assert_allclose(vdot, 0.0, atol=1e-12)
        assert np.all(np.abs(tau) > 0)


def _roller_contacts_per_wheel(s: MujocoCMD) -> np.ndarray:
    d = s.data
    r = s._geom_roller[d.contact.geom[: d.ncon]].max(axis=1)
    return np.bincount(r[r >= 0] // s.index.n_rollers, minlength=P.n_w)


def test_one_roller_contact_per_wheel_with_deepest_several_with_all():
    worst = {}
    for mode in ("deepest", "all"):
        s = MujocoCMD(P, wheel_contacts=mode)
        s.set_state(np.zeros(4), np.array([0.5, 0.3, 4.0, 0.0]))
        rng = np.random.default_rng(4)
        w = 0
        for _ in range(150):
            hold_upright(s)
            s.step(rng.uniform(-0.2, 0.2, P.n_w))
            s.forward()  # the contacts at the new state (selected), as the envs read them
            w = max(w, int(_roller_contacts_per_wheel(s).max()))
        worst[mode] = w
        assert s.warning_count() == 0
    assert worst["deepest"] == 1
    assert worst["all"] >= 2


def test_constraint_rebuild_reproduces_mj_fwdPosition_bit_for_bit():
    """``_select_contacts`` rebuilds the constraints with ``mj_makeConstraint``, ``mj_island``
    and ``mj_projectConstraint`` when it drops a contact: run that rebuild on every step without
    dropping anything and the trajectory must be ``advance``'s to the last bit."""
    a, b = MujocoCMD(P, wheel_contacts="all"), MujocoCMD(P, wheel_contacts="all")
    for s in (a, b):
        s.set_state(np.array([0.1, -0.2, 0.3, 0.05]), np.array([0.6, 0.3, 1.5, 0.0]))
    rng = np.random.default_rng(7)
    m, d = b.model, b.data
    for _ in range(20):
        tau = rng.uniform(-0.5, 0.5, P.n_w)
        a.step(tau, 10)
        d.ctrl[b.index.actuators] = tau
        b._check_contacts()
        for _ in range(10):
            mujoco.mj_checkPos(m, d)
            mujoco.mj_checkVel(m, d)
            mujoco.mj_fwdPosition(m, d)
            mujoco.mj_makeConstraint(m, d)
            mujoco.mj_island(m, d)
            mujoco.mj_projectConstraint(m, d)
            mujoco.mj_sensorPos(m, d)
            if d.ncon and b._cview is None:
                b._check_contacts()
            _fast.pre_step(d.ncon, b._cgeom, b._cpos, *b._args)
            mujoco.mj_forwardSkip(m, d, _STAGE_POS, 0)
            mujoco.mj_checkAcc(m, d)
            b._integrate(m, d)
    assert d.nefc > 0
    np.testing.assert_array_equal(a.data.qpos, d.qpos)
    np.testing.assert_array_equal(a.data.qvel, d.qvel)


def test_open_loop_yaw_keeps_the_analytic_rate_per_torque():
    """Under the analytic steady yaw torques for 4 rad/s the analytic model stays at 4 rad/s;
    the roller model now stays within 3 % for 2 s (it lost 22 % with every contact carrying
    load: the hand-over scrub)."""
    r = {mode: open_loop_yaw(P, 4.0, t_end=2.0, wheel_contacts=mode) for mode in ("deepest", "all")}
    assert r["deepest"]["phi_dot_ss"] == 4.0
    assert r["deepest"]["rate_per_torque_ratio"] > 0.97
    assert r["all"]["rate_per_torque_ratio"] < 0.85


def test_power_decomposition_balances_and_finds_the_hand_over_scrub():
    """Turning on the spot at 6 rad/s: the decomposition accounts for the motors' power (energy
    balance within 1 %); with every contact carrying load most of the excess over the analytic
    dissipation is friction on wheels touching with two rollers; with one contact per wheel the
    motor power is within 10 % of the analytic closed form."""
    out = {mode: power_decomposition(P, (0.0, 0.0, 6.0), t_end=0.5, t_skip=0.2, wheel_contacts=mode)
           for mode in ("deepest", "all")}
    for o in out.values():
        assert abs(o["balance"]) < 0.01 * o["motor"]
        np.testing.assert_allclose(o["k_rw"], P.k_rw * np.sum((yaw_torques(P, 6.0) / (P.k_vw + P.k_rw))**2),
                                   rtol=0.02)
    a, d = out["all"], out["deepest"]
    assert a["share_multi"] > 0.01 and d["share_multi"] == 0.0
    assert a["contact_friction_multi"] > 0.6 * (a["motor"] - a["power_analytic"])
    assert abs(d["motor"] / d["power_analytic"] - 1) < 0.10
    assert a["motor"] / a["power_analytic"] > 1.5


def test_wheel_contacts_option_is_validated_and_all_is_the_default():
    with pytest.raises(ParameterError, match="wheel_contacts"):
        MujocoCMD(P, wheel_contacts="one")
    from cmd_env.mujoco.builder import MujocoOptions

    assert MujocoOptions().wheel_contacts == "all"  # docs/mujoco.md: "deepest" tips Fig 5 over


@pytest.mark.slow
def test_centred_wheel_carries_the_inertial_velocity_and_fig5_scenarios():
    """With the idealised wheel (``wheel_contacts="centred"``) Fig 5 stands (it tips over with
    ``"deepest"``) and Figs 5, 7, 8 track within 2x the analytic RMS (issue #10's target; the
    default model: Fig 7 11.2x, Fig 8 4.9x). ~4 min."""
    from cmd_env.mujoco.fidelity import scenario_rows

    rows = scenario_rows(P, names=("fig5", "fig8", "fig7"), progress=lambda m: None,
                         options={"wheel_contacts": "centred"})
    for name, r in rows:
        assert not r["mujoco"]["fell"], name
        assert r["mujoco"]["rms"] <= 2.0 * r["analytic"]["rms"], (name, r)


@pytest.mark.parametrize("rollers", ["jointed", "jointless"])
def test_the_wheel_rate_jumps_at_each_hand_over_by_eq8_at_the_new_contact_lever(rollers):
    """Turning with one contact per wheel, the contact runs ~11 mm along the axle on each roller
    and jumps back at the hand-over; eq (8) evaluated with the contact's lever ``l_i + dx``
    predicts the wheel-rate jump (``phi_dot Ddx / r_w`` ~ 1.5 rad/s at 4 rad/s) -- the inelastic
    jump that is the single-contact model's extra turning drag (docs/mujoco.md "Turning drag:
    the hand-over impact"). Measured across every hand-over of 1.3 s of open-loop yaw."""
    r = handover_jumps(P, 4.0, rollers=rollers, wheel_contacts="deepest", cone="pyramidal")
    p, m = r["predicted"], r["measured"]
    assert len(p) >= 80 and np.all(r["jumps_per_s"] > 10), r["jumps_per_s"]
    assert np.all(np.abs(np.abs(r["ddx"]) - 0.011) < 0.002), r["ddx"]  # the barrel's sweep at 12 rollers
    assert 1.2 < np.mean(np.abs(p)) < 1.8  # ~ phi_dot * 11 mm / r_w
    slope = float(np.polyfit(p, m, 1)[0])
    assert 0.9 < slope < 1.1 and np.corrcoef(p, m)[0, 1] > 0.95, (slope, np.corrcoef(p, m))


def test_hand_over_jumps_need_a_single_contact_per_wheel():
    with pytest.raises(ParameterError, match="wheel_contacts"):
        handover_jumps(P, 4.0)
