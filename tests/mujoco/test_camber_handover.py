"""Fig 5 and the cambered wheel (docs/mujoco.md "Fig 5 on one contact per wheel: the cambered
hand-over"): the truncated-roller option, the contact's axial position on a roller, the roll of
the suspended axle under an axial acceleration, and the centred wheel's roller axis when the
body leans.

Known answers: the lowest point of a sampled ellipsoid surface (second derivation of
``RollerGeometry.contact_axial``), the axial position of each kept contact recomputed from
MuJoCo's own geom poses, the statics of the suspension (roll = moment / roll stiffness), and the
paper's roller axis ``Rz(alpha_i) b_x`` in the non-pitching frame B.
"""

from __future__ import annotations

import math

import mujoco
import numpy as np
import pytest

from cmd_env.errors import ParameterError
from cmd_env.model import CMDParams
from cmd_env.model.kinematics import inverse_kinematics
from cmd_env.mujoco import MujocoCMD
from cmd_env.mujoco.builder import MujocoOptions
from cmd_env.mujoco.checks import hold_upright
from cmd_env.mujoco.geometry import design_rollers

P = CMDParams.paper()
CANDIDATE = dict(rollers="jointless", wheel_contacts="deepest", cone="pyramidal")


def _rx(a):
    c, s = math.cos(a), math.sin(a)
    return np.array([[1, 0, 0], [0, c, -s], [0, s, c]])


def _rz(a):
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]])


def test_contact_axial_is_the_lowest_point_of_the_ellipsoid():
    g = design_rollers(P.r_w, P.r_r, 12, math.pi / 4)
    # sampled ellipsoid surface (u along the axis, v around it) in the roller frame
    u, v = np.meshgrid(np.linspace(-1, 1, 1601), np.linspace(0, 2 * math.pi, 721), indexing="ij")
    r = np.sqrt(1 - u**2)
    pts = np.stack([g.A * u, g.b * r * np.cos(v), g.b * r * np.sin(v)], -1).reshape(-1, 3)
    for beta in (-0.25, -0.1, 0.05, math.pi / 12):
        R = _rx(beta) @ _rz(g.alpha)  # roller k at angle beta from the bottom (wheel frame)
        z = pts @ R.T[:, 2]
        s_num = pts[np.argmin(z), 0]  # axial coordinate of the lowest sampled point
        assert float(g.contact_axial(beta)) == pytest.approx(s_num, abs=2e-5)
    # the hand-over at beta = pi / N: 9.39 mm from the centre, where dx = 6.02 mm
    assert g.handover_axial() == pytest.approx(abs(float(g.contact_axial(math.pi / 12))), rel=1e-12)
    assert g.handover_axial() == pytest.approx(9.39e-3, abs=0.01e-3)
    assert abs(float(g.contact_dx(math.pi / 12))) == pytest.approx(6.02e-3, abs=0.01e-3)


def test_truncation_option_is_validated():
    assert "roller_truncation" not in repr(MujocoOptions())
    o = MujocoOptions(wheel_contacts="deepest", roller_truncation=0)
    assert o.roller_truncation == 0.0 and isinstance(o.roller_truncation, float)
    assert "roller_truncation=0.0" in repr(o)
    for bad in (-0.1, 1.5, True, "0", float("nan")):
        with pytest.raises(ParameterError, match="roller_truncation"):
            MujocoOptions(wheel_contacts="deepest", roller_truncation=bad)
    with pytest.raises(ParameterError, match="roller_truncation"):
        MujocoOptions(wheel_contacts="all", roller_truncation=0.0)
    with pytest.raises(ParameterError, match="roller_truncation"):
        MujocoOptions(wheel_contacts="deepest", roller_shape="sphere", roller_truncation=0.0)


def _cambered(sim, rho, wheel_angle):
    """Pose at rest: the axle rolled by ``rho`` about the world y axis through B, each wheel's
    suspension slide set so that every wheel centre keeps its height (a camber of ``rho``), all
    wheels at ``wheel_angle``; contacts from ``sim.forward()`` (the model's own selection)."""
    d, idx = sim.data, sim.index
    sim.set_state(np.zeros(4), np.zeros(4))
    d.qpos[idx.wheel_qpos] = wheel_angle
    q0 = d.qpos[idx.root_qpos + 3: idx.root_qpos + 7].copy()
    qr = np.zeros(4)
    mujoco.mju_axisAngle2Quat(qr, np.array([0.0, 1.0, 0.0]), rho)
    q = np.zeros(4)
    mujoco.mju_mulQuat(q, qr, q0)
    d.qpos[idx.root_qpos + 3: idx.root_qpos + 7] = q
    d.qpos[idx.susp_qpos] += P.l_arr * math.tan(rho)
    sim.forward()


def _axial_positions(sim):
    """Axial position of every roller contact on its roller (from MuJoCo's geom poses) by wheel."""
    d, idx = sim.data, sim.index
    out = {}
    for c in range(d.ncon):
        g = int(max(d.contact.geom[c]))
        hit = np.argwhere(idx.roller_geoms == g)
        if not len(hit):
            continue
        axis = d.geom_xmat[g].reshape(3, 3)[:, 0]
        out.setdefault(int(hit[0, 0]), []).append(float((d.contact.pos[c] - d.geom_xpos[g]) @ axis))
    return out


@pytest.mark.parametrize("rollers", ["jointless", "jointed"])
def test_truncated_rollers_carry_only_within_their_length(rollers):
    g = design_rollers(P.r_w, P.r_r, 12, math.pi / 4)
    s_h = g.handover_axial()
    cut = MujocoCMD(P, rollers=rollers, wheel_contacts="deepest", roller_truncation=0.0)
    whole = MujocoCMD(P, rollers=rollers, wheel_contacts="deepest")
    assert cut._s_max == pytest.approx([s_h] * P.n_w, rel=1e-12)
    beyond = 0
    angles = np.linspace(-math.pi / 12, math.pi / 12, 25)
    for rho in (0.0, 0.006):
        for th in angles:
            _cambered(cut, rho, th)
            _cambered(whole, rho, th)
            for w, s in _axial_positions(cut).items():
                assert len(s) == 1 and abs(s[0]) <= s_h * (1 + 1e-9)
            sw = _axial_positions(whole)
            beyond += sum(abs(x) > 1.02 * s_h for s in sw.values() for x in s)
            if rho == 0.0:  # level floor: the same contact as the whole barrels (no wheel loses it)
                sc = _axial_positions(cut)
                assert sorted(sc) == sorted(sw)
                for w in sc:
                    assert sc[w] == pytest.approx(sw[w], abs=1e-9)
    # cambered, the whole barrels carry past the hand-over on the lower end of some wheels
    assert beyond > 0


def test_truncation_keeps_the_default_and_deepest_models():
    """Off (None) the selection is the old one: same trajectory bit for bit as a model built
    without the field set (a second construction of the same options)."""
    def run(**o):
        s = MujocoCMD(P, **o)
        s.set_state(np.zeros(4), np.array([0.5, 0.3, 1.5, 0.0]))
        rng = np.random.default_rng(1)
        for _ in range(8):
            s.step(rng.uniform(-0.3, 0.3, P.n_w), 10)
        return s.data.qpos.copy(), s.data.qvel.copy()

    for o in (dict(wheel_contacts="deepest"), CANDIDATE):
        a, b = run(**o), run(**o, roller_truncation=None)
        assert np.array_equal(a[0], b[0]) and np.array_equal(a[1], b[1])


def test_roll_of_the_suspended_axle_under_axial_acceleration():
    """Steady turning while strafing, (v_x, v_y, phi_dot) = (0, 1, 3), wheels servoed, pendulum
    held upright: the body accelerates along the axle at a_x = -phi_dot v_y, and the suspension
    springs (stiffness k on each wheel at l_i) take the moment m a_x h_G of the inertial force at
    the robot's centre of mass height h_G: roll = m a_x h_G / (k sum l_i^2) (statics; the
    contacts' compliance and the wheels' gyroscopic moment add a few %)."""
    k = MujocoOptions().suspension_stiffness  # the default 8000 N/m (Fig 5's camber)
    s = MujocoCMD(P, **CANDIDATE)
    cmd = np.array([0.0, 1.0, 3.0])
    wf = inverse_kinematics(cmd, P)
    s.set_state(np.zeros(4), np.r_[cmd, 0.0])
    integ = np.zeros(P.n_w)
    rolls, v = [], []
    for n in range(600):
        err = wf - s.sensors.wheel_rates_absolute()
        integ += err * s.dt
        hold_upright(s)
        s.step(np.clip(0.05 * err + 2.5 * integ, -P.tau_max, P.tau_max))
        if n >= 300:
            rolls.append(s.roll())
            v.append(s.get_state()[1])
    v = np.mean(v, axis=0)
    m = P.m_p + P.n_w * P.m_w
    h_g = (P.m_p * (P.r_w + P.h) + P.n_w * P.m_w * P.r_w) / m
    a_x = -v[2] * v[1]
    rho = m * a_x * h_g / (k * np.sum(P.l_arr**2))
    # sign: roll > 0 when the +x end is higher; accelerating towards -x (a_x < 0) loads the
    # +x end, which sinks
    assert rho < 0
    assert np.mean(rolls) == pytest.approx(rho, rel=0.15)


def test_centred_wheel_roller_axis_does_not_pitch_with_the_body():
    """The centred tread's first tangent is the paper's roller axis Rz(alpha_i) b_x in the
    non-pitching frame B (x along the axle, y horizontal), whatever the lean."""
    s = MujocoCMD(P, wheel_contacts="centred")
    for phi, th in ((0.3, -0.45), (-1.0, 0.3)):
        s.set_state(np.array([0.0, 0.0, phi, th]), np.zeros(4))
        d = s.data
        x = np.array([math.cos(phi), math.sin(phi), 0.0])
        y = np.array([-math.sin(phi), math.cos(phi), 0.0])
        seen = 0
        for c in range(d.ncon):
            w = np.argwhere(s.index.tread_geoms == max(d.contact.geom[c]))
            if not len(w):
                continue
            a = P.alpha_arr[int(w[0, 0])]
            t1 = d.contact.frame[c][3:6]
            assert t1 == pytest.approx(math.cos(a) * x + math.sin(a) * y, abs=1e-6)
            seen += 1
        assert seen == P.n_w


def test_truncation_compiled_period_equals_the_python_loop():
    """The truncation runs in the compiled jointless period and in the Python loop: the same
    trajectory bit for bit (a second implementation of the same steps); and it changes this
    turning, strafing run (some contact was beyond a roller's end)."""
    def run(**o):
        o = {"roller_truncation": 0.0, **o}
        s = MujocoCMD(P, **CANDIDATE, **o)
        s.set_state(np.zeros(4), np.array([0.5, 1.0, 3.0, 0.0]))
        rng = np.random.default_rng(2)
        for _ in range(20):
            hold_upright(s)
            s.step(rng.uniform(-0.3, 0.3, P.n_w), 10)
        return s.data.qpos.copy(), s.data.qvel.copy()

    a, b = run(), run(compiled_period=False)
    assert np.array_equal(a[0], b[0]) and np.array_equal(a[1], b[1])
    c = run(roller_truncation=None)
    assert not np.array_equal(a[0], c[0])  # the option changed the run (contacts were dropped)
