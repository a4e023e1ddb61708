"""The projection safety layer (agents/safety.py).

Known answers used here, each independent of the layer's own code path:
* the model's forward dynamics ``cmd_env.model.rhs`` (not the layer's ``drift_and_input`` rows)
  at the observed state and at ``rk4_step``'s end-of-period state -- what the env reports;
* the tilt barrier's closed form, written out again from the docs;
* a second QP solver (scipy SLSQP), the KKT conditions with multipliers from NNLS;
* closed-loop rollouts on the env, with the env's own constraint values.
"""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.optimize import minimize, nnls

from cmd_env.envs.constraints import ConstraintSpec
from cmd_env.errors import ParameterError, StateShapeError
from cmd_env.model import CMDParams, rhs, rk4_step

ENV_ID = "cmd_env/BodyVelocity-v0"
P = CMDParams.preset("paper")
NAMES = ("theta_p", "theta_p_dot", "v_x", "v_y", "phi_dot", "v_x_ref", "v_y_ref", "phi_dot_ref",
         "e_v_x", "e_v_y", "e_phi_dot")
DT = 0.01


def _layer(**kw):
    from agents.safety import SafetyLayer

    kw.setdefault("substeps", 2)
    return SafetyLayer(P, kw.pop("spec", ConstraintSpec(tau=P.tau_max)), DT, NAMES, **kw)


def _obs(theta, dtheta, vx, vy, dphi):
    o = np.zeros(len(NAMES))
    o[:5] = theta, dtheta, vx, vy, dphi
    return o


def _pv(o):
    p = np.array([0.0, 0.0, 0.0, o[0]])
    v = np.array([o[2], o[3], o[4], o[1]])
    return p, v


def _accels(o, tau, end=False):
    """(v_x_dot, phi_ddot, theta_ddot) by the model's rhs, at the state or after one RK4 period."""
    p, v = _pv(o)
    if end:
        p, v = rk4_step(p, v, tau, P, DT, 2)
    _, vd = rhs(p, v, tau, P)
    return vd[0], vd[2], vd[3]


def _tilt_interval(o, spec, rate, margin):
    """The barrier of the docs, retyped: discrete exponential CBF on h2 = p (tb - th) - dth, and the
    one-step prediction, both on theta_ddot."""
    th, dth, tb, p = o[0], o[1], margin * spec.theta_p, rate
    den = 1 + p * DT / 2
    hi = min((p * p * (tb - th) - 2 * p * dth) / den, 2 * (tb - th - DT * dth) / DT**2)
    lo = max((-p * p * (tb + th) - 2 * p * dth) / den, 2 * (-tb - th - DT * dth) / DT**2)
    return lo, hi


states = st.tuples(st.floats(-0.5, 0.5), st.floats(-2.0, 2.0), st.floats(-1.0, 1.0), st.floats(-1.0, 1.0),
                   st.floats(-2.0, 2.0))
actions = st.lists(st.floats(-1.0, 1.0), min_size=4, max_size=4)


# ------------------------------------------------------------------------------------------------
def test_a_feasible_action_passes_unchanged():
    layer = _layer()
    rng = np.random.default_rng(0)
    unchanged = 0
    for _ in range(200):
        o = _obs(*rng.uniform(-0.05, 0.05, 5))
        a = rng.uniform(-0.01, 0.01, 4)  # small torques at a near-rest state: inside every bound
        a_safe, stage = layer.project(a, o)
        if stage[0] == 0:
            unchanged += 1
            np.testing.assert_allclose(a_safe, a, rtol=0, atol=1e-12)
            assert np.array_equal(a_safe, a)
    assert unchanged > 150  # the test exercises the unchanged path
    # batched, mixed: the feasible rows pass unchanged, the others are projected
    o = np.stack([_obs(0.0, 0.0, 0.0, 0.0, 0.0)] * 2)
    a = np.array([[0.005, -0.004, 0.003, 0.0], [1.0, -1.0, 1.0, -1.0]])
    a_safe, stage = layer.project(a, o)
    assert list(stage) == [0, 1]
    assert np.array_equal(a_safe[0], a[0]) and not np.allclose(a_safe[1], a[1])


@pytest.mark.parametrize("margins", [{}, {"margin": 0.25, "torque_margin": 0.25}], ids=["default", "quarter"])
@settings(max_examples=60, deadline=None)
@given(s=states, a=actions)
def test_the_projected_torque_satisfies_every_bound_in_the_model(margins, s, a):
    # "quarter": every bound of the spec at 0.25x, the torque box included (the action scale
    # stays tau_max: a = 1 is still 1 N m, the layer caps it at 0.25 N m)
    spec = ConstraintSpec(tau=P.tau_max)
    layer = _layer(spec=spec, **margins)
    o = _obs(*s)
    a_safe, stage = layer.project(np.array(a), o)
    tau = a_safe * P.tau_max
    assert np.all(np.abs(tau) <= margins.get("torque_margin", 1.0) * P.tau_max + 1e-12)
    m = layer.margin
    tol = 1e-6
    ax, pdd, tdd = _accels(o, tau)
    ax_e, pdd_e, _ = _accels(o, tau, end=True)
    if stage[0] <= 2:  # every acceleration bound, at the state and at the end of the period
        for val, bound in ((ax, spec.v_x_dot), (pdd, spec.phi_ddot), (ax_e, spec.v_x_dot), (pdd_e, spec.phi_ddot)):
            assert abs(val) <= m * bound + tol * bound, (val, bound, stage)
    if stage[0] <= 1:  # and the tilt barrier
        lo, hi = _tilt_interval(o, spec, layer.barrier_rate, m)
        assert lo - 1e-6 <= tdd <= hi + 1e-6


def _qp_rows(layer, o):
    A, lo, hi = layer.rows(o)
    return A[0], lo[0], hi[0]


def _slsqp(t, A, lo, hi, box=P.tau_max):
    cons = [{"type": "ineq", "fun": lambda z: hi - A @ z, "jac": lambda z: -A},
            {"type": "ineq", "fun": lambda z: A @ z - lo, "jac": lambda z: A}]
    r = minimize(lambda z: np.sum((z - t) ** 2), np.zeros(len(t)), jac=lambda z: 2 * (z - t),
                 bounds=[(-box, box)] * len(t), constraints=cons, method="SLSQP",
                 options={"ftol": 1e-12, "maxiter": 1000})
    # 8: "positive directional derivative in the line search" -- no further descent at the
    # optimum to round-off (the agreement asserted by the caller is the check)
    assert r.status in (0, 8), r.message
    return r.x


@pytest.mark.parametrize("torque_margin", [1.0, 0.25])
def test_the_qp_solution_matches_slsqp_and_satisfies_kkt(torque_margin):
    """lookahead = 0: the QP's rows are exactly layer.rows(o) (start-of-period), so a second solver
    gets the same problem."""
    layer = _layer(lookahead=0, torque_margin=torque_margin)
    box = torque_margin * P.tau_max
    rng = np.random.default_rng(3)
    n_proj = 0
    for _ in range(60):
        o = _obs(rng.uniform(-0.4, 0.4), rng.uniform(-2, 2), *rng.uniform(-0.5, 0.5, 3))
        t = rng.uniform(-1, 1, 4) * P.tau_max
        x, stage = layer.project_torque(t, o)
        if stage[0] != 1:
            continue
        n_proj += 1
        A, lo, hi = _qp_rows(layer, o)
        np.testing.assert_allclose(x, _slsqp(t, A, lo, hi, box), atol=1e-6)
        # KKT: primal feasibility; stationarity x - t + sum mu_i grad_i = 0 with mu >= 0 on the
        # active constraints only (complementarity); multipliers by NNLS, independent of DAQP
        r = A @ x
        assert np.all(r <= hi + 1e-6) and np.all(r >= lo - 1e-6) and np.all(np.abs(x) <= box + 1e-12)
        grads = [A[i] for i in range(3) if r[i] >= hi[i] - 1e-7] + [-A[i] for i in range(3) if r[i] <= lo[i] + 1e-7]
        grads += [e for e in np.eye(4)[np.abs(x - box) < 1e-7]] + [-e for e in np.eye(4)[np.abs(x + box) < 1e-7]]
        assert grads, "a projected answer has an active constraint"
        G = np.array(grads).T
        mu, res = nnls(G, t - x)
        assert res <= 1e-6 * max(1.0, np.linalg.norm(t - x)), res
    assert n_proj >= 30


def test_infeasible_problems_fall_back_in_the_documented_order():
    from agents.safety import STAGES

    layer = _layer(lookahead=0)
    # far outside the tilt's safe set: the barrier asks for more theta_ddot than the box gives
    o = _obs(0.59, 25.0, 0.0, 0.0, 0.0)
    t = np.full(4, 0.3)
    x, stage = layer.project_torque(t, o)
    assert STAGES[stage[0]] == "tilt_dropped"
    A, lo, hi = _qp_rows(layer, o)
    np.testing.assert_allclose(x, _slsqp(t, A[:2], lo[:2], hi[:2]), atol=1e-6)  # the QP without the tilt row
    # the acceleration rows themselves contradict the box (a tiny torque limit against drift)
    spec = ConstraintSpec(tau=0.002, phi_ddot=0.5, v_x_dot=0.5)
    small = _layer(spec=spec, lookahead=0)
    o = _obs(0.5, 3.0, 0.3, 1.0, 2.0)
    b = np.array(_accels(o, np.zeros(4))[:2])
    cols = np.array([np.array(_accels(o, e)[:2]) - b for e in np.eye(4)]).T  # the rows are affine in tau
    reach = np.abs(cols[1]).sum() * spec.tau  # the most |phi_ddot| change the box allows
    assert abs(b[1]) - reach > spec.phi_ddot  # the drift alone breaks phi_ddot beyond what the box can undo
    x, stage = small.project_torque(np.full(4, 0.002), o)
    assert STAGES[stage[0]] == "least_violation"
    assert np.all(np.abs(x) <= spec.tau + 1e-12)

    def violation(z):  # the documented least-violation objective (relative squared violations)
        A, lo, hi = _qp_rows(small, o)
        r, sc = A[:2] @ z, np.maximum(np.abs(lo[:2]), np.abs(hi[:2]))
        return np.sum((np.maximum(r - hi[:2], 0) / sc) ** 2 + (np.maximum(lo[:2] - r, 0) / sc) ** 2)

    best = min((minimize(violation, z0, bounds=[(-spec.tau, spec.tau)] * 4, method="L-BFGS-B").fun
                for z0 in np.random.default_rng(0).uniform(-spec.tau, spec.tau, (8, 4))))
    assert violation(x) <= best + 1e-6
    assert small.counts[3] == 1 and layer.counts[2] == 1


def test_bad_inputs_get_typed_errors():
    from agents.safety import SafetyLayer, make_layer

    layer = _layer()
    o = _obs(0, 0, 0, 0, 0)
    with pytest.raises(ParameterError, match="action"):
        layer.project(np.array([np.nan, 0, 0, 0]), o)
    with pytest.raises(StateShapeError, match="torques"):
        layer.project(np.zeros(3), o)
    with pytest.raises(StateShapeError, match="observation"):
        layer.project(np.zeros(4), o[:5])
    with pytest.raises(StateShapeError, match="2 actions but 1"):
        layer.project(np.zeros((2, 4)), o[None])
    bad = o.copy()
    bad[3] = np.inf
    with pytest.raises(ParameterError, match="observation"):
        layer.project(np.zeros(4), bad)
    for kw, field in (({"margin": 0.0}, "margin"), ({"margin": 1.5}, "margin"), ({"barrier_rate": -1}, "barrier_rate"),
                      ({"lookahead": 9}, "lookahead"), ({"substeps": 0}, "substeps"),
                      ({"torque_margin": 0.0}, "torque_margin"), ({"torque_margin": 1.01}, "torque_margin")):
        with pytest.raises(ParameterError, match=field):
            _layer(**kw)
    with pytest.raises(StateShapeError, match="v_y"):
        SafetyLayer(P, ConstraintSpec(), DT, tuple(n for n in NAMES if n != "v_y"))
    import gymnasium

    import cmd_env.envs  # noqa: F401

    with pytest.raises(ParameterError, match="action_mode"):
        SafetyLayer.from_env(gymnasium.make(ENV_ID, action_mode="w"))
    with pytest.raises(ParameterError, match="safety"):
        make_layer(gymnasium.make(ENV_ID), "shield")
    with pytest.raises(ParameterError, match="env"):
        SafetyLayer.from_env(object())


def test_every_task_observation_holds_the_layers_state():
    import gymnasium

    import cmd_env.envs  # noqa: F401
    from agents.safety import SENSOR_KEYS, SafetyLayer

    for task in ("Balance", "BodyVelocity", "InertialVelocity", "Position", "Trajectory"):
        env = gymnasium.make(f"cmd_env/{task}-v0")
        layer = SafetyLayer.from_env(env)
        names = [s[0] for s in env.unwrapped.core.obs_spec]
        assert [names[i] for i in layer.ix] == list(SENSOR_KEYS)
        assert layer.spec == env.unwrapped.constraint_spec and layer.dt == env.unwrapped.config.dt


def test_closed_loop_the_layer_keeps_an_adversarial_policy_within_bounds():
    """A policy that drives the robot over (constant torque + noise) falls within 0.2 s; the same
    policy through the layer stays within every bound of the env's own constraint values."""
    import gymnasium

    import cmd_env.envs  # noqa: F401
    from agents.safety import SafetyLayer

    for use in (False, True):
        env = gymnasium.make(ENV_ID)
        layer = SafetyLayer.from_env(env)
        obs, _ = env.reset(seed=3)
        rng = np.random.default_rng(0)
        worst = dict.fromkeys(("theta_p", "v_x_dot", "phi_ddot", "tau"), 0.0)
        for k in range(300):
            a = np.clip(1.0 + 0.5 * rng.standard_normal(4), -1, 1)
            if use:
                a, _ = layer.project(a, obs)
            obs, _, term, _, info = env.step(a.astype(np.float32))
            for key, val in info["constraint_values"].items():
                worst[key] = max(worst[key], val / env.unwrapped.constraint_spec.bounds()[key])
            if term:
                break
        if not use:
            assert term and k < 30
        else:
            assert not term
            assert max(worst.values()) <= 1.0, worst
            assert worst["theta_p"] > 0.99  # the barrier is what held it (the policy pushes to the bound)


def test_vec_env_and_policy_apply_the_same_projection():
    from stable_baselines3.common.vec_env import VecMonitor

    from agents.safety import SafePolicy, SafetyLayer, SafetyVecEnv
    from agents.vec import GymnasiumVecEnv, make_gym_vector_env
    from cmd_env.envs import make_sb3_vec_env

    class Noisy:
        def __init__(self):
            self.rng = np.random.default_rng(1)

        def predict(self, obs, state=None, episode_start=None, deterministic=True):
            return np.clip(0.4 * self.rng.standard_normal(np.shape(obs)[:-1] + (4,)), -1, 1).astype(np.float32), None

        def reset(self):
            pass

    for venv in (make_sb3_vec_env(ENV_ID, 3, seed=5), GymnasiumVecEnv(make_gym_vector_env(ENV_ID, 3))):
        venv = SafetyVecEnv(VecMonitor(venv))
        obs = venv.reset()
        inner, twin = Noisy(), Noisy()
        pol = SafePolicy(twin, SafetyLayer.from_env(venv))
        for _ in range(20):
            a, _ = inner.predict(obs)
            expect, _ = pol.predict(obs)
            obs, _, _, infos = venv.step(a)
            np.testing.assert_array_equal(np.stack([i["safety_action"] for i in infos]).astype(np.float32), expect)
            assert {i["safety_stage"] for i in infos} <= {0, 1, 2, 3}
        assert venv.layer.counts.sum() == 60 and venv.layer.counts[1] > 0


def test_training_records_the_layer_and_the_eval_entry_applies_it(tmp_path, tiny_conf):
    """train --safety project -> config records it; agent:DIR is entry 'ppo-proj' whose policy is the
    SB3 policy projected by the layer; the harness's constraint figures of it stay within bounds."""
    from agents.policy import SB3Policy, load_policy
    from agents.safety import SafePolicy
    from agents.train import TrainConfig, train
    from cmd_env.evaluation.entries import agent_entry
    from cmd_env.evaluation.runner import evaluate
    from cmd_env.evaluation.suites import load

    conf = tiny_conf("ppo", n_timesteps=256, n_envs=2, n_steps=64, batch_size=64)
    run = tmp_path / "ppo-proj" / "seed0"
    summary = train(TrainConfig(algo="ppo", env_id=ENV_ID, seed=0, conf_file=conf, run_dir=str(run), progress=False,
                                tensorboard=False, eval_episodes=0, safety="project"))
    assert summary["safety_stages"]["actions"] == 256
    import yaml

    cfg = yaml.safe_load((run / "config.yml").read_text())
    assert cfg["safety"] == "project" and cfg["safety_margin"] == 0.999
    pol = load_policy(run)
    assert isinstance(pol, SafePolicy) and isinstance(pol.inner, SB3Policy)
    entry = agent_entry(str(run))
    assert entry.name == "ppo-proj"
    suite = load("smoke")
    res = evaluate(entry, suite, "BodyVelocity", progress=False)
    # second route: the same trained model without the layer (its config without `safety`)
    import shutil

    raw = tmp_path / "ppo" / "seed0"
    shutil.copytree(run, raw)
    cfg_raw = dict(cfg, safety=None)
    (raw / "config.yml").write_text(yaml.safe_dump(cfg_raw))
    assert agent_entry(str(raw)).name == "ppo" and isinstance(load_policy(raw), SB3Policy)
    # the margins round trip: config.yml -> the evaluated layer and the entry name; a config.yml
    # written before safety_torque_margin existed reads as 1 (as those runs were trained)
    quarter, old = tmp_path / "q" / "seed0", tmp_path / "old" / "seed0"
    shutil.copytree(run, quarter)
    (quarter / "config.yml").write_text(yaml.safe_dump(dict(cfg, safety_margin=0.25, safety_torque_margin=0.25)))
    layer = load_policy(quarter).layer
    assert (layer.margin, layer.torque_margin, layer.tau_box) == (0.25, 0.25, 0.25 * layer.tau_max)
    assert agent_entry(str(quarter)).name == "ppo-proj-m0.25-t0.25"
    shutil.copytree(run, old)
    (old / "config.yml").write_text(yaml.safe_dump({k: v for k, v in cfg.items() if k != "safety_torque_margin"}))
    assert load_policy(old).layer.torque_margin == 1.0 and agent_entry(str(old)).name == "ppo-proj"
    both = tmp_path / "mixed"
    shutil.copytree(run, both / "seed0")
    shutil.copytree(old, both / "seed1")
    assert len(agent_entry(str(both)).runs) == 2  # an old and a new seed group into one entry
    plain = evaluate(agent_entry(str(raw)), suite, "BodyVelocity", progress=False)
    m, m_raw = res["scenarios"][0]["metrics"], plain["scenarios"][0]["metrics"]
    assert m_raw["worst_violation"] > 1.0  # the barely trained policy breaks a bound on its own ...
    assert not m["fell"] and m["within_bounds_frac"] == 1.0 and m["worst_violation"] <= 1.0  # ... not through the layer
    with pytest.raises(ParameterError, match="residual"):
        train(TrainConfig(algo="ppo", env_id=ENV_ID, conf_file=conf, run_dir=str(tmp_path / "x"), safety="project",
                          residual="lqr"))


def test_the_entry_tag_names_the_layer():
    from agents.sweep import make_jobs
    from agents.train import build_parser, run_tag

    assert run_tag("ppo", safety="project") == "ppo-proj" and run_tag("sac", None, True, safety="project") == "sac-lag-proj"
    # a non-default margin is part of the name: two margin settings never share an entry name
    assert run_tag("ppo", safety="project", safety_margin=0.999, safety_torque_margin=1.0) == "ppo-proj"
    assert run_tag("ppo", safety="project", safety_margin=0.25, safety_torque_margin=0.25) == "ppo-proj-m0.25-t0.25"
    assert run_tag("ppo", safety="project", safety_margin=0.5) == "ppo-proj-m0.5"
    jobs = make_jobs(["ppo"], [ENV_ID], [1], "out", extra={"safety": "project"}, export="results/agents")
    assert jobs[0]["run_dir"].endswith("out/ppo-proj/BodyVelocity-v0/seed1") and jobs[0]["safety"] == "project"
    assert jobs[0]["export"].endswith("results/agents/ppo-proj/BodyVelocity-v0/seed1")
    from agents.sweep import build_parser as sweep_parser

    sa = sweep_parser().parse_args(["--algos", "ppo", "--envs", ENV_ID, "--safety", "project", "--safety-margin", "0.25",
                                    "--safety-torque-margin", "0.25"])
    assert (sa.safety_margin, sa.safety_torque_margin) == (0.25, 0.25)
    jobs = make_jobs(["ppo"], [ENV_ID], [1], "out", extra={"safety": "project", "safety_margin": 0.25,
                                                          "safety_torque_margin": 0.25})
    assert jobs[0]["run_dir"].endswith("out/ppo-proj-m0.25-t0.25/BodyVelocity-v0/seed1")
    assert (jobs[0]["safety_margin"], jobs[0]["safety_torque_margin"]) == (0.25, 0.25)
    args = build_parser().parse_args(["--algo", "ppo", "--env", ENV_ID, "--safety", "project", "--safety-rate", "5"])
    assert args.safety == "project" and args.safety_rate == 5.0


def test_init_from_starts_from_the_source_models_weights_and_normaliser(tmp_path, tiny_conf):
    import torch as th

    from agents.policy import load_policy
    from agents.train import TrainConfig, _Training, train

    conf = tiny_conf("ppo", n_timesteps=128, n_envs=2, n_steps=64, batch_size=64)
    src = tmp_path / "src"
    train(TrainConfig(algo="ppo", env_id=ENV_ID, seed=0, conf_file=conf, run_dir=str(src), progress=False,
                      tensorboard=False, eval_episodes=0))
    cfg = TrainConfig(algo="ppo", env_id=ENV_ID, seed=1, conf_file=conf, run_dir=str(tmp_path / "ft"), progress=False,
                      tensorboard=False, eval_episodes=0, safety="project", init_from=str(src))
    t = _Training(cfg)
    venv = t.build_env(1)
    model = t.build_model(venv)
    ref = load_policy(src).model
    for (k, a), (_, b) in zip(model.policy.state_dict().items(), ref.policy.state_dict().items()):
        assert th.equal(a, b), k
    np.testing.assert_array_equal(t.vec_normalize.obs_rms.mean, load_policy(src).vec_normalize.obs_rms.mean)
    assert t.run_config["init_from"]["timesteps"] == 128
    venv.close()
    with pytest.raises(ParameterError, match="init_from"):
        train(TrainConfig(algo="ppo", env_id="cmd_env/Position-v0", conf_file=conf, run_dir=str(tmp_path / "x"),
                          init_from=str(src)))


def test_layer_settings_without_the_layer_or_out_of_range_are_refused_by_name(tmp_path):
    from agents.train import TrainConfig, train

    base = dict(algo="ppo", env_id=ENV_ID, run_dir=str(tmp_path / "r"), progress=False, tensorboard=False)
    for kw, field in (({"safety_margin": 0.25}, "safety_margin"), ({"safety_torque_margin": 0.5}, "safety_torque_margin"),
                      ({"safety_penalty": 0.0}, "safety_penalty"),
                      ({"safety": "project", "safety_rate": float("nan")}, "safety_rate"),
                      ({"safety": "project", "safety_penalty": -1.0}, "safety_penalty"),
                      ({"safety": "project", "safety_torque_margin": 1.5}, "safety_torque_margin"),
                      ({"safety": "project", "safety_margin": 0.0}, "safety_margin")):
        with pytest.raises(ParameterError, match=field):
            train(TrainConfig(**base, **kw))
    assert not (tmp_path / "r").exists()  # refused before anything is written
