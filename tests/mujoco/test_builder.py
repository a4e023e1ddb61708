"""Builder: every preset builds, masses/inertias match the parameters, typed errors."""

import math

import mujoco
import numpy as np
import pytest

from cmd_env.errors import ParameterError
from cmd_env.model.params import CMDParams
from cmd_env.mujoco import MujocoCMD, MujocoOptions, build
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
    assert m.nv == 6 + p.n_w * (1 + n_rollers)
    assert m.nu == p.n_w
    np.testing.assert_allclose(m.body_subtreemass[b.index.pendulum_body], p.m_p + p.n_w * p.m_w, rtol=1e-12)
    pend = b.index.pendulum_body
    np.testing.assert_allclose(m.body_mass[pend], p.m_p)
    np.testing.assert_allclose(m.body_ipos[pend], [0, 0, p.h], atol=1e-12)
    np.testing.assert_allclose(np.sort(m.body_inertia[pend]), np.sort(p.I_p), rtol=1e-12)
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


@pytest.mark.parametrize("n_w, alpha_deg", [(3, (30, -60, 45)), (5, (45, -45, 60, -30, 45))])
def test_other_wheel_counts_and_angles_build_and_stand(n_w, alpha_deg):
    p = CMDParams.paper(l=tuple(np.linspace(-0.1, 0.1, n_w)), alpha=tuple(np.radians(alpha_deg)))
    sim = MujocoCMD(p, n_rollers=10)
    for _ in range(300):
        sim.step(np.zeros(n_w))
    p_, v_ = sim.get_state()
    assert np.all(np.isfinite(p_)) and abs(sim.sensors.base_height() - p.r_w) < 1e-3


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
])
def test_builder_options_raise_parameter_error_naming_the_field(kwargs, field):
    with pytest.raises(ParameterError) as e:
        MujocoCMD(CMDParams.paper(), **kwargs)
    assert e.value.field == field
    assert field in str(e.value)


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
