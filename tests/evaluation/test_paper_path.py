"""The harness path equals the paper path: the inertial-velocity baseline, run through the env's
observation at 1 ms on the analytic backend, reproduces check-paper's Fig 7 RMS
(baselines.scenarios.run_scenario, its own closed loop on cmd_env.model.rk4_step)."""

import pytest

from cmd_env.evaluation import baseline, evaluate
from cmd_env.evaluation.suites import Scenario, Suite, TaskSuite


def _fig7_suite():
    from baselines.scenarios import load_scenarios

    s = load_scenarios()["fig7"]
    g = s["gains"]
    scen = Scenario(id="fig7", task="InertialVelocity", duration=float(s["t_end"]), seed=0,
                    reference=((0.0, *s["reference"]),), init_p=(0, 0, 0, 0), init_v=(0, 0, 0, 0),
                    env={"substeps": 1, "init_theta_p": 0.0, "init_velocity": 0.0,
                         "constraints": {"theta_bar_p": g["theta_bar_p"], "w_bar_1": g["v_bar_xf"],
                                         "w_bar_2": g["w_bar_2"]}},
                    window=tuple(s["rms_window"]))
    return Suite(name="fig7", version=1, hash="-", grid_dt=0.001,
                 tasks={"InertialVelocity": TaskSuite("InertialVelocity", (0.5, 0.5, 2.0), (scen,))})


@pytest.mark.slow
def test_fig7_rms_through_the_harness_equals_check_paper():
    from baselines.scenarios import run_scenario

    _, paper, _ = run_scenario("fig7")
    r = evaluate(baseline("backstepping"), _fig7_suite(), "InertialVelocity",
                 progress=False)
    m = r["scenarios"][0]["metrics"]
    assert not m["fell"]
    assert m["planar_rms_pct"] == pytest.approx(paper["rms velocity error % (per-axis ref)"], rel=1e-6)
