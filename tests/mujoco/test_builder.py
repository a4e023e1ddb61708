"""Builder: every preset builds, masses/inertias match the parameters, typed errors."""

import math

import mujoco
import numpy as np
import pytest

from cmd_env.errors import ParameterError
from cmd_env.model.params import CMDParams
from cmd_env.mujoco import MujocoCMD, MujocoOptions, build
from cmd_env.mujoco.checks import hold_upright, run_wheel_rates
from cmd_env.mujoco.geometry import design_rollers

PRESETS = ["paper", "prototype"]


def _wheel_inertia_about_centre(model, data, wheel_body):
    """(mass, 3x3 inertia) of a wheel hub + its rollers about the wheel centre, wheel frame."""
    R_w = data.xmat[wheel_body].reshape(3, 3)
    c_w = data.xpos[wheel_body]
    mass, J = 0.0, np.zeros((3, 3))
    for b in range(model.nbody):
        if b != wheel_body and model.body_parentid[b] != wheel_body:
            continue
        m = model.body_mass[b]
        Rb = data.ximat[b].reshape(3, 3)
        r = R_w.T @ (data.xipos[b] - c_w)
        Ib = R_w.T @ Rb @ np.diag(model.body_inertia[b]) @ Rb.T @ R_w
        J += Ib + m * (r @ r * np.eye(3) - np.outer(r, r))
        mass += m
    return mass, J


@pytest.mark.parametrize("preset", PRESETS)
@pytest.mark.parametrize("n_rollers", [8, 12, 20])
def test_presets_build_with_the_parameters_masses(preset, n_rollers):
    p = CMDParams.preset(preset)
    b = build(p, n_rollers)
    m, d = b.model, mujoco.MjData(b.model)
    mujoco.mj_forward(m, d)
    # free joint, per wheel: suspension slide (default), wheel hinge, N roller hinges
    assert m.nv == 6 + p.n_w * (2 + n_rollers)
    assert build(p, n_rollers, MujocoOptions(suspension_stiffness=None)).model.nv == 6 + p.n_w * (1 + n_rollers)
    assert m.nu == p.n_w
    np.testing.assert_allclose(m.body_subtreemass[b.index.pendulum_body], p.m_p + p.n_w * p.m_w, rtol=1e-12)
    pend = b.index.pendulum_body
    np.testing.assert_allclose(m.body_mass[pend], p.m_p)
    np.testing.assert_allclose(m.body_ipos[pend], [0, 0, p.h], atol=1e-12)
    # I_p = (pitch, roll, yaw) about the pendulum's (x = axle, y = forward, z = up): unsorted,
    # and no rotation of the inertia frame, so a pitch/yaw swap cannot pass
    np.testing.assert_allclose(m.body_inertia[pend], p.I_p, rtol=1e-12)
    np.testing.assert_allclose(m.body_iquat[pend], [1.0, 0.0, 0.0, 0.0], atol=1e-12)
    for i, wb in enumerate(b.index.wheel_bodies):
        mass, J = _wheel_inertia_about_centre(m, d, wb)
        assert mass == pytest.approx(p.m_w, rel=1e-12)
        np.testing.assert_allclose(np.diag(J), [p.I_wx, p.I_wyz, p.I_wyz], rtol=1e-9)
        assert np.max(np.abs(J - np.diag(np.diag(J)))) < 1e-12
        np.testing.assert_allclose(d.xpos[wb] - d.xpos[pend], [p.l[i], 0, 0], atol=1e-12)
    # damping and torque limits from the parameters
    np.testing.assert_allclose(m.dof_damping[b.index.wheel_dof], p.k_vw)
    np.testing.assert_allclose(m.dof_damping[b.index.roller_dof.ravel()], p.k_vr)
    np.testing.assert_allclose(m.actuator_ctrlrange[b.index.actuators], [[-p.tau_max, p.tau_max]] * p.n_w)


def test_roller_axes_are_at_alpha_when_at_the_bottom():
    p = CMDParams.paper()
    b = build(p, 12)
    d = mujoco.MjData(b.model)
    mujoco.mj_forward(b.model, d)
    for i in range(p.n_w):
        jid = b.model.dof_jntid[b.index.roller_dof[i, 0]]  # roller 0 is at the bottom at rest
        axis = d.xaxis[jid]
        np.testing.assert_allclose(axis, [math.cos(p.alpha[i]), math.sin(p.alpha[i]), 0.0], atol=1e-12)


OTHER_DESIGNS = {
    # 3 wheels, unevenly spaced (the reviewer's l), mixed roller angles
    "3w": dict(l=(-0.09, 0.02, 0.1), alpha_deg=(30, -60, 45)),
    "5w": dict(l=tuple(np.linspace(-0.1, 0.1, 5)), alpha_deg=(45, -45, 60, -30, 45)),
}
SIGNED_COMMANDS = [(0.2, 0, 0), (-0.2, 0, 0), (0, 0.2, 0), (0, -0.2, 0), (0, 0, 1.0), (0, 0, -1.0)]


@pytest.mark.parametrize("design", list(OTHER_DESIGNS))
def test_other_wheel_counts_and_angles_build_and_stand(design):
    d = OTHER_DESIGNS[design]
    p = CMDParams.paper(l=d["l"], alpha=tuple(np.radians(d["alpha_deg"])))
    n_w = p.n_w
    sim = MujocoCMD(p, n_rollers=10)
    m, data = sim.model, sim.data
    pend = sim.index.pendulum_body
    # closed forms: total mass m_p + n_w m_w; CoM m_p h / M above the axle (wheel + roller
    # centroids are on the axle) and m_w sum(l) / M along it
    M = p.m_p + n_w * p.m_w
    assert m.body_subtreemass[pend] == pytest.approx(M, rel=1e-12)
    com = data.subtree_com[pend] - data.xpos[pend]
    np.testing.assert_allclose(com, [p.m_w * sum(p.l) / M, 0.0, p.m_p * p.h / M], atol=1e-12)
    for _ in range(300):
        sim.step(np.zeros(n_w))
    p_, v_ = sim.get_state()
    assert np.all(np.isfinite(p_)) and abs(sim.sensors.base_height() - p.r_w) < 1e-3


@pytest.mark.parametrize("design", list(OTHER_DESIGNS))
def test_other_wheel_counts_drive_as_eq8_predicts_with_the_right_signs(design):
    """Wheels servoed to inverse_kinematics' rates for +-v_x, +-v_y, +-phi_dot (held upright):
    the measured body velocity has the commanded sign and magnitude within 3 %, and the other
    components stay within 3 % of the command (a sign or l_i/alpha_i mix-up cannot pass)."""
    d = OTHER_DESIGNS[design]
    p = CMDParams.paper(l=d["l"], alpha=tuple(np.radians(d["alpha_deg"])))
    for cmd in SIGNED_COMMANDS:
        r = run_wheel_rates(MujocoCMD(p, n_rollers=10), cmd)
        assert r.servo_error < 0.01, (cmd, r.servo_error)  # else the test is moot
        i = int(np.argmax(np.abs(cmd)))
        assert np.sign(r.measured[i]) == np.sign(cmd[i]), (cmd, r.measured)
        assert r.measured[i] / cmd[i] == pytest.approx(1.0, abs=0.03), (cmd, r.measured)
        assert r.rel_error < 0.03, (cmd, r.measured)


def test_xml_dump_compiles_to_the_same_model():
    b = build(CMDParams.paper(), 12)
    m2 = mujoco.MjModel.from_xml_string(b.to_xml())
    assert (m2.nq, m2.nv, m2.nu, m2.nbody, m2.ngeom) == (b.model.nq, b.model.nv, b.model.nu,
                                                         b.model.nbody, b.model.ngeom)
    np.testing.assert_allclose(m2.body_mass, b.model.body_mass, rtol=1e-5)  # XML: 6 digits


def test_invalid_params_raise_the_analytic_models_error():
    with pytest.raises(ParameterError) as e:
        MujocoCMD(CMDParams.paper(m_p=-1.0))
    assert e.value.field == "m_p"
    with pytest.raises(ParameterError) as e:
        MujocoCMD(CMDParams.paper(alpha=(0.0, 0.5, 0.5, -0.5)))
    assert e.value.field.startswith("alpha")


@pytest.mark.parametrize("kwargs, field", [
    (dict(n_rollers=2), "n_rollers"),
    (dict(n_rollers=2.5), "n_rollers"),
    (dict(timestep=-1e-3), "timestep"),
    (dict(solref_timeconst=1e-4), "solref_timeconst"),
    (dict(cone="round"), "cone"),
    (dict(roller_shape="cube"), "roller_shape"),
    (dict(roller_mass_fraction=1.5), "roller_mass_fraction"),
    (dict(impratio=0.1), "impratio"),
    (dict(no_such_option=1), "no_such_option"),
    # wrong types: a typed error naming the field, never a TypeError or a silent int(1.7)
    (dict(solimp=5), "solimp"),
    (dict(solimp=(0.9, 0.95, 0.001, 0.5)), "solimp"),
    (dict(solimp=(0.9, 0.95, 0.001, 0.5, "x")), "solimp"),
    (dict(solimp=(0.9, 0.95, 0.001, 1.5, 2.0)), "solimp"),
    (dict(solimp=(0.9, 0.95, 0.001, 0.5, 0.5)), "solimp"),
    (dict(noslip_iterations="x"), "noslip_iterations"),
    (dict(noslip_iterations=1.7), "noslip_iterations"),
    (dict(noslip_iterations=-1), "noslip_iterations"),
    (dict(solver_iterations=2.0), "solver_iterations"),
    (dict(condim=3.0), "condim"),
    (dict(condim=2), "condim"),
    (dict(condim=True), "condim"),
    (dict(roller_semi_axis="a"), "roller_semi_axis"),
    (dict(roller_semi_axis=-0.01), "roller_semi_axis"),
    (dict(roller_semi_axis=float("nan")), "roller_semi_axis"),
    (dict(roller_semi_axis=1.0), "roller_semi_axis"),  # valid type, beyond the geometry's range
    (dict(contact_pairs="no"), "contact_pairs"),
    (dict(contact_pairs=1), "contact_pairs"),
    (dict(visual="yes"), "visual"),
    (dict(visual=None), "visual"),
    (dict(accelerometer_sensor=0), "accelerometer_sensor"),
    (dict(integrator=["euler"]), "integrator"),
    (dict(jacobian=None), "jacobian"),
    (dict(rolling_friction="none"), "rolling_friction"),
    (dict(roller_contacts="now"), "roller_contacts"),
    (dict(timestep="0.002"), "timestep"),
    (dict(friction=True), "friction"),
])
def test_builder_options_raise_parameter_error_naming_the_field(kwargs, field):
    with pytest.raises(ParameterError) as e:
        MujocoCMD(CMDParams.paper(), **kwargs)
    assert e.value.field == field
    assert field in str(e.value)


def test_valid_option_types_are_accepted_and_normalised():
    o = MujocoOptions(condim=np.int64(4), noslip_iterations=np.int32(2), contact_pairs=np.bool_(False),
                      solimp=[0.8, 0.9, 0.002, 0.4, 3], roller_semi_axis=0.02)
    assert (o.condim, o.noslip_iterations, o.contact_pairs) == (4, 2, False)
    assert type(o.condim) is int and type(o.contact_pairs) is bool
    assert o.solimp == (0.8, 0.9, 0.002, 0.4, 3.0)
    b = build(CMDParams.paper(), 8, o)
    assert b.model.npair == 0 and b.model.opt.noslip_iterations == 2


@pytest.mark.parametrize("friction", ["eq23", "author"])
def test_analytic_friction_models_mujoco_cannot_reproduce_are_rejected(friction):
    """The MuJoCo model's joint damping is the Rayleigh dissipation: a params object asking
    for the paper's eq (23) or the author's variant would silently simulate a different robot
    than the analytic backend, so it is refused, naming the field and the allowed value."""
    prm = CMDParams.paper(friction=friction)
    with pytest.raises(ParameterError) as e:
        build(prm, 12)
    assert e.value.field == "friction" and e.value.value == friction
    assert "rayleigh" in str(e.value)
    with pytest.raises(ParameterError):
        MujocoCMD(prm)
    # the documented fix builds
    assert build(prm.replace(friction="rayleigh"), 8).params.friction == "rayleigh"


def test_bad_options_object_is_rejected():
    with pytest.raises(ParameterError) as e:
        build(CMDParams.paper(), 12, {"timestep": 0.001})
    assert e.value.field == "options"


def test_heavy_rollers_that_leave_no_hub_inertia_are_rejected():
    with pytest.raises(ParameterError) as e:
        build(CMDParams.paper(I_wx=1e-6), 12, MujocoOptions(roller_mass_fraction=0.9))
    assert e.value.field == "roller_mass_fraction"


def test_not_a_params_object():
    with pytest.raises(ParameterError):
        build({"m_p": 1.0}, 12)


# ------------------------------------------------------------------ geometry against MuJoCo
def _ellipsoid_lowest_point_bruteforce(c, R, semi, n=400):
    u, w = np.meshgrid(np.linspace(0, np.pi, n), np.linspace(0, 2 * np.pi, n))
    pts = np.stack([np.cos(u), np.sin(u) * np.cos(w), np.sin(u) * np.sin(w)], -1) * semi
    world = pts.reshape(-1, 3) @ R.T + c
    return world[:, 2].min()


def test_envelope_formula_matches_the_ellipsoid_surface():
    g = design_rollers(0.03, 0.0055, 12, math.pi / 4)
    for beta in (0.0, 0.1, 0.2, math.pi / 12):
        c = np.array([0, g.R_c * math.sin(beta), -g.R_c * math.cos(beta)])
        Rx = np.array([[1, 0, 0], [0, math.cos(beta), -math.sin(beta)], [0, math.sin(beta), math.cos(beta)]])
        a = g.alpha
        Rr = Rx @ np.array([[math.cos(a), -math.sin(a), 0], [math.sin(a), math.cos(a), 0], [0, 0, 1]])
        zmin = _ellipsoid_lowest_point_bruteforce(c, Rr, np.array([g.A, g.b, g.b]))
        assert -zmin == pytest.approx(float(g.height(beta)), abs=2e-7)


def test_designed_wheel_is_round_and_mean_radius_is_r_w():
    for n, tol in ((8, 1.5e-4), (12, 3e-5), (20, 5e-6)):
        mean, ptp = design_rollers(0.03, 0.0055, n, math.pi / 4).ripple()
        assert mean == pytest.approx(0.03, rel=1e-4)
        assert ptp < tol
    # tangent spheres are much more polygonal: R_c (1 - cos(pi/N))
    g = design_rollers(0.03, 0.0055, 12, math.pi / 4, "sphere")
    assert g.ripple()[1] == pytest.approx(g.R_c * (1 - math.cos(math.pi / 12)), rel=1e-3)


@pytest.mark.parametrize("shape", ["ellipsoid", "sphere"])
def test_mujoco_contact_distance_matches_the_envelope(shape):
    """MuJoCo's own collision of the roller with the floor agrees with H(beta)."""
    p = CMDParams.paper()
    sim = MujocoCMD(p, n_rollers=12, roller_shape=shape)
    m, d, idx = sim.model, sim.data, sim.index
    for theta in (0.0, 0.07, 0.2):
        d.qpos[idx.wheel_qpos] = theta
        z = 0.0295  # below the envelope: MuJoCo reports contacts with dist < 0
        d.qpos[idx.root_qpos + 2] = z
        d.qpos[idx.root_qpos + 3: idx.root_qpos + 7] = [1, 0, 0, 0]
        mujoco.mj_forward(m, d)
        dists = {}
        for k in range(d.ncon):
            c = d.contact[k]
            dists.setdefault(int(c.geom[1] if c.geom[0] == idx.floor_geom else c.geom[0]), c.dist)
        g = sim.geometries[0]
        expected = z - float(g.wheel_height(theta))
        got = [dist for gid, dist in dists.items() if gid in set(idx.roller_geoms[0])]
        assert got, "no contact found within the margin"
        assert min(got) == pytest.approx(expected, abs=2e-6)


def test_contact_pairs_and_contype_bits_give_the_same_physics():
    """The explicit-pair collision setup (default, faster) is the same model as the bit filter."""
    p = CMDParams.paper()
    sims = [MujocoCMD(p, n_rollers=12, contact_pairs=cp) for cp in (True, False)]
    assert sims[0].model.npair > 0 and sims[1].model.npair == 0
    for s in sims:
        s.set_state(np.array([0, 0, 0.3, 0.02]), np.array([0.1, 0.2, 0.3, 0.0]))
        for _ in range(250):
            s.step(np.array([0.02, -0.01, 0.03, 0.0]))
    (pa, va), (pb, vb) = sims[0].get_state(), sims[1].get_state()
    np.testing.assert_allclose(pa, pb, atol=1e-6)
    np.testing.assert_allclose(va, vb, atol=1e-5)


def test_contact_point_moves_along_the_axle_as_the_geometry_predicts():
    """The moving l_i of the paper: MuJoCo's contact sits at l_i + contact_dx(beta, alpha_i)."""
    p = CMDParams.paper()
    sim = MujocoCMD(p, n_rollers=12)
    m, d, idx = sim.model, sim.data, sim.index
    for theta in (0.05, 0.15, -0.2):
        d.qpos[idx.wheel_qpos] = theta
        d.qpos[idx.root_qpos + 2] = 0.0299
        d.qpos[idx.root_qpos + 3: idx.root_qpos + 7] = [1, 0, 0, 0]
        mujoco.mj_forward(m, d)
        for i in range(p.n_w):
            g = sim.geometries[i]
            beta = float(g.active_beta(theta))
            xs = [d.contact[k].pos[0] for k in range(d.ncon)
                  if d.contact[k].geom[1] in set(idx.roller_geoms[i])]
            deepest = min((d.contact[k].dist, d.contact[k].pos[0]) for k in range(d.ncon)
                          if d.contact[k].geom[1] in set(idx.roller_geoms[i]))[1]
            assert xs
            assert deepest - p.l[i] == pytest.approx(float(g.contact_dx(beta, p.alpha[i])), abs=2e-5)
            assert abs(deepest - p.l[i]) > 1e-3  # it really moves (mm), unlike the analytic model


# ------------------------------------------------------------------ roll: what the analytic model lacks
ONE_SIDED = dict(l=(0.03, 0.066, 0.095), alpha=tuple(np.radians((45, -45, 45))))


def test_centre_of_mass_outside_the_wheels_warns_at_build_time():
    from cmd_env.mujoco.builder import TippingWarning, com_axle_offset

    p = CMDParams.paper(**ONE_SIDED)
    # closed form: pendulum CoM at x = 0, wheels m_w at l_i
    assert com_axle_offset(p) == pytest.approx(p.m_w * sum(p.l) / (p.m_p + 3 * p.m_w), rel=1e-12)
    assert com_axle_offset(p) < min(p.l)
    with pytest.warns(TippingWarning, match="outside the wheels"):
        build(p, 8)
    import warnings

    with warnings.catch_warnings():
        warnings.simplefilter("error", TippingWarning)
        build(CMDParams.paper(), 8)  # symmetric: no warning
        build(CMDParams.paper(l=(-0.09, 0.02, 0.1), alpha=tuple(np.radians((30, -60, 45)))), 8)


def test_a_robot_with_every_wheel_on_one_side_tips_over_and_tipped_reports_it():
    """Held upright in pitch, zero wheel torques: the one-sided design falls about the roll
    axis towards -b_x (the +b_x end of the axle rises: roll > 0) until the chassis rests on the
    floor; the paper's symmetric robot stays level under the same hold."""
    from cmd_env.mujoco.builder import TippingWarning

    with pytest.warns(TippingWarning):
        tip = MujocoCMD(CMDParams.paper(**ONE_SIDED), n_rollers=12)
    level = MujocoCMD(CMDParams.paper(), n_rollers=12)
    for sim in (tip, level):
        assert abs(sim.roll()) < 1e-2 and not sim.tipped()
        for _ in range(250):  # 0.5 s
            hold_upright(sim)
            sim.step(np.zeros(sim.n_w))
    assert tip.roll() > 0.2 and tip.tipped() and tip.tipped(threshold=0.2)
    assert not tip.tipped(threshold=1.0)
    assert tip.diagnostics()["roll"] == tip.roll()
    # the analytic state cannot show it: pitch still ~ 0 (held)
    assert abs(tip.get_state()[0][3]) < 0.05
    assert abs(level.roll()) < 1e-6 and not level.tipped()
