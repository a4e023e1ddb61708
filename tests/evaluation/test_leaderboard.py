"""The leaderboard regenerated from checked-in synthetic result files.

tests/evaluation/data/results/ is written by tests/evaluation/data/make_results.py (4 scenarios
per file; task BodyVelocity; suites ``standard`` v1 and ``robustness`` v2). The expected
markdown and CSV beside it were checked BY HAND against these derivations:

* IQM of 4 cells drops one from each end: the mean of the middle two. Tracking scores
  ``[0.1, 0.1, 0.1, 0.5]`` (backstepping, analytic) -> IQM 0.1, mean 0.2; ``[0.2, 0.2, 0.2,
  1.0]`` (backstepping, MuJoCo) -> IQM 0.2, mean 0.4; constant vectors -> that constant.
* CIs (one run: bootstrap over scenarios, 2000 replications). A constant vector (and ppo, whose
  two runs are identical: resampling runs changes nothing) gives a zero-width CI. For
  ``[a, a, a, b]`` the number k of b's in a resample is Binomial(4, 1/4): P(k=0) = 0.316,
  P(k>=3) = 0.051, P(k=4) = 0.004. The 2.5 % point lies in k=0 and the 97.5 % point in k=3
  (expected 102 of 2000 resamples with k>=3, 8 with k=4; the 97.5 % point needs >= 51 and
  < 50 respectively, 5 sigma and 15 sigma away), so mean CI = [a, (a+3b)/4] = [0.1, 0.4] and
  [0.2, 0.8]; IQM (middle two of the sorted resample) is a for k<=1 (P = 0.74) and b for
  k>=3: IQM CI = [a, b] = [0.1, 0.5] and [0.2, 1.0].
* within bounds = mean of the per-scenario fractions: (1+1+1+0.9)/4 = 0.975; (3 + 0.9996)/4 =
  0.9999 -> ">0.999" (never rounded up to 1.00); lqr robustness (3 + 0.5)/4 = 0.875.
* worst violation = max of the per-scenario values (1.2, 1.5, 0.8, 1.01, 0.9, 0.95, 0.9, 2.0).
* falls = count of ``fell`` / (runs x scenarios): lqr analytic 1/4, MuJoCo 2/4, ppo 0/8.
* P(better than backstepping), lower is better, one run each: per scenario 1 / 0 / 0.5 for
  lower / higher / equal, averaged. lqr 0.2 vs [0.1, 0.1, 0.1, 0.5] -> (0+0+0+1)/4 = 0.25; MuJoCo
  lqr 0.3 vs [0.2, 0.2, 0.2, 1.0] -> 0.25; ppo 0.05 and residual 0.15 beat every scenario ->
  1.00; backstepping vs itself 0.5.
* fidelity gap = MuJoCo IQM / analytic IQM: backstepping 0.2 / 0.1 = 2.00, lqr 0.3 / 0.2 = 1.50,
  residual (no analytic result) "-".
* ranking (fall rate, then IQM): analytic ppo 0.05 < backstepping 0.1 < lqr 0.2; MuJoCo residual 0.15 <
  backstepping 0.2 < lqr 0.3. Tables: suite ``standard`` first, then by task, analytic before
  MuJoCo. The robustness table: mean tracking score per ``m_p_scale`` value (one scenario each).
* header lines: suite name, version, the first 12 hex digits of the suite hash, the sorted
  commits of the table's files (ppo's file is from ``def5678``).
"""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import numpy as np
import pytest

from cmd_env.errors import CMDError
from cmd_env.evaluation import leaderboard as lb

DATA = Path(__file__).resolve().parent / "data"
RESULTS = DATA / "results"
BS = "backstepping--standard--BodyVelocity--analytic"


def _run(tmp_path, *extra, results=RESULTS):
    out = tmp_path / "leaderboard.md"
    argv = ["--results", str(results), "--out", str(out),
            "--figures", str(tmp_path / "figures" / "leaderboard"), "--quiet", *extra]
    return lb.main(argv), out


def test_regenerates_the_expected_leaderboard_byte_for_byte(tmp_path):
    code, out = _run(tmp_path, "--no-plots")
    assert code == 0
    assert out.read_bytes() == (DATA / "expected_leaderboard.md").read_bytes()
    assert out.with_suffix(".csv").read_bytes() == (DATA / "expected_leaderboard.csv").read_bytes()
    assert not (tmp_path / "figures").exists()  # --no-plots


def test_figures_are_written_and_every_markdown_link_resolves(tmp_path):
    """(200 bootstrap replications: the figures' numbers are not what is checked here.)"""
    import re

    out = tmp_path / "leaderboard.md"
    w = lb.write_leaderboard(RESULTS, out, tmp_path / "figures" / "leaderboard", reps=200)
    links = re.findall(r"\]\(([^)]+\.png)\)", out.read_text())
    # 3 tables x (bars + profile) + 1 robustness curve + 1 trajectory group (bv-a)
    assert len(links) == 8
    for link in links:
        png = out.parent / link
        assert png.is_file(), link
        assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    written = sorted(p.name for p in (tmp_path / "figures" / "leaderboard").iterdir())
    assert written == sorted(Path(link).name for link in links) == sorted(p.name for p in w.figures)


def test_trajectory_groups_follow_the_npz_convention():
    from cmd_env.evaluation.plots import trajectory_groups

    # keys bv-a/t, bv-a/theta_p, bv-a/tau, bv-a/meta/ignored: one group with a time axis
    assert trajectory_groups(RESULTS / BS / "trajectories.npz") == ("bv-a",)


def test_loaded_matrices_are_runs_by_sorted_scenarios():
    r = lb.load_result(RESULTS / "ppo--standard--BodyVelocity--analytic" / "result.json")
    assert (r.entry, r.kind, r.task, r.backend, r.suite, r.runs) == (
        "ppo", "agent", "BodyVelocity", "analytic", "standard", 2)
    assert r.scenario_ids == ("bv-a", "bv-b", "bv-c", "bv-d")
    assert r.metrics["tracking_score"].shape == (2, 4)
    rb = lb.load_result(RESULTS / "lqr--robustness--BodyVelocity--analytic" / "result.json")
    assert rb.sweeps == tuple(("m_p_scale", v) for v in (0.8, 0.9, 1.1, 1.2))
    np.testing.assert_array_equal(rb.metrics["fell"], [[0.0, 0.0, 0.0, 1.0]])


def test_formatting_known_answers():
    assert [lb.fmt(x) for x in (0.5, 12.0, 100.0, 1234.0, 0.0812345, -0.0, None)] == [
        "0.500", "12.0", "100", "1.23e+03", "0.0812", "0.00", "-"]
    assert lb.fmt(float("inf")) == "inf"
    assert lb.fmt_fraction(0.9996) == ">0.999"
    assert lb.fmt_fraction(1.0) == "1.00"
    assert lb.fmt_fraction(0.9994) == "0.999"


# ------------------------------------------------------------------------------ bad input
def _copy(tmp_path, *names):
    root = tmp_path / "res"
    for n in names:
        shutil.copytree(RESULTS / n, root / n)
    return root


def _edit(root, name, fn):
    p = root / name / "result.json"
    doc = json.loads(p.read_text())
    fn(doc)
    p.write_text(json.dumps(doc))
    return p


@pytest.mark.parametrize(
    "edit, field, words",
    [
        (lambda d: d["scenarios"][2]["metrics"].pop("tracking_score"),
         "scenarios[2].metrics.tracking_score", "missing"),
        (lambda d: d.update(format="cmd-bench-result/0"), "format", "expected"),
        (lambda d: d["scenarios"][1]["metrics"].update(within_bounds_frac=None),
         "scenarios[1].metrics.within_bounds_frac", "null"),
        (lambda d: d["scenarios"][1]["metrics"].update(within_bounds_frac=1.5),
         "scenarios[1].metrics.within_bounds_frac", "[0, 1]"),
        (lambda d: d["scenarios"][0]["metrics"].update(fell="no"),
         "scenarios[0].metrics.fell", "true/false"),
        (lambda d: d["scenarios"][0]["metrics"].update(effort_rms="big"),
         "scenarios[0].metrics.effort_rms", "not a number"),
        (lambda d: d["suite"].pop("hash"), "suite.hash", "missing"),
        (lambda d: d["provenance"].pop("commit"), "provenance.commit", "missing"),
        (lambda d: d.update(scenarios=[]), "scenarios", "empty"),
        (lambda d: d["scenarios"][3].update(run=1), "scenarios", "no scenario"),
        (lambda d: d["scenarios"][3].update(id="bv-a"), "scenarios[3]", "duplicate"),
        (lambda d: d["scenarios"][0].update(sweep={"name": "m_p_scale"}),
         "scenarios[0].sweep.value", "missing"),
    ],
)
def test_malformed_result_files_name_the_file_and_the_field(tmp_path, edit, field, words):
    root = _copy(tmp_path, BS)
    path = _edit(root, BS, edit)
    with pytest.raises(lb.ResultFileError) as exc:
        lb.load_results(root)
    assert exc.value.field == field
    assert exc.value.path == path
    assert str(path) in str(exc.value) and field in str(exc.value) and words in str(exc.value)
    assert isinstance(exc.value, (CMDError, ValueError))


def test_invalid_json_names_the_file(tmp_path):
    root = _copy(tmp_path, BS)
    (root / BS / "result.json").write_text('{"format": ')
    with pytest.raises(lb.ResultFileError, match="not valid JSON") as exc:
        lb.load_results(root)
    assert exc.value.path == root / BS / "result.json"


def test_one_suite_with_two_hashes_is_refused(tmp_path):
    lqr = "lqr--standard--BodyVelocity--analytic"
    root = _copy(tmp_path, BS, lqr)
    _edit(root, lqr, lambda d: d["suite"].update(hash="f" * 64))
    with pytest.raises(lb.ResultFileError, match="re-run the older") as exc:
        lb.load_results(root)
    assert exc.value.field == "suite.hash"


def test_the_same_entry_twice_is_refused(tmp_path):
    root = _copy(tmp_path, BS)
    shutil.copytree(root / BS, root / "copy-of-backstepping")
    with pytest.raises(lb.ResultFileError, match="keep one of them"):
        lb.load_results(root)


def test_entries_of_one_table_must_score_the_same_scenarios(tmp_path):
    lqr = "lqr--standard--BodyVelocity--analytic"
    root = _copy(tmp_path, BS, lqr)
    _edit(root, lqr, lambda d: d["scenarios"][3].update(id="bv-z"))
    with pytest.raises(lb.ResultFileError, match="scenario ids differ"):
        lb.build_tables(lb.load_results(root), reps=100)


def test_falls_rank_before_tracking(tmp_path):
    """Rank is by fall rate first: ppo (IQM 0.05, best tracking) falls in 1 of its 4 scenarios
    and so ranks below backstepping (IQM 0.1, 0 falls) but above lqr (IQM 0.2, 1 of 4 falls: the
    same fall rate, worse IQM); with no falls ppo ranks first (the byte-for-byte test above)."""
    ppo = "ppo--standard--BodyVelocity--analytic"
    lqr = "lqr--standard--BodyVelocity--analytic"
    root = _copy(tmp_path, BS, lqr, ppo)
    _edit(root, ppo, lambda d: [s["metrics"].update(fell=True, fall_time=1.0)
                                for s in d["scenarios"] if s["id"] == d["scenarios"][0]["id"]])
    (t,) = lb.build_tables(lb.load_results(root), reps=100)
    assert [r.entry for r in t.rows] == ["backstepping", "ppo", "lqr"]
    assert [(r.falls, r.episodes) for r in t.rows] == [(0, 4), (2, 8), (1, 4)]


def test_null_cost_counts_as_worst(tmp_path):
    """A non-finite tracking score (null) is +inf: IQM of [0.1, 0.1, 0.1, inf] stays 0.1
    (the inf is trimmed), the mean is inf, and the markdown says so."""
    root = _copy(tmp_path, BS)
    _edit(root, BS, lambda d: d["scenarios"][3]["metrics"].update(tracking_score=None))
    (t,) = lb.build_tables(lb.load_results(root), reps=200)
    (row,) = t.rows
    assert row.iqm.point == pytest.approx(0.1) and row.mean.point == np.inf
    assert row.iqm.high == np.inf
    md = lb.render_markdown([t], lb.Figures(tmp_path, "."), reps=200, seed=0)
    assert "| 0.100 [0.100, inf] | inf [0.100, inf] |" in md


@pytest.mark.parametrize("make", [lambda p: p / "missing", lambda p: p])
def test_no_results_is_one_line_and_a_non_zero_exit(tmp_path, capsys, make):
    code, out = _run(tmp_path, results=make(tmp_path))
    assert code == 1
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "cmd-bench eval" in err and "error" in err
    assert not out.exists()


def test_runs_as_a_cmd_bench_subcommand(tmp_path, capsys):
    """Through the CLI's dispatcher, with the COMMANDS row the lead adds."""
    from cmd_env import cli

    row = {"leaderboard": ("cmd_env.evaluation.leaderboard", "main", "regenerate the leaderboard")}
    assert cli.run_command("leaderboard", ["--results", str(tmp_path)], table=row) == 1
    assert "no result files" in capsys.readouterr().err
    with pytest.raises(SystemExit) as exc:
        cli.run_command("leaderboard", ["--help"], table=row)
    assert exc.value.code == 0
    assert "--no-plots" in capsys.readouterr().out


def test_unreadable_trajectories_file_is_named(tmp_path):
    root = _copy(tmp_path, BS)
    npz = root / BS / "trajectories.npz"
    npz.write_bytes(b"not a zip file")
    with pytest.raises(lb.ResultFileError, match="not a readable .npz") as exc:
        lb.load_results(root)
    assert exc.value.path == npz


# ------------------------------------------------------------------------- compute column
def _with_compute(d, solves=(100, 50, 50, 100), iterations=(250, 50, 100, 200), fallbacks=(0, 1, 0, 2)):
    for rec, s, i, f in zip(d["scenarios"], solves, iterations, fallbacks, strict=True):
        rec["compute"] = {"solves": s, "iterations": i, "iterations_per_solve": i / s, "fallbacks": f,
                          "slack_steps": 0, "cold_retries": 0}


def test_compute_columns_only_where_an_entry_reports_its_compute(tmp_path):
    """Iterations per step = all iterations / all solves over the scenarios: (250 + 50 + 100 +
    200) / (100 + 50 + 50 + 100) = 2.00 (not the mean of the per-scenario ratios, 1.875);
    fallbacks summed (3). An entry without compute shows "-"; a table without any entry that
    reports it has no compute columns (the markdown of such tables is unchanged)."""
    lqr = "lqr--standard--BodyVelocity--analytic"
    mj = "lqr--standard--BodyVelocity--mujoco"
    root = _copy(tmp_path, BS, lqr, mj)
    _edit(root, lqr, _with_compute)
    tables = lb.build_tables(lb.load_results(root), reps=100)
    ana = next(t for t in tables if t.backend == "analytic")
    rows = {r.entry: r for r in ana.rows}
    assert rows["lqr"].iterations_per_step == pytest.approx(2.0) and rows["lqr"].fallbacks == 3
    assert rows["backstepping"].iterations_per_step is None and rows["backstepping"].fallbacks is None
    code, out = _run(tmp_path, "--no-plots", results=root)
    assert code == 0
    md = out.read_text()
    analytic_part, mujoco_part = md.split("## BodyVelocity · mujoco")
    assert "| solver iterations / step | fallbacks |" in analytic_part
    assert "| solver iterations / step |" not in mujoco_part
    line = next(s for s in analytic_part.splitlines() if s.startswith("| ") and "`lqr`" in s)
    assert line.endswith("| 2.00 | 3 |")
    line = next(s for s in analytic_part.splitlines() if s.startswith("| ") and "`backstepping`" in s)
    assert line.endswith("| - | - |")
    csv_rows = out.with_suffix(".csv").read_text().splitlines()
    assert csv_rows[0].endswith(",solver_iterations_per_step,solver_fallbacks")
    assert next(r for r in csv_rows if ",analytic," in r and ",lqr," in r).endswith(",2.00000,3")
    # ms per step come only from the untracked timings.json, into the untracked timings folder
    assert not (tmp_path / "timings").exists()  # (no timings.json beside these result files)
    (root / lqr / "timings.json").write_text(json.dumps(
        [{"id": s, "solve_ms_median": m, "solve_ms_p99": p, "period_ms": 20.0, "load_1min": 1.5}
         for s, m, p in (("bv-a", 4.0, 9.0), ("bv-b", 5.0, 30.0), ("bv-c", 6.0, 12.0), ("bv-d", 7.0, 8.0))]))
    code, out2 = _run(tmp_path, "--no-plots", results=root)
    assert code == 0 and out2.read_bytes() == md.encode()  # the checked-in table ignores timings
    timing = (tmp_path / "timings" / "leaderboard-compute.md").read_text()
    assert "| standard | BodyVelocity | analytic | `lqr` | 20 | 5.5 | 30.0 | no | 2.00 | 1.5-1.5 |" in timing


def test_compute_in_some_records_only_is_refused(tmp_path):
    root = _copy(tmp_path, BS)
    path = _edit(root, BS, lambda d: (_with_compute(d), d["scenarios"][2].pop("compute")))
    with pytest.raises(lb.ResultFileError, match="in every scenario or in none") as exc:
        lb.load_results(root)
    assert exc.value.path == path and exc.value.field == "scenarios[2].compute"
    _edit(root, BS, lambda d: (_with_compute(d), d["scenarios"][1]["compute"].update(iterations=-1)))
    with pytest.raises(lb.ResultFileError, match="integer >= 0") as exc:
        lb.load_results(root)
    assert exc.value.field == "scenarios[1].compute.iterations"
