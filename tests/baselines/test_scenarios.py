"""The paper-figure scenarios (configs/baselines/figures.yaml) and the report hooks."""

import math

import pytest

from baselines.scenarios import build, load_scenarios, run_scenario
from cmd_env.errors import ParameterError


def test_scenarios_build_with_caption_constraints():
    sc = load_scenarios()
    assert set(sc) == {"fig5", "fig6", "fig7", "fig8", "fig11", "fig12"}
    c5, _ = build("fig5")
    assert (c5.gains.theta_bar_p, c5.gains.w_bar_1, c5.gains.w_bar_2) == (0.6, 2.0, 4.0)
    c7, _ = build("fig7")
    assert (c7.gains.theta_bar_p, c7.gains.v_bar_xf, c7.gains.w_bar_2) == (0.4, 2.0, 4.0)
    c11, s11 = build("fig11")
    assert c11.gains.v_bar == 1.0 and c11.inner.gains.theta_bar_p == 0.6
    assert s11["reference"][2] == pytest.approx(2 * math.pi)
    with pytest.raises(ParameterError):
        build("fig9")


@pytest.mark.slow
def test_fig7_rms_within_band_of_paper():
    """Fig 7: the steady-state limit cycle's RMS velocity error is within +-1.5 points of the
    paper's 4.1 %, and all constraints hold."""
    _, m, _ = run_scenario("fig7")
    assert 2.6 <= m["rms velocity error %"] <= 5.6
    assert m["max |theta_pr|/theta_bar"] < 1 and m["max |w1 - phidot vy|/v_bar_xf"] < 1
    assert m["max |w2|/w_bar_2"] < 1
    assert abs(m["final phi_dot"] - 6.0) < 0.02


@pytest.mark.slow
def test_report_rows_and_figures(tmp_path):
    from cmd_env.reports.baseline_figures import make_figures, paper_check_rows

    paths = make_figures(tmp_path)
    assert set(paths) == {"fig5", "fig6", "fig7", "fig8", "fig11", "fig12"}
    for p in paths.values():
        with open(p, "rb") as f:
            assert f.read(8) == b"\x89PNG\r\n\x1a\n"
    rows = paper_check_rows()
    assert all(len(r) == 3 and all(isinstance(x, str) for x in r) for r in rows)
    assert rows[-1][1] == "0 / 0"
