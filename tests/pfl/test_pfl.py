"""Known-answer tests of the partial feedback linearisation (paper section IV)."""

import math

import numpy as np
import pytest

from cmd_env.errors import InfeasibleError, StateShapeError
from cmd_env.model import CMDParams, drift_and_input, rk4_step_u
from cmd_env.pfl import (
    SingularityError,
    closed_loop_rhs,
    f_vy,
    g_tilde6,
    input_transform,
    inverse_state_transform,
    pfl_terms,
    pfl_u,
    scalar_pfl,
    singular_pitch,
    state_transform,
    w_to_tau,
)

PAR = CMDParams.paper()


def _random_states(rng, n, th=1.2):
    p = np.column_stack([rng.normal(size=(n, 3)), rng.uniform(-th, th, n)])
    v = rng.normal(size=(n, 4)) * np.array([1.0, 1.0, 3.0, 1.0])
    return p, v


@pytest.fixture(params=["paper", "prototype", "asym"])
def params(request):
    if request.param == "asym":
        # an asymmetric 5-wheel layout: g~_61, g~_62 do not vanish
        return CMDParams.paper(l=(-0.11, -0.05, 0.0, 0.06, 0.12), alpha=(0.7, -0.8, 0.6, -0.75, 0.9))
    return CMDParams.preset(request.param)


def test_complex_step_through_pfl_is_exact(params):
    """Complex inputs flow through the PFL: imag(f_vy(theta + ih))/h equals a central
    difference (and is exact to rounding, see the steady-state tests)."""
    rng = np.random.default_rng(1)
    p, v = _random_states(rng, 10)
    w = rng.normal(size=(10, 3))
    pc = p.astype(complex)
    pc[:, 3] += 1e-30j
    d_cs = f_vy(pc, v, w, params).imag / 1e-30
    h = 1e-6
    pp, pm = p.copy(), p.copy()
    pp[:, 3] += h
    pm[:, 3] -= h
    d_fd = (f_vy(pp, v, w, params) - f_vy(pm, v, w, params)) / (2 * h)
    np.testing.assert_allclose(d_cs, d_fd, rtol=1e-6, atol=1e-7)


def test_feedback_linearises_exactly(params):
    """v_dot = f + G u(w): rows (v_x, phi_dot, theta_p_dot) equal w; row v_y equals f_vy."""
    rng = np.random.default_rng(2)
    p, v = _random_states(rng, 50)
    w = rng.normal(size=(50, 3)) * 5
    u = pfl_u(p, v, w, params)
    f, G = drift_and_input(p, v, params)
    vdot = f + np.einsum("nij,nj->ni", G, u)
    np.testing.assert_allclose(vdot[:, [0, 2, 3]], w, rtol=0, atol=1e-11)
    np.testing.assert_allclose(vdot[:, 1], f_vy(p, v, w, params), rtol=0, atol=1e-11)


def test_input_transform_rows_and_g6(params):
    rng = np.random.default_rng(3)
    p, v = _random_states(rng, 10)
    t = pfl_terms(p, v, params)
    _, G = drift_and_input(p, v, params)
    np.testing.assert_array_equal(input_transform(p, v, params), G[:, [0, 2, 3], :])
    # eq (53): g6 P = G[v_y row]
    np.testing.assert_allclose(np.einsum("nk,nkj->nj", t.g6, t.P), G[:, 1, :], atol=1e-12)
    # g~_6 depends on theta_p only (so T^-1 is explicit)
    g_other_v = g_tilde6(p, v * 3.0 + 1.0, params)
    np.testing.assert_allclose(g_other_v, t.g6, rtol=1e-10, atol=1e-13)


def test_symmetric_layout_decouples_vx_and_yaw():
    """Paper after eq (53): g~_61 = g~_62 = 0 for the Table I parameters."""
    th = np.linspace(-1.5, 1.5, 31)
    p = np.zeros((31, 4))
    p[:, 3] = th
    g6 = g_tilde6(p, np.zeros(4), PAR)
    np.testing.assert_allclose(g6[:, :2], 0.0, atol=1e-15)
    assert np.all(np.abs(g6[:, 2]) > 0.1)


def test_scalar_path_matches_batched(params):
    rng = np.random.default_rng(4)
    p, v = _random_states(rng, 30)
    w = rng.normal(size=(30, 3)) * 3
    sp = scalar_pfl(params)
    a_b = f_vy(p, v, w, params)
    u_b = pfl_u(p, v, w, params)
    for j in range(30):
        args = (float(p[j, 3]), *map(float, v[j]))
        u_s, a_s = sp.u(*args, *map(float, w[j]))
        assert a_s == pytest.approx(a_b[j], rel=1e-11, abs=1e-11)
        assert sp.f_vy(*args, *map(float, w[j])) == pytest.approx(a_b[j], rel=1e-11, abs=1e-11)
        np.testing.assert_allclose(u_s, u_b[j], rtol=1e-11, atol=1e-11)


def test_tau_chain_reproduces_u(params):
    rng = np.random.default_rng(5)
    p, v = _random_states(rng, 10)
    w = rng.normal(size=(10, 3))
    u = pfl_u(p, v, w, params)
    tau = w_to_tau(p, v, w, params)
    np.testing.assert_allclose(tau @ params.Lambda.T, u, rtol=1e-12, atol=1e-12)
    # minimum norm: tau orthogonal to the null space of Lambda
    ns = np.linalg.svd(params.Lambda)[2][3:]
    np.testing.assert_allclose(tau @ ns.T, 0.0, atol=1e-12)


def test_state_transform_roundtrip(params):
    rng = np.random.default_rng(6)
    p, v = _random_states(rng, 40)
    x = np.concatenate([p, v], axis=1)
    z = state_transform(x, params)
    np.testing.assert_array_equal(np.delete(z, 5, axis=1), np.delete(x, 5, axis=1))
    np.testing.assert_allclose(inverse_state_transform(z, params), x, rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(state_transform(inverse_state_transform(x, params), params), x,
                               rtol=1e-12, atol=1e-12)


def test_z6_dynamics_independent_of_w(params):
    """Eq (57): dz_6/dt = grad z_6 . x_dot(x, w) does not depend on w (internal dynamics)."""
    rng = np.random.default_rng(7)
    p, v = _random_states(rng, 5)
    for j in range(5):
        x = np.concatenate([p[j], v[j]])
        grad = np.empty(8)
        for k in range(8):
            xc = x.astype(complex)
            xc[k] += 1e-30j
            grad[k] = state_transform(xc, params)[5].imag / 1e-30
        rates = [grad @ closed_loop_rhs(x, w, params) for w in (np.zeros(3), rng.normal(size=3) * 10)]
        assert rates[1] == pytest.approx(rates[0], rel=1e-10, abs=1e-10)


def _triangle(t, T, shift=0.0):
    """Integral from 0 to t of the unit square wave s(tau + shift) (s = +1 on [0, T/2))."""

    def G(tau):
        m = np.mod(tau, T)
        return T / 2 - np.abs(m - T / 2)

    return G(t + shift) - G(shift)


def _square(t, T, shift=0.0):
    return np.where(np.mod(t + shift, T) < T / 2, 1.0, -1.0)


def test_closed_loop_follows_w_constant():
    """Constant w: v_x, phi_dot, theta_p_dot are exact ramps (RK4 on the closed loop)."""
    w = np.array([0.7, -1.3, 0.2])
    x = np.zeros(8)
    dt, n = 1e-3, 1500
    for _ in range(n):
        k1 = closed_loop_rhs(x, w, PAR)
        k2 = closed_loop_rhs(x + dt / 2 * k1, w, PAR)
        k3 = closed_loop_rhs(x + dt / 2 * k2, w, PAR)
        k4 = closed_loop_rhs(x + dt * k3, w, PAR)
        x = x + dt / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
    t = n * dt
    np.testing.assert_allclose(x[[4, 6, 7]], w * t, rtol=0, atol=1e-8)
    np.testing.assert_allclose(x[3], 0.5 * w[2] * t * t, rtol=0, atol=1e-8)


def test_closed_loop_square_wave_fig3():
    """Fig 3: a 0.25 Hz unit square wave on each w gives triangle waves in v_x, phi_dot and
    theta_p_dot (to 1e-8), while v_y grows. The theta_p channel is phase-shifted by T/4 so
    that the pitch stays within +-0.5 rad, away from the singularity of P at ~2.15 rad."""
    T = 4.0
    dt = 2e-3  # T/2 and T/4 are multiples of dt: switching is exact
    n = int(round(2 * T / dt))
    x = np.zeros(8)
    shifts = np.array([0.0, 0.0, T / 4])
    for i in range(n):
        t = i * dt
        w = _square(np.full(3, t + dt / 2), T, shifts)  # constant over the step
        k1 = closed_loop_rhs(x, w, PAR)
        k2 = closed_loop_rhs(x + dt / 2 * k1, w, PAR)
        k3 = closed_loop_rhs(x + dt / 2 * k2, w, PAR)
        k4 = closed_loop_rhs(x + dt * k3, w, PAR)
        x = x + dt / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
        if i % 250 == 249:
            tt = (i + 1) * dt
            expect = _triangle(np.full(3, tt), T, shifts)
            np.testing.assert_allclose(x[[4, 6, 7]], expect, rtol=0, atol=1e-8)
    assert abs(x[3]) < 1e-8  # the pitch returns to 0 after whole periods
    assert abs(x[5]) > 1.0  # v_y (internal dynamics) is not held


def test_zoh_error_is_first_order():
    """With u held over a control period (rk4_step_u) the linearisation is approximate and the
    error in v_x after 1 s shrinks ~linearly with the period."""
    w = np.array([1.0, 2.0, 0.5])
    errs = []
    for dt in (2e-3, 1e-3, 5e-4):
        p, v = np.zeros(4), np.zeros(4)
        for _ in range(int(round(1.0 / dt))):
            u = pfl_u(p, v, w, PAR)
            p, v = rk4_step_u(p, v, u, PAR, dt)
        errs.append(np.max(np.abs(v[[0, 2, 3]] - w * 1.0)))
    assert errs[2] < errs[1] < errs[0] < 3e-2
    assert 1.6 < errs[0] / errs[1] < 2.5 and 1.6 < errs[1] / errs[2] < 2.5


def test_singular_pitch_and_invertibility():
    th_s = singular_pitch(PAR)
    # eq (78)'s i by the closed form: P is singular where cos(theta) + i = 0
    n, mp, h, r = PAR.n_w, PAR.m_p, PAR.h, PAR.r_w
    i_coef = (r * (mp + n * PAR.m_w) + n * PAR.I_wx / r) / (mp * h)
    assert th_s == pytest.approx(math.acos(-i_coef), abs=1e-10)
    assert 2.1 < th_s < 2.2  # not the paper's "~2.4 rad"
    t0 = pfl_terms(np.zeros(4), np.zeros(4), PAR)
    assert abs(t0.det) > 1.0
    with pytest.raises(SingularityError) as ei:
        pfl_u(np.array([0, 0, 0, th_s]), np.zeros(4), np.zeros(3), PAR)
    assert isinstance(ei.value, InfeasibleError) and isinstance(ei.value, ValueError)
    assert "theta_p" in str(ei.value)
    with pytest.raises(SingularityError):
        scalar_pfl(PAR).u(-th_s, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
    # det P changes sign across the singular pitch
    d = [np.linalg.det(input_transform(np.array([0, 0, 0, th_s + s]), np.zeros(4), PAR)) for s in (-1e-3, 1e-3)]
    assert d[0] * d[1] < 0


def test_bad_shapes():
    with pytest.raises(StateShapeError):
        pfl_u(np.zeros(3), np.zeros(4), np.zeros(3), PAR)
    with pytest.raises(StateShapeError):
        pfl_u(np.zeros(4), np.zeros(4), np.zeros(2), PAR)
    with pytest.raises(StateShapeError):
        state_transform(np.zeros(7), PAR)
