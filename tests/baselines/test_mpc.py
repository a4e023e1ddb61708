"""The CasADi instantiation of the generated model equals ``cmd_env.model.rhs`` / ``rk4_step``."""

import numpy as np
import pytest

ca = pytest.importorskip("casadi", reason="casadi is a dependency of cmd-bench (pip install casadi)")

from cmd_env.errors import ParameterError  # noqa: E402
from cmd_env.model import CMDParams, rhs, rk4_step  # noqa: E402
from cmd_env.model.casadi_model import rhs_function, rk4_function  # noqa: E402


def _random_design(rng, n):
    """A random valid, asymmetric n-wheel CMD."""
    while True:
        alpha = rng.uniform(0.3, 1.2, n) * rng.choice([-1, 1], n)
        lv = np.sort(rng.uniform(-0.2, 0.2, n))
        try:
            return CMDParams.paper(alpha=tuple(alpha), l=tuple(lv), name=f"random{n}")
        except ParameterError:
            continue


DESIGNS = [CMDParams.paper(), CMDParams.prototype(), CMDParams.paper(friction="eq23"),
           _random_design(np.random.default_rng(1), 3), _random_design(np.random.default_rng(2), 5)]


@pytest.mark.parametrize("params", DESIGNS, ids=lambda p: f"{p.name}-{p.friction}-{p.n_w}w")
@pytest.mark.parametrize("sym", ["SX", "MX"])
def test_casadi_rhs_equals_model_rhs(params, sym):
    rng = np.random.default_rng(7)
    f = rhs_function(params, sym)
    for _ in range(25):
        x = rng.normal(size=8) * np.array([3, 3, 4, 0.5, 2, 2, 5, 3])
        tau = rng.uniform(-2, 2, params.n_w)
        pd, vd = rhs(x[:4], x[4:], tau, params)
        got = np.asarray(f(x, tau)).ravel()
        np.testing.assert_allclose(got, np.concatenate([pd, vd]), rtol=1e-10, atol=1e-10)


@pytest.mark.parametrize("params", DESIGNS[:2], ids=lambda p: p.name)
def test_casadi_rk4_equals_model_rk4_step(params):
    rng = np.random.default_rng(3)
    F = rk4_function(rhs_function(params), 0.02, 4)
    for _ in range(10):
        x = rng.normal(size=8) * 0.5
        tau = rng.uniform(-1, 1, params.n_w)
        p, v = rk4_step(x[:4], x[4:], tau, params, 0.02, 4)
        np.testing.assert_allclose(np.asarray(F(x, tau)).ravel(), np.concatenate([p, v]), rtol=1e-10, atol=1e-10)


# ------------------------------------------------------------------------------- the MPC
import control  # noqa: E402

from baselines.lqr import reduced_linearisation  # noqa: E402
from baselines.mpc import (  # noqa: E402
    MPCConfig,
    MPCController,
    TaskWeights,
    _OCP,
    closed_loop,
    load_config,
    mpc_policy,
)
from cmd_env.errors import StateShapeError  # noqa: E402

PAPER = CMDParams.paper()
SHORT = load_config({"horizon": 10})  # tests of the mechanics: a short horizon builds and solves faster
KA_WEIGHTS = TaskWeights(q_theta=100, q_vx=10, q_vy=10, q_phidot=1, q_thetadot=1, r_tau=1.0)
KA_X0 = np.array([0.0, 0.0, 0.0, 0.03, 0.05, -0.1, 0.2, 0.1])


def _ka_config(N, terminal):
    """Linear model, bounds far away (inactive), tight solver tolerance."""
    return MPCConfig(dt=0.02, horizon=N, substeps=4, model="linear", terminal=terminal, theta_p=1.5,
                     v_x_dot=1e3, phi_ddot=1e3, tau=1e3, solver=dict(tol=1e-12, accept_tol=1e-12, max_iter=200),
                     weights={"body_velocity": KA_WEIGHTS})


@pytest.fixture(scope="module")
def dlqr_first_input():
    """Infinite-horizon discrete LQR of the exact ZOH sampling (python-control c2d + dlqr) of
    the reduced upright linearisation, input tau (B Lambda), same Q and R as the MPC."""
    Ar, Br = reduced_linearisation(PAPER)
    sysd = control.c2d(control.ss(Ar, Br @ PAPER.Lambda, np.eye(5), 0), 0.02, "zoh")
    K, _, _ = control.dlqr(sysd.A, sysd.B, np.diag([100.0, 10, 10, 1, 1]), np.eye(4))
    return -np.asarray(K) @ KA_X0[3:]


@pytest.mark.parametrize("N", [1, 5, 25])
def test_first_input_equals_lqr_with_dare_terminal_cost(N, dlqr_first_input):
    """With the DARE terminal cost the finite-horizon problem is the infinite-horizon one: the
    first input equals LQR's at every horizon, to the RK4-vs-ZOH discretisation error (~1e-8)."""
    c = MPCController(PAPER, "body_velocity", _ka_config(N, "dare"))
    tau = np.array(c.control(KA_X0))
    assert c.last["status"] == "Solve_Succeeded"
    ref = dlqr_first_input
    assert np.max(np.abs(tau - ref)) <= 1e-6 * np.max(np.abs(ref))


@pytest.mark.slow  # (an IPOPT closed loop / long horizons: tens of seconds on 2 cores)
def test_first_input_converges_to_lqr_as_the_horizon_grows(dlqr_first_input):
    """Without a terminal cost the first input approaches LQR's as N grows (measured: relative
    error 0.28 at N = 10, 0.038 at N = 40, 5e-6 at N = 160 -- the slow test)."""
    ref = dlqr_first_input
    errs = []
    for N in (10, 40):
        tau = np.array(MPCController(PAPER, "body_velocity", _ka_config(N, "none")).control(KA_X0))
        errs.append(np.max(np.abs(tau - ref)) / np.max(np.abs(ref)))
    assert errs[1] < 0.2 * errs[0]
    assert errs[1] < 0.05


@pytest.mark.slow
def test_first_input_equals_lqr_at_a_long_horizon_without_terminal_cost(dlqr_first_input):
    ref = dlqr_first_input
    tau = np.array(MPCController(PAPER, "body_velocity", _ka_config(160, "none")).control(KA_X0))
    assert np.max(np.abs(tau - ref)) <= 1e-4 * np.max(np.abs(ref))


# ---------------------------------------------------------------- config, errors, policy
def test_yaml_config_loads_and_overrides_apply():
    cfg = load_config(["horizon=12", "weights.position.q_pos=5", "solver.max_iter=7"])
    assert cfg.horizon == 12 and cfg.weights["position"].q_pos == 5.0 and cfg.solver.max_iter == 7
    assert cfg.dt == load_config().dt  # the YAML's, untouched
    assert load_config({"soft": ["theta_p"]}).soft == ("theta_p",)


@pytest.mark.parametrize("override, field", [
    (["horizn=3"], "horizon"),  # unknown key: named, with the closest
    (["solver.name=snopt"], "solver.name"),
    (["weights.positon.q_pos=1"], "weights.positon"),
    (["weights.position.r_tau=0"], "r_tau"),
    (["bound_margin=1.5"], "bound_margin"),
    (["soft=[tau]"], "soft"),
    (["theta_p=2"], "theta_p"),
])
def test_bad_config_names_the_field(override, field):
    with pytest.raises(ParameterError, match=field.replace(".", r"\.")):
        load_config(override)


@pytest.fixture(scope="module")
def body_mpc():
    return MPCController(PAPER, "body_velocity", load_config(), (1.0, 1.0, 4.0))


def test_bad_state_and_reference_raise_typed_errors(body_mpc):
    with pytest.raises(StateShapeError, match="8 finite"):
        body_mpc.control(np.zeros(7))
    with pytest.raises(StateShapeError, match="8 finite"):
        body_mpc.control(np.full(8, np.nan))
    with pytest.raises(StateShapeError, match="reference"):
        body_mpc.control(np.zeros(8), (1.0, 2.0))
    with pytest.raises(ParameterError, match="task"):
        MPCController(PAPER, "body_velocty")


def test_policy_adapter_returns_bounded_actions():
    pol = mpc_policy(PAPER, "body_velocity", SHORT, reference=(0.5, 0.0, 1.0), action="normalized")
    assert pol.dt == SHORT.dt
    obs = np.zeros((2, 11))
    obs[:, 8:11] = (0.5, 0.0, 1.0)
    obs[1, 3] = 0.05
    a, _ = pol.predict(obs)
    assert a.shape == (2, PAPER.n_w) and np.all(np.abs(a) <= 1 + 1e-9)
    assert not np.allclose(a[0], a[1])  # one controller copy per env, each on its own state
    a1, _ = pol.predict(obs[0])
    assert a1.shape == (PAPER.n_w,)


def test_solver_failure_falls_back_to_the_previous_plan():
    """A genuine non-converged solve (1 IPOPT iteration, no tolerance for an infeasible iterate)
    applies the previous plan's next inputs, counted, without raising."""
    cfg = SHORT
    c = MPCController(PAPER, "body_velocity", cfg, (1.0, 0.0, 0.0))
    x = np.zeros(8)
    c.control(x)
    _, U = c.plan
    c._ocp = _OCP(PAPER, "body_velocity", cfg.replace(solver=dict(max_iter=1, accept_tol=1e-14)))
    kick = np.array([0, 0, 0, 0, 0.3, 0.3, 0, 1.0])  # far from the warm start: 1 iteration cannot converge
    x1 = np.concatenate(rk4_step(x[:4], x[4:], U[0], PAPER, cfg.dt, 20)) + kick
    t1 = c.control(x1)
    assert c.last["status"] != "Solve_Succeeded"
    x2 = np.concatenate(rk4_step(x1[:4], x1[4:], np.array(t1), PAPER, cfg.dt, 20)) + kick
    t2 = c.control(x2)
    np.testing.assert_allclose(t1, np.clip(U[1], -1, 1), atol=0)
    np.testing.assert_allclose(t2, np.clip(U[2], -1, 1), atol=0)
    assert c.diagnostics["fallbacks"] == 2 and c.last["fallback"]


def test_slack_only_where_feasibility_needs_it():
    """Starting beyond the lean bound the hard problem is infeasible: the slack absorbs it
    (reported), the controller does not raise, and the lean is brought back inside."""
    c = MPCController(PAPER, "balance", SHORT)
    x = np.zeros(8)
    x[3] = 0.66  # > theta_p bound 0.6
    r = closed_loop(c, PAPER, (0.0, 0.0, 0.0), 0.6, "balance", x0=x)
    d = r["diagnostics"]
    assert d["slack_steps"] >= 1 and d["max_slack_theta_p"] > 0.0 and d["fallbacks"] == 0
    assert abs(r["trace"][-1, 3]) < 0.6 and not r["fell"]


# ----------------------------------------------------------------------- closed loop
def _backstepping(kind, ref):
    from baselines.backstepping import BodyVelocityController
    from baselines.config import load_gains

    assert kind == "body_velocity"
    return BodyVelocityController(PAPER, load_gains(kind, {"theta_bar_p": 0.6, "w_bar_1": 2.0, "w_bar_2": 4.0}), ref)


@pytest.mark.slow  # (an IPOPT closed loop / long horizons: tens of seconds on 2 cores)
def test_body_velocity_fig5_short_run_holds_the_bounds_and_beats_backstepping(body_mpc):
    """Fig 5 reference (1, 1, 4), 1.5 s from rest: no fall, every bound of the spec held at every
    1 ms plant step, and the yaw-rate RMS error well below backstepping's on the same window
    (backstepping's yaw settles in 23 s; the MPC is bounded only by |phi_ddot| <= 4)."""
    ref = (1.0, 1.0, 4.0)
    m = closed_loop(body_mpc, PAPER, ref, 1.5, "body_velocity")
    assert not m["fell"] and m["diagnostics"]["fallbacks"] == 0
    assert m["max |theta_p|"] <= 0.6 and m["max |v_x_dot|"] <= 2.0 and m["max |phi_ddot|"] <= 4.0
    assert m["max |tau|"] <= PAPER.tau_max + 1e-12
    b = closed_loop(_backstepping("body_velocity", ref), PAPER, ref, 1.5, "body_velocity")
    assert m["rms phi_dot"] < 0.8 * b["rms phi_dot"]
    # the best any |phi_ddot| <= 4 controller can do from rest: phi_dot = 4 t up to t = 1 s
    t = np.arange(1, 76) * 0.02
    best = np.sqrt(np.mean((np.minimum(4 * t, 4.0) - 4.0) ** 2))
    assert best <= m["rms phi_dot"] < 1.3 * best


@pytest.mark.slow
@pytest.mark.parametrize("scenario, t_end, rms_key", [
    ("fig5", 10.0, "rms phi_dot"),
    ("fig7", 10.0, "rms inertial speed"),
    ("fig11", 8.0, "rms position"),
])
def test_paper_scenarios_mpc_holds_every_bound_and_tracks_at_least_as_well_as_backstepping(scenario, t_end, rms_key):
    """Figs 5, 7, 11 (references (1, 1, 4), (1, 1, 6), (2, 2, 2 pi)) from rest: 0 falls, 0
    fallbacks, every bound of the spec held at every 1 ms plant step, and the MPC's tracking
    RMS no worse than backstepping's (figure gains) by the same scoring code."""
    from baselines.mpc import compare

    r = compare(scenario, t_end)
    m, b = r["mpc"], r["backstepping"]
    assert not m["fell"] and m["diagnostics"]["fallbacks"] == 0
    for k, bar in r["bounds"].items():
        assert m[f"max |{k}|"] <= bar * (1 + 1e-9), (k, m[f"max |{k}|"], bar)
    assert m[rms_key] <= b[rms_key]
