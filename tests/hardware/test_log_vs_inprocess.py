"""The adapter's log, scored by ``cmd-bench eval --log`` (the real CLI, a subprocess), against an
in-process evaluation of the same entry on the same scenario (``cmd_env.evaluation.runner.
run_scenario``, the harness's own loop).

Setting: the exported backstepping body-velocity controller (dt = 5 ms) on a BodyVelocity
scenario (at rest, then 0.3 m/s forward, then forward + sideways + turning, then stop), once in
process (exact state, no delay) and once through the adapter at 200 Hz against the simulated
robot over loopback UDP with no noise, no bias, no quantisation and no loss
(``noise_free.yaml`` below). The log is scored on the standard suite's BodyVelocity grid and
tracking scale, exactly as a robot's log would be.

What may differ, and the tolerances (docs/hardware.md, "Log vs in-process"):

* **the loop delay**: the adapter's and the robot's clocks are independent, so the command
  computed from the sensor packet of time t reaches the physics between 0 and 1 period (5 ms)
  later, depending on the phase of the two loops, where the in-process loop applies it at once.
  The test brackets this: it evaluates the entry in process twice, without delay and with the
  env's one-period actuator delay (``robustness.action_delay: 1``); each metric of the log
  must lie between the two (the phase is constant within a run) widened by the margins below.
* **the state estimate** (the margins): the controller sees the estimator's pitch (a
  complementary filter whose accelerometer tilt is corrected for the axle's acceleration, not
  for the pendulum's own tangential acceleration) and odometry velocities, not the true state;
  the log records the robot's true state (``# state: truth``), which is the newest truth packet
  at each tick. Margins: 3 % (relative) on tracking RMS per axis and effort RMS; 0.03 on the
  peak lean ratio theta_p / theta_bar_p (a lean error of ~0.01 rad during accelerations) and
  on the peak torque ratio.
* Exact: both fall or neither does; ``within_bounds_frac`` within 0.005 (one sample in 200 on
  the 10 ms grid may cross a bound a period earlier or later).

The scorer itself is exact: the in-process run's own samples written as a log score the same
metrics to 1e-9 (the last test).
"""

import json
import subprocess
import sys

import numpy as np
import pytest

SCHEDULE = [(0.0, (0.0, 0.0, 0.0)), (1.0, (0.0, 0.3, 0.0)), (4.0, (0.2, 0.3, 0.5)), (7.0, (0.0, 0.0, 0.0))]
DURATION = 10.0
NOISE_FREE = """sim_robot:
  gyro_noise: 0.0
  accel_noise: 0.0
  encoder_rate_noise: 0.0
  gyro_bias: [0.0, 0.0, 0.0]
  accel_bias: [0.0, 0.0, 0.0]
  encoder_cpr: 0
  latency: 0.0
  jitter: 0.0
  loss: 0.0
"""
#: margins around the [no delay, one-period delay] bracket (module docstring)
MARGIN_REL = 0.03
MARGIN_RATIO = 0.03


def _scenario():
    from cmd_env.evaluation.suites import Scenario

    return Scenario(id="hw-log", task="BodyVelocity", duration=DURATION, seed=0,
                    reference=tuple((t, *r) for t, r in SCHEDULE), init_p=(0.0, 0.0, 0.0, 0.0),
                    init_v=(0.0, 0.0, 0.0, 0.0))


def _scenario_delayed(delay, period):
    """The scenario with ``delay`` periods of actuator delay (``robustness.action_delay`` is in
    seconds: ``delay * period``)."""
    import dataclasses

    if not delay:
        return _scenario()
    return dataclasses.replace(_scenario(), env={"robustness": {"action_delay": delay * period}})


def _in_process(bundle, delay=0):
    """The harness's record of the bundle entry on the scenario (``delay`` periods of actuator delay)."""
    from cmd_env.evaluation.entries import bundle_entry
    from cmd_env.evaluation.runner import run_scenario
    from cmd_env.evaluation.suites import load

    suite = load("standard")
    ts = suite.task("BodyVelocity")
    entry = bundle_entry(str(bundle))
    rec, _ = run_scenario(entry, _scenario_delayed(delay, entry.dt), ts.tracking_scale, suite.grid_dt, "analytic")
    return rec["metrics"]


def _score_log_cli(path):
    r = subprocess.run([sys.executable, "-m", "cmd_env.cli", "eval", "--log", str(path), "--suite", "standard"],
                       capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr
    return json.loads(r.stdout)["metrics"]


def figures(m):
    """The compared figures of a record: (name, value, margin, relative?)."""
    out = [(f"tracking_rms[{i}]", v, MARGIN_REL, True) for i, v in enumerate(m["tracking_rms"])]
    out.append(("effort_rms", m["effort_rms"], MARGIN_REL, True))
    out.append(("theta_p ratio", m["constraint_max_ratio"]["theta_p"], MARGIN_RATIO, False))
    out.append(("tau ratio", m["constraint_max_ratio"]["tau"], MARGIN_RATIO, False))
    return out


def bracket_check(log_m, m0, m1):
    """``{name: (log, no delay, one-period delay, inside?)}`` (module docstring)."""
    out = {}
    for (name, v, margin, rel), (_, a, _, _), (_, b, _, _) in zip(figures(log_m), figures(m0), figures(m1)):
        lo, hi = min(a, b), max(a, b)
        lo, hi = (lo * (1 - margin), hi * (1 + margin)) if rel else (lo - margin, hi + margin)
        out[name] = (v, a, b, bool(lo <= v <= hi))
    return out


@pytest.mark.slow
def test_adapter_log_scores_like_the_in_process_run(tmp_path, sim_robot, bs_bundle_200, hw):
    cfg = tmp_path / "noise_free.yaml"
    cfg.write_text(NOISE_FREE)
    robot = sim_robot("--rate", "200", "--config", str(cfg))
    # one period more than the scenario: the row of period k is written at tick k + 1
    ad, s = hw.run_adapter(bs_bundle_200, robot.address, DURATION + 0.005, SCHEDULE)
    sim = robot.finish()
    assert s["latched"] is None and not sim["fell_while_running"]
    assert sim["sensor_lost"] == 0 and sim["commands_lost"] == 0
    log = tmp_path / "run.csv"
    ad.write_log(log)
    log_m = _score_log_cli(log)
    m0, m1 = _in_process(bs_bundle_200, 0), _in_process(bs_bundle_200, 1)
    assert log_m["duration"] == m0["duration"] == m1["duration"] == DURATION
    d = bracket_check(log_m, m0, m1)
    print("log vs in-process (log, no delay, 1-period delay, inside):", json.dumps(d))
    assert log_m["fell"] is m0["fell"] is m1["fell"] is False
    assert abs(log_m["within_bounds_frac"] - m0["within_bounds_frac"]) <= 0.005
    assert all(inside for *_, inside in d.values()), d


def test_the_log_scorer_reproduces_the_harness_on_the_same_samples(tmp_path, bs_bundle_200):
    """The in-process run's own trajectory written in the log format (``write_log``) scores the
    harness's metrics to 1e-9: the log path adds no error of its own."""
    import gymnasium as gym

    import cmd_env.envs  # noqa: F401
    from cmd_env.evaluation.entries import bundle_policy
    from cmd_env.evaluation.log import score_log, write_log
    from cmd_env.evaluation.runner import make_env

    sc = _scenario()
    dt = 0.005
    env = make_env("BodyVelocity", "analytic", dt, sc.duration)
    pol = bundle_policy(env, str(bs_bundle_200))
    obs, _ = env.reset(seed=sc.seed, options=sc.reset_options())
    pol.reset()
    t, P, V, R, T = [], [], [], [], []
    while True:
        a, _ = pol.predict(obs, deterministic=True)
        obs, _, term, trunc, info = env.step(np.asarray(a))
        t.append(info["t"])
        P.append(info["p"])
        V.append(info["v"])
        R.append(info["reference"])
        T.append(info["tau"])
        if term or trunc:
            break
    env.close()
    log = write_log(tmp_path / "inproc.csv", "BodyVelocity", dt, t, P, V, R, T)
    got = score_log(log)["metrics"]
    want = _in_process(bs_bundle_200)
    for k in ("tracking_rms", "effort_rms", "tracking_score", "itae", "smoothness_rms"):
        np.testing.assert_allclose(got[k], want[k], rtol=1e-9, atol=1e-12, err_msg=k)
    for c in ("theta_p", "tau", "v_x_dot", "phi_ddot"):
        np.testing.assert_allclose(got["constraint_max_ratio"][c], want["constraint_max_ratio"][c], rtol=1e-9,
                                   atol=1e-12, err_msg=c)
    del gym
