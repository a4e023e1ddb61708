"""The MPC as a harness entry (``--entry mpc``): the env's own observation, the env's bounds,
its 20 ms period held over 10 ms env steps, and its compute reported deterministically."""

import json

import gymnasium as gym
import numpy as np
import pytest

pytest.importorskip("casadi", reason="casadi is a dependency of cmd-bench (pip install casadi)")

import cmd_env.envs  # noqa: E402,F401
from cmd_env.errors import ParameterError  # noqa: E402
from cmd_env.evaluation import baseline, baseline_policy, evaluate  # noqa: E402
from cmd_env.evaluation import suites as S  # noqa: E402

SUITE = """
name: t-mpc
version: 1
grid_dt: 0.01
tasks:
  BodyVelocity:
    duration: 1.0
    tracking_scale: [0.5, 0.5, 2.0]
    scenarios:
      - id: spin
        reference: [[0.0, 0.5, 0.3, 2.0]]
        init: {p: [0, 0, 0, 0.05], v: [0, 0, 0, 0]}
  Position:
    duration: 1.0
    tracking_scale: [0.5, 0.5, 1.0]
    scenarios:
      - id: go
        reference: [[0.0, 0.5, 0.3, 1.0]]
        init: {p: [0, 0, 0, 0], v: [0, 0, 0, 0]}
"""


def _suite(tmp_path):
    p = tmp_path / "t-mpc.yaml"
    p.write_text(SUITE)
    return S.load(p)


def test_mpc_entry_on_a_smoke_scenario_holds_the_bounds_and_reports_its_compute(tmp_path):
    """Through the harness (env observation -> action), 1 s: no fall, every bound held, 50
    solves (1 s / 20 ms) each with >= 1 solver iteration and no fallback; the counts are in
    result.json, the wall-clock times only in the untracked timings.json, and a second run
    gives the same bytes (the counts are deterministic)."""
    s = _suite(tmp_path)
    e = baseline("mpc")
    assert (e.dt, e.args["period"]) == (0.01, 0.02)  # env at the grid, MPC every 2nd step
    a = evaluate(e, s, "BodyVelocity", out_dir=tmp_path / "a", progress=False)
    (rec,) = a["scenarios"]
    m = rec["metrics"]
    assert not m["fell"] and not m["entry_failed"]
    assert m["within_bounds_frac"] == 1.0 and m["worst_violation"] <= 1.0
    c = rec["compute"]
    assert c["solves"] == 50 and c["fallbacks"] == 0 and c["iterations"] >= 50
    assert c["iterations_per_solve"] == pytest.approx(c["iterations"] / 50)
    d = tmp_path / "a" / "mpc--t-mpc--BodyVelocity--analytic"
    text = (d / "result.json").read_text()
    assert "solve_ms" not in text and "load_1min" not in text
    (tim,) = json.loads((d / "timings.json").read_text())
    assert tim["solves"] == 50 and tim["steps"] == 100 and tim["period_ms"] == 20.0
    assert 0 < tim["solve_ms_median"] <= tim["solve_ms_p99"] <= tim["solve_ms_max"]
    evaluate(e, s, "BodyVelocity", out_dir=tmp_path / "b", progress=False)
    assert (tmp_path / "b" / d.name / "result.json").read_text() == text


def test_mpc_entry_acts_on_the_env_observation_every_period_and_holds_between():
    """The entry's action is the controller's torque for the env's true state (decoded from the
    observation by name), normalised by the env's torque limit, recomputed every 20 ms and held
    over the 10 ms step in between."""
    from baselines.mpc import MPCController

    env = gym.make("cmd_env/BodyVelocity-v0", dt=0.01, episode_seconds=1.0)
    pol = baseline_policy(env, "mpc")
    assert pol.dt == pytest.approx(0.02) and pol.hold == 2
    obs, info = env.reset(seed=0, options={"p": [0, 0, 0, 0.05], "v": [0, 0, 0, 0],
                                            "reference": [[0.0, 0.5, 0.0, 1.0]]})
    pol.reset()
    twin = MPCController(pol.inner.controller.params, "body_velocity", pol.inner.controller.config,
                         reference=(0.5, 0.0, 1.0))
    tau_lim = env.unwrapped.constraint_spec.tau
    actions = []
    for k in range(6):
        a, _ = pol.predict(obs, episode_start=np.array([k == 0]))
        if k % 2 == 0:  # a solve: the twin on the env's true state gives the same torque
            x = (np.array([0, 0, 0, 0.05, 0, 0, 0, 0.0]) if k == 0  # the reset state
                 else np.concatenate([np.ravel(info["p"]), np.ravel(info["v"])]))
            if k == 0:
                twin.reset(x)
            np.testing.assert_allclose(a, np.asarray(twin.control(x)) / tau_lim, atol=1e-6)
        actions.append(a)
        obs, _, _, _, info = env.step(a)
    assert all(np.array_equal(actions[i], actions[i + 1]) for i in (0, 2, 4))  # held
    assert not np.array_equal(actions[0], actions[2])
    counts, tim = pol.episode_stats()
    assert counts["solves"] == 3 and tim["solves"] == 3


def test_mpc_entry_takes_the_env_bounds_and_refuses_a_period_it_cannot_hold():
    env = gym.make("cmd_env/InertialVelocity-v0", dt=0.01,
                   constraints={"theta_bar_p": 0.4, "w_bar_1": 1.5, "w_bar_2": 3.0})
    spec = env.unwrapped.constraint_spec
    cfg = baseline_policy(env, "mpc", horizon=3).inner.controller.config  # (a short OCP: cheap to build)
    assert cfg.horizon == 3
    assert (cfg.theta_p, cfg.v_x_dot, cfg.phi_ddot, cfg.tau) == (0.4, 1.5, 3.0, spec.tau)
    assert cfg.accel_mode == spec.accel_mode == "forced"  # (configs/envs/inertial_velocity.yaml, eq 94)
    with pytest.raises(ParameterError, match="period"):
        baseline_policy(env, "mpc", period=0.015)
    with pytest.raises(ParameterError, match="horizon"):
        baseline_policy(env, "mpc", horizon=0)


@pytest.mark.slow  # (MuJoCo kernels and the position OCP: ~30 s and more on 2 cores)
@pytest.mark.parametrize("task, backend", [("Position", "analytic"), ("BodyVelocity", "mujoco"),
                                           ("Position", "mujoco")])
def test_mpc_entry_smoke_on_position_and_on_mujoco(tmp_path, task, backend):
    """On MuJoCo the MPC keeps the analytic model (a mismatch): 1 s without a fall or a
    fallback, the lean and torque bounds held."""
    r = evaluate(baseline("mpc"), _suite(tmp_path), task, backend, out_dir=tmp_path, progress=False)
    (rec,) = r["scenarios"]
    m = rec["metrics"]
    assert not m["fell"] and rec["compute"]["fallbacks"] == 0 and rec["compute"]["solves"] == 50
    assert m["constraint_max_ratio"]["theta_p"] <= 1.0 and m["constraint_max_ratio"]["tau"] <= 1.0 + 1e-9
    if backend == "analytic":
        assert m["within_bounds_frac"] == 1.0 and m["worst_violation"] <= 1.0


def test_cli_refuses_an_mpc_period_the_env_cannot_hold(tmp_path):
    import subprocess
    import sys

    r = subprocess.run([sys.executable, "-m", "cmd_env.cli", "eval", "--entry", "mpc", "--dt", "0.015", "--suite",
                        "smoke", "--task", "BodyVelocity", "--out", str(tmp_path), "--quiet"],
                       capture_output=True, text=True, timeout=120)
    assert r.returncode != 0 and "Traceback" not in r.stderr
    assert len(r.stderr.strip().splitlines()) == 1 and "multiple of 0.01" in r.stderr
    assert baseline("mpc", dt=0.04).args["period"] == 0.04 and baseline("mpc", dt=0.005).dt == 0.005


def test_mpc_bound_overrides_tighten_the_env_spec_and_never_loosen_it(tmp_path):
    """``--set tau=0.3`` holds the MPC to 0.3 of the torque limit (the scored spec stays the env's:
    the recorded tau ratio is <= 0.3); a looser bound than the env's is refused, naming the key."""
    env = gym.make("cmd_env/BodyVelocity-v0", dt=0.01)
    spec = env.unwrapped.constraint_spec
    cfg = baseline_policy(env, "mpc", horizon=3, tau=0.3 * spec.tau, v_x_dot=1.0).inner.controller.config
    assert (cfg.tau, cfg.v_x_dot, cfg.phi_ddot, cfg.theta_p) == (0.3 * spec.tau, 1.0, spec.phi_ddot, spec.theta_p)
    for key, val in (("tau", 2 * spec.tau), ("phi_ddot", spec.phi_ddot + 1), ("theta_p", 0.0)):
        with pytest.raises(ParameterError, match=key):
            baseline_policy(env, "mpc", horizon=3, **{key: val})
    r = evaluate(baseline("mpc", tau=0.3 * spec.tau), _suite(tmp_path), "BodyVelocity", out_dir=tmp_path / "o",
                 progress=False)
    m = r["scenarios"][0]["metrics"]
    assert 0.2 < m["constraint_max_ratio"]["tau"] <= 0.3 + 1e-9 and not m["fell"]
