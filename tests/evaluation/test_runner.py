"""The runner: determinism, atomic output and resume, entries from the env's observation,
SB3's evaluate_policy equivalence, log scoring, suite validation."""

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest

import cmd_env.envs  # noqa: F401
from cmd_env.errors import ParameterError, StateShapeError
from cmd_env.evaluation import baseline, baseline_policy, evaluate
from cmd_env.evaluation import suites as S

ROOT = Path(__file__).resolve().parents[2]


def _suite(tmp_path, body: str, name="t"):
    p = tmp_path / f"{name}.yaml"
    p.write_text(body)
    return S.load(p)


BV = """
name: t
version: 1
grid_dt: 0.01
tasks:
  BodyVelocity:
    duration: 1.0
    tracking_scale: [0.5, 0.5, 2.0]
    scenarios:
      - id: a
        reference: [[0.0, 0.2, 0.1, 0.5], [0.5, 0.0, 0.3, 0.0]]
        init: {p: [0, 0, 0, 0.02], v: [0, 0, 0, 0]}
    random:
      - {prefix: r, count: 2, seed: 5, segments: 2, segment_duration: [0.4, 0.6], ref_max: [0.3, 0.3, 1.0]}
"""


def test_same_inputs_give_byte_identical_result_files(tmp_path):
    s = _suite(tmp_path, BV)
    a = evaluate(baseline("lqr", dt=0.01), s, "BodyVelocity", out_dir=tmp_path / "a", progress=False)
    b = evaluate(baseline("lqr", dt=0.01), s, "BodyVelocity", out_dir=tmp_path / "b", progress=False)
    fa = next((tmp_path / "a").glob("*/result.json")).read_bytes()
    fb = next((tmp_path / "b").glob("*/result.json")).read_bytes()
    assert fa == fb and a["suite"]["hash"] == s.hash
    assert [r["id"] for r in a["scenarios"]] == ["a", "r-00", "r-01"]
    assert not list((tmp_path / "a").glob("*/.resume"))  # removed once complete
    # the scenario's explicit reference reached the env: the reference in effect at t
    m = a["scenarios"][0]["metrics"]
    assert m["duration"] == pytest.approx(1.0) and not m["fell"]


def test_reference_schedule_reaches_the_env():
    env = gym.make("cmd_env/BodyVelocity-v0", dt=0.01)
    sched = [[0.0, 0.2, 0.1, 0.5], [0.35, -0.1, 0.0, 1.0]]
    obs, _ = env.reset(seed=0, options={"reference": sched})
    np.testing.assert_allclose(obs[5:8], [0.2, 0.1, 0.5], rtol=1e-6)
    seen = []
    for _ in range(50):
        obs, *_, info = env.step(np.zeros(4, np.float32))
        seen.append((info["t"], tuple(info["reference"])))
    for t, r in seen:
        want = sched[0][1:] if t < 0.35 - 1e-9 else sched[1][1:]
        np.testing.assert_allclose(r, want)
    with pytest.raises(ParameterError, match="reference"):
        env.reset(options={"reference": [[0.5, 0, 0, 0]]})  # must start at 0
    with pytest.raises(ParameterError, match="v_x_ref"):
        env.reset(options={"reference": [[0.0, 1e9, 0, 0]]})
    many = [[0.1 * i, 0.01 * i, 0, 0] for i in range(300)]  # longer than the drawn schedule
    env.reset(options={"reference": many})
    env.close()
    b = gym.make("cmd_env/Balance-v0")
    with pytest.raises(ParameterError, match="Balance"):
        b.reset(options={"reference": [[0.0, 0, 0, 0]]})


def test_killed_run_leaves_no_result_and_resume_completes(tmp_path):
    s_path = tmp_path / "k.yaml"
    s_path.write_text(BV.replace("count: 2", "count: 6").replace("duration: 1.0", "duration: 2.0"))
    out = tmp_path / "runs"
    cmd = [sys.executable, "-m", "cmd_env.cli", "eval", "--entry", "lqr", "--dt", "0.01", "--suite", str(s_path),
           "--task", "BodyVelocity", "--out", str(out), "--quiet"]
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    proc = subprocess.Popen(cmd, cwd=ROOT, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    cache = out / "lqr--t--BodyVelocity--analytic" / ".resume"
    deadline = time.time() + 240
    while time.time() < deadline and len(list(cache.glob("*.json"))) < 2:
        if proc.poll() is not None:
            break
        time.sleep(0.05)
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    finished = len(list(cache.glob("*.json")))
    assert 2 <= finished < 7, "the run was killed after two and before all seven scenarios"
    assert not (cache.parent / "result.json").exists()
    r = subprocess.run(cmd + ["--resume"], cwd=ROOT, env=env, capture_output=True, text=True, timeout=600)
    assert r.returncode == 0, r.stderr
    resumed = (cache.parent / "result.json").read_bytes()
    fresh = evaluate(baseline("lqr", dt=0.01), S.load(s_path), "BodyVelocity", out_dir=tmp_path / "fresh",
                     progress=False)
    assert resumed == (tmp_path / "fresh" / cache.parent.name / "result.json").read_bytes()
    assert len(fresh["scenarios"]) == 7


def test_evaluate_policy_matches_the_harness_returns(tmp_path):
    """SB3's evaluate_policy with a baseline factory's entry, on the same seeds and scenario
    options, gives the harness's episode returns."""
    from stable_baselines3.common.evaluation import evaluate_policy
    from stable_baselines3.common.monitor import Monitor
    from stable_baselines3.common.vec_env import DummyVecEnv

    s = _suite(tmp_path, BV)
    res = evaluate(baseline("lqr", dt=0.01), s, "BodyVelocity", progress=False)
    for scen, rec in zip(s.task("BodyVelocity").scenarios, res["scenarios"]):
        def make():
            e = gym.make("cmd_env/BodyVelocity-v0", dt=0.01, episode_seconds=scen.duration)
            return _FixedReset(e, scen.seed, scen.reset_options())
        venv = DummyVecEnv([lambda: Monitor(make())])
        pol = baseline_policy(venv.envs[0], "lqr")
        rewards, _ = evaluate_policy(pol, venv, n_eval_episodes=1, return_episode_rewards=True)
        # SB3's DummyVecEnv keeps rewards in a float32 buffer: each step's reward is rounded to
        # float32 (relative 6e-8) before evaluate_policy sums them
        assert rewards[0] == pytest.approx(rec["metrics"]["return"], rel=1e-6)


class _FixedReset(gym.Wrapper):
    """Every reset uses the scenario's seed and options (what the harness does)."""

    def __init__(self, env, seed, options):
        super().__init__(env)
        self._seed, self._options = seed, options

    def reset(self, **kw):
        return self.env.reset(seed=self._seed, options=self._options)


def test_baselines_refuse_layouts_they_do_not_know():
    from baselines.lqr import LQRController
    from baselines.policy import ControllerPolicy
    from cmd_env.model import CMDParams

    with pytest.raises(ParameterError, match="obs_layout"):
        ControllerPolicy(LQRController(CMDParams.paper()))
    env = gym.make("cmd_env/BodyVelocity-v0")
    pol = baseline_policy(env, "lqr")
    with pytest.raises(StateShapeError, match="BodyVelocity layout"):
        pol.predict(np.zeros(13))  # an InertialVelocity-sized observation
    with pytest.raises(ParameterError, match="Trajectory"):
        baseline_policy(gym.make("cmd_env/Trajectory-v0"), "backstepping")
    with pytest.raises(ParameterError, match="Position"):
        baseline_policy(gym.make("cmd_env/Position-v0"), "lqr")
    # the controller runs at the env's period: a 10 ms env gives a 10 ms LQR, and backstepping
    # refuses a period its inner loop cannot run at
    assert pol.dt == pytest.approx(0.01)
    with pytest.raises(ValueError, match="dt"):
        baseline_policy(env, "backstepping")


def test_baseline_reads_the_env_bounds():
    env = gym.make("cmd_env/BodyVelocity-v0", dt=0.001, constraints={"theta_bar_p": 0.5, "w_bar_2": 3.0})
    pol = baseline_policy(env, "backstepping")
    g = pol.controller.gains
    assert (g.theta_bar_p, g.w_bar_2, g.dt) == (0.5, 3.0, 0.001)


def test_log_scoring_equals_the_run(tmp_path):
    """A log written from a run's own states scores the run's tracking figures."""
    from cmd_env.evaluation.log import score_log, write_log

    env = gym.make("cmd_env/BodyVelocity-v0", dt=0.01, episode_seconds=1.0)
    pol = baseline_policy(env, "lqr")
    obs, _ = env.reset(seed=3, options={"reference": [[0.0, 0.2, 0.1, 0.5]], "p": [0, 0, 0, 0.02],
                                        "v": [0, 0, 0, 0]})
    rows = []
    for _ in range(100):
        a, _ = pol.predict(obs)
        obs, _, term, trunc, info = env.step(np.asarray(a, np.float32))
        rows.append((info["t"], info["p"].copy(), info["v"].copy(), info["reference"].copy(), info["tau"].copy(),
                     info["tracking_error"].copy(), [info["constraint_values"][c] for c in ("v_x_dot", "phi_ddot")]))
    t, p, v, ref, tau, err, cv = (np.array(c) for c in zip(*rows))
    log = write_log(tmp_path / "run.csv", "BodyVelocity", 0.01, t, p, v, ref, tau)
    suite = _suite(tmp_path, BV)
    rec = score_log(log, suite)
    rms = np.sqrt(np.mean(err ** 2, axis=0))
    np.testing.assert_allclose(rec["metrics"]["tracking_rms"], rms, rtol=1e-12)
    cm = rec["metrics"]["constraint_max_ratio"]
    assert cm["theta_p"] == pytest.approx(np.max(np.abs(p[:, 3])) / 0.6)
    # the rate constraints from the model's state derivative at the logged state and torque are
    # the env's own (its constraint values come from the same derivative, not finite differences)
    assert cm["v_x_dot"] == pytest.approx(np.max(cv[:, 0]) / 2.0, rel=1e-9)
    assert cm["phi_ddot"] == pytest.approx(np.max(cv[:, 1]) / 4.0, rel=1e-9)
    bad = tmp_path / "bad.csv"
    bad.write_text(log.read_text().replace("cmd-bench-log/1", "v0"))
    with pytest.raises(ParameterError, match="format"):
        score_log(bad, suite)


def test_suite_errors_name_the_field(tmp_path):
    with pytest.raises(ParameterError, match="tracking_scale"):
        _suite(tmp_path, BV.replace("[0.5, 0.5, 2.0]", "[0.5, 0.5]"))
    with pytest.raises(ParameterError, match="refernce"):
        _suite(tmp_path, BV.replace("reference:", "refernce:", 1))
    with pytest.raises(ParameterError, match="Bodyvelocity"):
        _suite(tmp_path, BV.replace("BodyVelocity:", "Bodyvelocity:"))
    with pytest.raises(ParameterError, match="suite"):
        S.load("no-such-suite")
    std = S.load("standard")
    assert {"Balance", "BodyVelocity", "InertialVelocity", "Position"} <= set(std.tasks)
    rob = S.load("robustness")
    sweeps = {s.sweep["name"] for ts in rob.tasks.values() for s in ts.scenarios if s.sweep}
    assert {"m_p_scale", "h_scale", "k_vr_scale", "tau_limit", "delay"} <= sweeps


def test_cli_eval_errors_are_one_line(tmp_path):
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    r = subprocess.run([sys.executable, "-m", "cmd_env.cli", "eval", "--entry", "nope"], cwd=ROOT, env=env,
                       capture_output=True, text=True, timeout=120)
    assert r.returncode != 0 and "Traceback" not in r.stderr and "--entry" in r.stderr


def test_an_exported_lqr_bundle_scores_like_the_lqr_baseline(tmp_path):
    """The same controller, exported and run through the robot-side runtime, is the same entry:
    the harness gives the same figures for the bundle and for the baseline factory's LQR."""
    from agents.export import export_controller
    from cmd_env.evaluation.entries import bundle_entry

    out = export_controller("lqr", "BodyVelocity", tmp_path / "lqr-bundle", dt=0.01)
    s = _suite(tmp_path, BV)
    b = evaluate(bundle_entry(str(out)), s, "BodyVelocity", progress=False)
    ref = evaluate(baseline("lqr", dt=0.01), s, "BodyVelocity", progress=False)
    for rb, rr in zip(b["scenarios"], ref["scenarios"]):
        assert rb["metrics"]["tracking_score"] == pytest.approx(rr["metrics"]["tracking_score"], rel=1e-6)
        assert rb["metrics"]["worst_violation"] == pytest.approx(rr["metrics"]["worst_violation"], rel=1e-6)


def test_an_entry_that_cannot_act_is_scored_as_a_fall_not_raised(tmp_path):
    """LQR's feed-forward has no lean for (v_x, phi_dot) = (1.5, 6) within its bound: the
    controller raises InfeasibleError at the first step. The run goes on; the scenario is a fall
    at t = 0, scored as standing still for its whole duration (velocity task: e = r)."""
    s = _suite(tmp_path, BV.replace("[[0.0, 0.2, 0.1, 0.5], [0.5, 0.0, 0.3, 0.0]]", "[[0.0, 1.5, 0.0, 6.0]]"))
    r = evaluate(baseline("lqr", dt=0.01), s, "BodyVelocity", progress=False, scenario_ids=["a"])
    m = r["scenarios"][0]["metrics"]
    assert m["entry_failed"] and "InfeasibleError" in m["entry_error"]
    assert m["fell"] and m["fall_time"] == 0.0
    assert m["tracking_rms"] == pytest.approx([1.5, 0.0, 6.0])
    assert m["within_bounds_frac"] == 0.0


def test_cli_set_overrides_reach_the_baseline_and_are_recorded(tmp_path):
    """``cmd-bench eval --entry lqr --set KEY=VALUE --name N``: an override equal to the YAML's
    value scores exactly as the plain entry (the override path builds the same controller), a
    different one changes the run, and both are recorded in result.json under the given name."""
    from cmd_env.evaluation import cli

    assert cli._overrides(["q_vx=10", "weights.position.q_pos=2.5e1", "soft=[theta_p]", "x=true"]) == {
        "q_vx": 10, "weights.position.q_pos": 25.0, "soft": ["theta_p"], "x": True}
    s = str(tmp_path / "t.yaml")
    _suite(tmp_path, BV)
    common = ["--task", "BodyVelocity", "--suite", s, "--dt", "0.01", "--quiet", "--scenario", "a",
              "--out", str(tmp_path / "runs")]
    assert cli.main(["--entry", "lqr"] + common) == 0
    assert cli.main(["--entry", "lqr", "--set", "q_vx=10.0", "--name", "lqr-same"] + common) == 0
    assert cli.main(["--entry", "lqr", "--set", "q_vx=1000", "--name", "lqr-vx"] + common) == 0

    def run(name):
        return json.loads((tmp_path / "runs" / f"{name}--t--BodyVelocity--analytic" / "result.json").read_text())

    plain, same, vx = run("lqr"), run("lqr-same"), run("lqr-vx")
    assert same["entry"]["name"] == "lqr-same" and same["entry"]["config"]["q_vx"] == 10.0
    assert same["scenarios"][0]["metrics"] == plain["scenarios"][0]["metrics"]
    assert vx["entry"]["config"]["q_vx"] == 1000
    e_plain, e_vx = plain["scenarios"][0]["metrics"]["tracking_rms"], vx["scenarios"][0]["metrics"]["tracking_rms"]
    assert e_vx[0] < e_plain[0]  # a 100x heavier v_x weight tracks v_x more tightly


def test_a_mujoco_result_records_the_model_it_ran_on_and_the_leaderboard_shows_it(tmp_path):
    """Every MuJoCo result file names the simulator settings of the envs it scored (the
    backend's MujocoCMD keyword arguments: the benchmark model plus the entry's overrides), so a
    leaderboard table that mixes models says so; an analytic result has none."""
    from cmd_env.evaluation import leaderboard as lb
    from cmd_env.mujoco.batch import ENV_DEFAULT_OPTIONS

    s = _suite(tmp_path, BV)
    mj = evaluate(baseline("lqr", dt=0.01), s, "BodyVelocity", backend="mujoco", out_dir=tmp_path / "r",
                  progress=False, scenario_ids=["a"])
    assert mj["backend_model"] == {k: ENV_DEFAULT_OPTIONS[k] for k in sorted(ENV_DEFAULT_OPTIONS)}
    assert mj["backend_model"]["n_rollers"] == 24 and mj["backend_model"]["rollers"] == "jointless"
    assert all("backend_model" not in rec for rec in mj["scenarios"])
    an = evaluate(baseline("lqr", dt=0.01), s, "BodyVelocity", out_dir=tmp_path / "r", progress=False,
                  scenario_ids=["a"])
    assert "backend_model" not in an
    tables = lb.build_tables(lb.load_results(tmp_path / "r"), reps=50)
    (t,) = [t for t in tables if t.backend == "mujoco"]
    assert len(t.backend_models) == 1 and '"n_rollers": 24' in t.backend_models[0]
    (a,) = [t for t in tables if t.backend == "analytic"]
    assert a.backend_models == ("not recorded",)
