"""Checked-in reports are deterministic (issue #9): no timings, no commit ids, no round-off noise.

Known answers for the formatting rules, a demo report that must not change when the exact-zero
channels carry different round-off (the defect: ``v_x = -3.074e-18`` in one run, another value
in the next), and partial ``check-paper`` / ``figures`` runs that leave the checked-in files
alone.
"""

from __future__ import annotations

import shutil
import subprocess

import numpy as np
import pytest

from cmd_env import repo_root
from cmd_env.reports import formatting as F

TRACKED_REPORTS = ("results/demo.md", "results/paper_checks.md", "results/figures/figure_numbers.md")


def test_formatting_rules():
    assert F.sig(-3.074e-18) == "0" and F.sig(7.31e-17) == "0" and F.sig(-0.0) == "0"
    assert F.sig(0.005689123) == "0.005689" and F.sig(-8.03212, 4) == "-8.032"
    assert F.sci(-3.074e-18) == "0" and F.sci(-1.19137e-3) == "-1.191e-03"
    assert F.sci(2.5e-12) == "+2.500e-12"  # just above the tolerance: kept
    assert F.small(4.4e-15) == "< 1e-12" and F.small(3.2e-9) == "3.2e-09"
    assert F.complex_sig(complex(-0.04492, 7.842)) == "-0.04492+7.842j"
    assert F.complex_sig(complex(1e-17, -1e-15)) == "0"


def test_demo_report_is_independent_of_round_off(monkeypatch):
    from cmd_env import demo
    from cmd_env.model import CMDParams

    params = CMDParams.paper()
    sim = demo.simulate(params, tilt=0.05, duration=1.0, dt=1e-3)
    text = demo.report(params, sim, 0.05, 1.0, 1e-3)
    x = sim["traj"]["x"]
    assert np.max(np.abs(x[:, 4])) < 1e-12 and np.max(np.abs(x[:, 6])) < 1e-12  # exact zeros
    rng = np.random.default_rng(0)
    noisy = dict(sim, traj=dict(sim["traj"], x=x.copy()))
    for k in (0, 1, 2, 4, 6):  # x, y, phi, v_x, phi_dot are zero up to round-off
        noisy["traj"]["x"][:, k] += rng.normal(scale=1e-17, size=len(x))
    assert demo.report(params, noisy, 0.05, 1.0, 1e-3) == text
    assert "commit" not in text and "e-18" not in text and "e-19" not in text
    row = next(ln for ln in text.splitlines() if ln.startswith("| 1 |"))
    assert row.split("|")[3].strip() == "0"  # v_x


def test_demo_default_report_has_no_timing_and_side_file_has_it(tmp_path, monkeypatch, capsys):
    from cmd_env import demo

    monkeypatch.setenv("CMD_BENCH_ROOT", str(tmp_path))
    assert demo.main(["--duration", "1"]) == 0
    first = (tmp_path / "results" / "demo.md").read_bytes()
    side = (tmp_path / "results" / "timings" / "demo.txt").read_text()
    assert "wall time:" in side and "commit:" in side
    assert demo.main(["--duration", "1"]) == 0
    assert (tmp_path / "results" / "demo.md").read_bytes() == first
    assert b"finished in" not in first and b"commit" not in first


def test_partial_check_paper_never_overwrites_the_complete_report(tmp_path, monkeypatch, capsys):
    from cmd_env.reports.paper_checks import default_out, main

    monkeypatch.setenv("CMD_BENCH_ROOT", str(tmp_path))
    res = tmp_path / "results"
    assert default_out(("paper", "prototype"), True) == res / "paper_checks.md"
    assert default_out(("paper",), True) == res / "paper_checks-paper.md"
    assert default_out(("paper", "prototype"), False) == res / "paper_checks-paper-prototype-no-baselines.md"
    assert main(["--preset", "paper", "--no-baselines"]) == 0
    assert not (res / "paper_checks.md").exists()
    text = (res / "paper_checks-paper-no-baselines.md").read_text()
    assert "Kalman rank (torque inputs): **8**" in text
    assert "r = (3, 3, 0), k* = (2, 2, 2, 0), n_lambda = 6" in text
    assert "## Preset `prototype`" not in text and "presets: paper;" in text
    # no timing and no round-off in the report; the timing is in the side file
    assert "us per solve" not in text and "commit" not in text
    assert "e-15" not in text and "e-16" not in text and "e-17" not in text and "e-18" not in text
    assert "max |model - (75)| over |z4| <= 1.2: < 1e-12" in text
    side = (res / "timings" / "paper_checks-paper.txt").read_text()
    assert "us per solve" in side


def test_figures_subset_leaves_the_numbers_file_alone(tmp_path, capsys):
    from cmd_env.reports.figures import NUMBERS_FILE, main, numbers_text

    (tmp_path / NUMBERS_FILE).write_text("checked in\n")
    assert main(["--only", "fig4", "--out", str(tmp_path)]) == 0
    assert (tmp_path / NUMBERS_FILE).read_text() == "checked in\n"
    assert (tmp_path / "fig4_A_ss_section.png").stat().st_size > 0
    assert "figures: [1/1] fig4" in capsys.readouterr().err
    rows = [("Fig 3: q", "< 1e-12", "0 (linear)")]
    assert numbers_text(rows) == numbers_text(rows)
    assert "commit" not in numbers_text(rows)


def _git(*args):
    root = repo_root()
    if shutil.which("git") is None or not (root / ".git").exists():
        pytest.skip("not a git checkout")
    return subprocess.run(["git", *args], cwd=root, capture_output=True, text=True, timeout=30)


def test_tracked_and_ignored_files_are_consistent():
    """No tracked file is named by .gitignore; the reports are tracked; the side files and
    partial reports are ignored."""
    r = _git("ls-files", "-ci", "--exclude-standard")
    assert r.returncode == 0 and r.stdout.strip() == "", r.stdout
    tracked = set(_git("ls-files", *TRACKED_REPORTS).stdout.split())
    assert tracked == set(TRACKED_REPORTS)
    for path in ("results/timings/demo.txt", "results/paper_checks-paper.md",
                 "results/videos/x.mp4"):
        assert _git("check-ignore", "-q", "--no-index", path).returncode == 0, path


def test_tracked_reports_carry_no_commit_or_timing():
    for rel in TRACKED_REPORTS:
        text = (repo_root() / rel).read_text()
        assert "commit `" not in text, rel
        assert " us per solve" not in text and "finished in" not in text, rel
