"""``cmd-bench demo``: the LQR balancing rollout on the nonlinear model, and its report.

Known answers: the LQR stabilises the upright equilibrium; and the cost realised on the sampled
closed loop, plus the cost-to-go left at the end, converges to the Riccati prediction
``x0' P x0`` as the control period goes to zero -- at first order, the signature of the
zero-order hold (RK4's own error is O(dt^4)).
"""

from __future__ import annotations

import os

import numpy as np
import pytest

from cmd_env import demo
from cmd_env.model import CMDParams


def _gap(sim) -> float:
    return (sim["j_real"] + sim["j_tail"] - sim["j_pred"]) / sim["j_pred"]


@pytest.mark.parametrize("preset", ["paper", "prototype"])
def test_lqr_cost_converges_to_riccati_prediction_at_first_order(preset):
    params = CMDParams.preset(preset)
    coarse = demo.simulate(params, tilt=1e-3, duration=2.0, dt=1e-3)
    fine = demo.simulate(params, tilt=1e-3, duration=2.0, dt=5e-4)
    g1, g2 = _gap(coarse), _gap(fine)
    assert abs(g1) < 0.02 and abs(g2) < 0.01, (g1, g2)
    assert 1.7 < g1 / g2 < 2.3, (g1, g2)  # halving dt halves the gap


def test_demo_writes_report_and_balances(tmp_path, capsys):
    out = tmp_path / "sub" / "demo.md"
    (tmp_path / "sub").mkdir()
    out.write_text("stale")
    assert demo.main(["--out", str(out)]) == 0
    text = out.read_text()
    assert "stale" not in text
    assert os.listdir(out.parent) == ["demo.md"]  # no temp file left behind
    umask = os.umask(0)
    os.umask(umask)
    assert out.stat().st_mode & 0o777 == 0o666 & ~umask  # not mkstemp's private 0600
    printed = capsys.readouterr().out
    assert text.strip() in printed
    rows = [ln for ln in text.splitlines() if ln.startswith("| ") and ln[2].isdigit()]
    assert [int(r.split("|")[1]) for r in rows] == [0, 1, 2, 3, 4, 5]
    theta = [float(r.split("|")[2]) for r in rows]
    assert theta[0] == pytest.approx(0.05)
    assert abs(theta[-1]) < 1e-3  # balanced: tilt reduced by more than 50x in 5 s
    assert "within tau_max" in text


def test_rollout_state_converges_and_torques_respect_limit():
    params = CMDParams.paper()
    sim = demo.simulate(params, tilt=0.05, duration=5.0, dt=1e-3)
    x = sim["traj"]["x"]
    assert x.shape == (5001, 8)
    assert np.all(np.isfinite(x))
    assert np.max(np.abs(x[-1])) < 1e-3
    assert np.max(np.abs(sim["traj"]["tau"])) <= params.tau_max
    closed = np.linalg.eigvals(sim["A"] - sim["B"] @ sim["K"])
    assert np.max(closed.real) < 0


@pytest.mark.parametrize(
    "args, fragment",
    [
        (["--tilt", "nan"], "--tilt"),
        (["--tilt", "0.7"], "|tilt| < 0.5"),
        (["--dt", "0"], "> 0"),
        (["--duration", "-1"], "> 0"),
        (["--duration", "1e4", "--dt", "1e-3"], "allowed 1 to 1000000"),
        (["--duration", "1e-5", "--dt", "1e-3"], "allowed 1 to 1000000"),
    ],
)
def test_demo_rejects_bad_arguments(args, fragment, capsys):
    with pytest.raises(SystemExit) as info:
        demo.main([*args, "--out", "-"])
    assert info.value.code == 2
    assert fragment in capsys.readouterr().err


def test_unknown_preset_is_a_one_line_error_through_the_cli(capsys):
    from cmd_env import cli

    assert cli.run_command("balance-demo", ["--preset", "papr", "--out", "-"]) == 1
    err = capsys.readouterr().err
    assert "cmd-bench balance-demo: error: invalid parameter preset='papr'" in err
    assert "paper" in err and "prototype" in err
