"""Known-answer tests of the reduced dynamics (eq 26): structure, conservation, closed forms."""

from __future__ import annotations

import math
import subprocess
import sys

import numpy as np
import pytest

from cmd_env.errors import ParameterError, StateShapeError
from cmd_env.model import (
    CMDParams,
    coriolis_matrix,
    drift_and_input,
    energy,
    friction_matrix,
    gravity,
    linearize,
    mass_matrix,
    rhs,
    rhs_u,
    rk4_step,
    rk4_step_u,
)

PRESETS = [CMDParams.paper(), CMDParams.prototype()]


def _random_design(rng, n):
    """A random valid n-wheel CMD (not symmetric: sum cot(alpha) != 0, sum l cot != 0)."""
    while True:
        alpha = rng.uniform(0.3, 1.2, n) * rng.choice([-1, 1], n)
        lv = np.sort(rng.uniform(-0.2, 0.2, n))
        try:
            return CMDParams.paper(alpha=tuple(alpha), l=tuple(lv), name=f"random{n}")
        except ParameterError:
            continue


DESIGNS = PRESETS + [_random_design(np.random.default_rng(s), n) for s, n in ((1, 3), (2, 5), (3, 6))]


def _random_states(rng, n, th_max=1.5):
    p = np.column_stack(
        [rng.normal(size=n), rng.normal(size=n), rng.uniform(-np.pi, np.pi, n), rng.uniform(-th_max, th_max, n)]
    )
    v = rng.normal(size=(n, 4)) * [1.0, 1.0, 3.0, 2.0]
    return p, v


# ----------------------------------------------------------------------------- generation
def test_generated_module_is_current():
    """The checked-in generated kernels are exactly what the derivation produces now."""
    out = subprocess.run(
        [sys.executable, "scripts/generate_model.py", "--check"], capture_output=True, text=True
    )
    assert out.returncode == 0, out.stderr


def test_import_does_not_run_sympy():
    code = "import sys, cmd_env, cmd_env.model; assert 'sympy' not in sys.modules, 'sympy imported'"
    subprocess.run([sys.executable, "-c", code], check=True)


# ----------------------------------------------------------------------------- structure
@pytest.mark.parametrize("params", DESIGNS, ids=lambda p: p.name)
def test_mass_matrix_symmetric_positive_definite(params):
    th = np.linspace(-1.5, 1.5, 61)
    p = np.zeros((th.size, 4))
    p[:, 3] = th
    M = mass_matrix(p, params)
    np.testing.assert_allclose(M, np.swapaxes(M, -1, -2), atol=1e-15)
    assert np.linalg.eigvalsh(M).min() > 0


def test_mass_matrix_closed_form_entries():
    """Hand-derived totals (a second route): wheel inertias enter through Lambda^T Lambda."""
    P = CMDParams.paper()
    n, th = P.n_w, 0.3
    M = mass_matrix(np.array([0, 0, 0, th]), P)
    cot = 1 / np.tan(P.alpha_arr)
    lv = P.l_arr
    Ipx, Ipy, Ipz = P.I_p
    mh = P.m_p * P.h
    expect = np.zeros((4, 4))
    expect[0, 0] = P.m_p + n * P.m_w + P.I_wx * np.sum(cot**2) / P.r_w**2
    expect[1, 1] = P.m_p + n * P.m_w + n * P.I_wx / P.r_w**2
    expect[0, 1] = expect[1, 0] = P.I_wx * np.sum(cot) / P.r_w**2
    expect[0, 2] = expect[2, 0] = mh * math.sin(th) + P.I_wx * np.sum(lv * cot) / P.r_w**2
    expect[1, 2] = expect[2, 1] = (P.m_w + P.I_wx / P.r_w**2) * np.sum(lv)
    expect[1, 3] = expect[3, 1] = -mh * math.cos(th)
    expect[2, 2] = (
        (P.m_p * P.h**2 + Ipy) * math.sin(th) ** 2
        + Ipz * math.cos(th) ** 2
        + n * P.I_wyz
        + (P.m_w + P.I_wx / P.r_w**2) * np.sum(lv**2)
    )
    expect[3, 3] = Ipx + P.m_p * P.h**2
    np.testing.assert_allclose(M, expect, rtol=1e-13, atol=1e-16)


@pytest.mark.parametrize("params", DESIGNS, ids=lambda p: p.name)
def test_mdot_minus_2c_is_skew(params):
    rng = np.random.default_rng(0)
    p, v = _random_states(rng, 20)
    eps = 1e-6
    dp = np.zeros_like(p)
    dp[:, 3] = eps
    dMdth = (mass_matrix(p + dp, params) - mass_matrix(p - dp, params)) / (2 * eps)
    Mdot = dMdth * v[:, 3, None, None]
    S = Mdot - 2 * coriolis_matrix(p, v, params)
    scale = np.abs(Mdot).max() + 1e-12
    np.testing.assert_allclose(S + np.swapaxes(S, -1, -2), 0, atol=1e-7 * scale)


@pytest.mark.parametrize("params", DESIGNS, ids=lambda p: p.name)
def test_rhs_solves_eq26(params):
    """v_dot from rhs satisfies M v_dot + C v + G = F v + B tau (the generated sparse solve)."""
    rng = np.random.default_rng(1)
    p, v = _random_states(rng, 50)
    tau = rng.normal(size=(50, params.n_w)) * 0.3
    _, vd = rhs(p, v, tau, params)
    lhs = (
        np.einsum("nij,nj->ni", mass_matrix(p, params), vd)
        + np.einsum("nij,nj->ni", coriolis_matrix(p, v, params), v)
        + gravity(p, params)
    )
    rhs_ = v @ friction_matrix(params).T + tau @ params.B.T
    np.testing.assert_allclose(lhs, rhs_, atol=1e-11)


def test_single_state_fast_path_equals_batch():
    P = CMDParams.prototype()
    rng = np.random.default_rng(2)
    p, v = _random_states(rng, 8)
    tau = rng.normal(size=(8, 4)) * 0.1
    pb, vb = rk4_step(p, v, tau, P, 0.002, substeps=3)
    for i in range(8):
        ps, vs = rk4_step(p[i], v[i], tau[i], P, 0.002, substeps=3)
        np.testing.assert_allclose(ps, pb[i], rtol=1e-14, atol=1e-15)
        np.testing.assert_allclose(vs, vb[i], rtol=1e-14, atol=1e-15)


def test_drift_and_input_is_affine_form():
    P = CMDParams.paper()
    rng = np.random.default_rng(3)
    p, v = _random_states(rng, 10)
    u = rng.normal(size=(10, 3))
    f, G = drift_and_input(p, v, P)
    _, vd = rhs_u(p, v, u, P)
    np.testing.assert_allclose(vd, f + np.einsum("nij,nj->ni", G, u), atol=1e-12)
    # G = M^-1 B_hat
    np.testing.assert_allclose(np.linalg.solve(mass_matrix(p, P), np.broadcast_to(P.B_hat, (10, 4, 3))), G, atol=1e-12)



def test_drift_and_input_per_state_parameters_and_both_paths():
    # a CMDParamsBatch gives each state its own parameters (rows of the compiled path); the
    # numpy evaluation of the same generated vdot (complex inputs take it) agrees to rounding
    from cmd_env.model import CMDParamsBatch

    rng = np.random.default_rng(5)
    p, v = _random_states(rng, 4)
    sets = [CMDParams.paper(m_p=m, h=h) for m, h in ((1.0, 0.05), (1.6, 0.07), (2.2, 0.09), (1.3, 0.11))]
    f, G = drift_and_input(p, v, CMDParamsBatch(sets))
    for i, prm in enumerate(sets):
        fi, Gi = drift_and_input(p[i], v[i], prm)
        assert np.array_equal(f[i], fi) and np.array_equal(G[i], Gi)
        fc, Gc = drift_and_input(p[i] + 0j, v[i] + 0j, prm)  # the numpy path
        np.testing.assert_allclose(fc.real, fi, rtol=1e-13, atol=1e-14)
        np.testing.assert_allclose(Gc.real, Gi, rtol=1e-13, atol=1e-14)
    with pytest.raises(StateShapeError):
        drift_and_input(p[:3], v[:3], CMDParamsBatch(sets))


# ----------------------------------------------------------------------------- conventions
def test_sign_convention_positive_lean_needs_negative_vy_acceleration():
    """theta_p > 0 leans towards -b_y: holding the lean (theta_p_ddot = 0) needs v_y_dot < 0,
    the sign of eq (78)'s -g sin(theta_p) / (cos(theta_p) + i) term; with free wheels
    (tau = 0) the pendulum falls further and the base recoils towards +b_y."""
    P = CMDParams.paper()
    p = np.array([0, 0, 0, 0.1])
    _, vd = rhs(p, np.zeros(4), np.zeros(4), P)
    assert vd[3] > 0 and vd[1] > 0
    assert abs(vd[0]) < 1e-15 and abs(vd[2]) < 1e-15
    f, G = drift_and_input(p, np.zeros(4), P)
    u2 = -f[3] / G[3, 1]
    vyd = f[1] + G[1, 1] * u2
    i = (P.r_w * (P.m_p + P.n_w * P.m_w) + P.n_w * P.I_wx / P.r_w) / (P.m_p * P.h)
    assert vyd == pytest.approx(-P.g * math.sin(0.1) / (math.cos(0.1) + i), rel=1e-12)


def test_free_wheels_conserve_lateral_generalised_momentum():
    """tau = 0, no friction, phi_dot = 0: the v_y-row momentum M_y v_y - m_p h cos(th) th_dot
    is a conserved quantity (the v_y row has no potential and no input)."""
    P = CMDParams.paper().frictionless()
    p, v = np.array([0, 0, 0, 0.2]), np.array([0.0, 0.3, 0.0, -0.5])

    def mom(p, v):
        return float((mass_matrix(p, P)[1] @ v))

    m0 = mom(p, v)
    for _ in range(1000):
        p, v = rk4_step(p, v, np.zeros(4), P, 1e-3)
    assert abs(p[3] - 0.2) > 0.1
    assert mom(p, v) == pytest.approx(m0, abs=1e-10)


def test_equal_wheel_torques_drive_along_minus_b_y_and_tilt_pendulum_back():
    """tau_i > 0 on all wheels spins them positively (theta_i_dot < 0 means +b_y): so the body
    is pushed towards -b_y and the reaction -sum(tau) pitches the pendulum negatively."""
    P = CMDParams.paper()
    _, vd = rhs(np.zeros(4), np.zeros(4), np.full(4, 0.1), P)
    u = P.Lambda @ np.full(4, 0.1)
    assert u[1] == pytest.approx(-0.4 / P.r_w)
    assert vd[1] < 0


# ----------------------------------------------------------------------------- conservation
def _motion_state():
    return np.array([0.1, -0.2, 0.3, 0.4]), np.array([0.5, -0.3, 1.5, -1.0])


@pytest.mark.parametrize("params", DESIGNS, ids=lambda p: p.name)
def test_energy_conserved_without_friction_and_torque(params):
    P = params.frictionless()
    p, v = _motion_state()
    E0 = float(energy(p, v, P))
    dt, n = 1e-3, 5000
    Es, th = [], []
    for _ in range(n):
        p, v = rk4_step(p, v, np.zeros(P.n_w), P, dt)
        Es.append(float(energy(p, v, P)))
        th.append(p[3])
    drift = np.max(np.abs(np.array(Es) - E0)) / abs(E0)
    assert drift <= 1e-6, drift
    assert np.ptp(th) > 1.0  # the pendulum really moved (it falls and swings through)


def test_rk4_fourth_order_convergence():
    P = CMDParams.paper().frictionless()
    # a swinging pendulum (hanging, 0.34 rad from the bottom) while the robot yaws
    p0, v0 = np.array([0.0, 0.0, 0.0, 2.8]), np.array([0.0, 0.0, 0.5, 0.2])
    T = 1.0

    def run(dt):
        p, v = p0, v0
        for _ in range(int(round(T / dt))):
            p, v = rk4_step(p, v, np.zeros(4), P, dt)
        return np.concatenate([p, v])

    ref = run(6.25e-5)
    errs = [np.linalg.norm(run(dt) - ref) for dt in (0.008, 0.004, 0.002, 0.001)]
    ratios = [errs[i] / errs[i + 1] for i in range(3)]
    orders = [math.log2(r) for r in ratios]
    assert all(3.7 < o < 4.3 for o in orders), orders


@pytest.mark.parametrize("friction", ["rayleigh", "author", "eq23"])
def test_power_balance(friction):
    """dE/dt = v . (F v + B tau): the generalised forces are the only power sources."""
    P = CMDParams.prototype(friction=friction)
    rng = np.random.default_rng(4)
    p, v = _random_states(rng, 30, th_max=1.0)
    tau = rng.normal(size=(30, 4)) * 0.2
    eps = 1e-6
    pd, vd = rhs(p, v, tau, P)
    dE = (energy(p + eps * pd, v + eps * vd, P) - energy(p - eps * pd, v - eps * vd, P)) / (2 * eps)
    power = np.einsum("ni,ni->n", v, v @ friction_matrix(P).T + tau @ P.B.T)
    np.testing.assert_allclose(dE, power, rtol=1e-6, atol=1e-8)


def test_rayleigh_friction_is_dissipative_and_energy_never_increases():
    P = CMDParams.prototype()
    F = friction_matrix(P)
    np.testing.assert_allclose(F, F.T, atol=1e-15)
    assert np.linalg.eigvalsh(F).max() <= 1e-15
    p, v = _motion_state()
    E = [float(energy(p, v, P))]
    for _ in range(3000):
        p, v = rk4_step(p, v, np.zeros(4), P, 1e-3)
        E.append(float(energy(p, v, P)))
    assert np.all(np.diff(E) <= 1e-12), np.diff(E).max()
    assert E[-1] < E[0]


def test_eq23_friction_is_not_symmetric():
    """The printed eqs (22)-(23) produce a non-symmetric F (the reaction counted twice)."""
    F = friction_matrix(CMDParams.paper(friction="eq23"))
    assert abs(F[2, 0] - F[0, 2]) > 1e-3


def test_vx_damping_closed_forms():
    """v_x viscous damping -F[0,0] of each friction model against its closed form."""
    P = CMDParams.prototype()
    n, rr, rw = P.n_w, P.r_r, P.r_w
    s2 = np.sin(P.alpha_arr) ** 2
    cot2 = 1 / np.tan(P.alpha_arr) ** 2
    wheel = np.sum(cot2) * (P.k_rw + P.k_vw) / rw**2
    roller = np.sum(P.k_vr / (rr**2 * s2))
    reaction = np.sum(P.k_vr * cot2 / (rr * rw))
    axial = n * P.k_vr / (rr * (rw - rr))
    assert -friction_matrix(P)[0, 0] == pytest.approx(wheel + roller, rel=1e-12)
    assert -friction_matrix(P.replace(friction="eq23"))[0, 0] == pytest.approx(
        wheel + roller + reaction + axial, rel=1e-12
    )
    assert -friction_matrix(P.replace(friction="author"))[0, 0] == pytest.approx(
        wheel + reaction + axial, rel=1e-12
    )
    # the author's trajectories imply about 6.5 N s/m (issue text); the author's model gives it
    assert -friction_matrix(P.replace(friction="author"))[0, 0] == pytest.approx(6.49, abs=0.01)


# ----------------------------------------------------------------------------- linearisation
def test_linearization_unstable_pole_closed_form():
    """Frictionless (v_y, theta_p) subsystem: lambda^2 = m g h M_y / (M_y J - (m h)^2)."""
    P = CMDParams.paper().frictionless()
    A, B = linearize(P)
    My = P.m_p + P.n_w * P.m_w + P.n_w * P.I_wx / P.r_w**2
    J = P.I_p[0] + P.m_p * P.h**2
    mh = P.m_p * P.h
    lam = math.sqrt(mh * P.g * My / (My * J - mh**2))
    eig = np.linalg.eigvals(A)
    assert np.max(eig.real) == pytest.approx(lam, rel=1e-10)
    assert np.min(eig.real) == pytest.approx(-lam, rel=1e-10)
    assert A.shape == (8, 8) and B.shape == (8, 3)
    np.testing.assert_allclose(A[:4, 4:], np.eye(4))


def test_linearization_has_vx_phidot_coupling_from_sum_l_cot():
    """Eq (32) has no v_x--phi_dot coupling; it exists whenever sum(l_i cot(alpha_i)) != 0."""
    P = CMDParams.paper()
    A, _ = linearize(P)
    slc = float(np.sum(P.l_arr / np.tan(P.alpha_arr)))
    assert abs(slc) > 0.05
    assert abs(A[6, 4]) > 1e-3 and abs(A[4, 6]) > 1e-4
    # a mirror-symmetric layout (sum l cot = 0) removes it
    Ps = P.replace(alpha=(np.pi / 4, -np.pi / 4, -np.pi / 4, np.pi / 4))
    As, _ = linearize(Ps)
    assert abs(float(np.sum(Ps.l_arr / np.tan(Ps.alpha_arr)))) < 1e-15
    assert abs(As[6, 4]) < 1e-12 and abs(As[4, 6]) < 1e-12


# ----------------------------------------------------------------------------- bad input
def test_wrong_shapes_raise_typed_errors():
    P = CMDParams.paper()
    with pytest.raises(StateShapeError, match="p must have shape"):
        rhs(np.zeros(3), np.zeros(4), np.zeros(4), P)
    with pytest.raises(StateShapeError, match="v must have shape"):
        rhs(np.zeros(4), np.zeros(5), np.zeros(4), P)
    with pytest.raises(StateShapeError, match="tau must have shape"):
        rhs(np.zeros(4), np.zeros(4), np.zeros(3), P)
    with pytest.raises(StateShapeError, match="u must have shape"):
        rk4_step_u(np.zeros(4), np.zeros(4), np.zeros(4), P, 1e-3)
    with pytest.raises(ParameterError, match="dt"):
        rk4_step(np.zeros(4), np.zeros(4), np.zeros(4), P, -1e-3)
    with pytest.raises(ParameterError, match="substeps"):
        rk4_step(np.zeros(4), np.zeros(4), np.zeros(4), P, 1e-3, substeps=0)
    with pytest.raises(ValueError):  # StateShapeError is a ValueError
        rhs(np.zeros((2, 3)), np.zeros((2, 4)), np.zeros((2, 4)), P)


def _generic_rk4(p, v, u, params, h, n):
    """A second implementation: the generic RK4 (``rk4_integrate``) of the numpy
    ``state_derivative`` (the generated code evaluated by numpy)."""
    from cmd_env.model import rk4_integrate, state_derivative

    _, X = rk4_integrate(lambda t, x: state_derivative(x, u, params), np.hstack([p, v]), h, n)
    return X[-1]


def test_compiled_rk4_equals_the_generic_rk4_of_the_numpy_model():
    """The model's one RK4 (``_fast``, single and batched) against ``rk4_integrate`` of the
    numpy ``state_derivative``."""
    from cmd_env.model import _fast

    P = CMDParams.prototype()
    rng = np.random.default_rng(5)
    p, v = _random_states(rng, 16)
    u = rng.normal(size=(16, 3))
    k, h = P.lumped, 1e-3
    X = np.hstack([p, v])
    fast = _fast.rk4_batch(X, u, k, h, 3)
    np.testing.assert_allclose(fast, _generic_rk4(p, v, u, P, h, 3), rtol=1e-12, atol=1e-13)
    for i in range(3):
        ps, vs = rk4_step_u(p[i], v[i], u[i], P, 3 * h, substeps=3)
        np.testing.assert_allclose(fast[i], np.concatenate([ps, vs]), rtol=1e-12, atol=1e-13)


def test_param_batch_equals_per_state_calls():
    """One parameter set per state (domain randomisation): compiled and numpy batch paths
    equal per-state calls with each set."""
    from cmd_env.model import CMDParamsBatch

    rng = np.random.default_rng(6)
    sets = [CMDParams.paper(m_p=2.64 * (1 + 0.2 * rng.uniform(-1, 1)), k_vr=1e-4 * rng.uniform(0.5, 2)) for _ in range(6)]
    batch = CMDParamsBatch(sets)
    p, v = _random_states(rng, 6)
    tau = rng.normal(size=(6, 4)) * 0.2
    pb, vb = rk4_step(p, v, tau, batch, 2e-3, substeps=2)
    _, vdb = rhs(p, v, tau, batch)
    for i, P in enumerate(sets):
        ps, vs = rk4_step(p[i], v[i], tau[i], P, 2e-3, substeps=2)
        np.testing.assert_allclose(np.concatenate([pb[i], vb[i]]), np.concatenate([ps, vs]), rtol=1e-12, atol=1e-14)
        np.testing.assert_allclose(vdb[i], rhs(p[i], v[i], tau[i], P)[1], rtol=1e-12, atol=1e-14)
    u = np.einsum("nij,nj->ni", batch.Lambda, tau)
    for i, P in enumerate(sets):
        np.testing.assert_allclose(_generic_rk4(p[i], v[i], u[i], P, 1e-3, 2), np.hstack([pb[i], vb[i]]), rtol=1e-12,
                                   atol=1e-14)
    with pytest.raises(StateShapeError, match="CMDParamsBatch of 6"):
        rk4_step(p[:3], v[:3], tau[:3], batch, 1e-3)
    with pytest.raises(ParameterError, match="n_w"):
        CMDParamsBatch([CMDParams.paper(), _random_design(np.random.default_rng(1), 3)])


def test_bias_kernel_equals_matrix_form():
    """The generated ``bias`` kernel (used by the scalar PFL) is C v + G - F v."""
    from cmd_env.model import _generated as gen

    P = CMDParams.prototype()
    rng = np.random.default_rng(7)
    p, v = _random_states(rng, 10)
    expect = np.einsum("nij,nj->ni", coriolis_matrix(p, v, P), v) + gravity(p, P) - v @ friction_matrix(P).T
    for i in range(10):
        b = gen.SCALAR["bias"](p[i, 3], *v[i], P.lumped)
        np.testing.assert_allclose(b, expect[i], rtol=1e-12, atol=1e-13)
