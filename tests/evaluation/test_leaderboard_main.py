"""The checked-in leaderboard is what the checked-in result files give: regenerating
``results/leaderboard.md`` (+ CSV) from ``results/runs/`` reproduces it byte for byte, and it has
the baselines on every task they apply to, on both backends."""

from pathlib import Path

from cmd_env.evaluation.entries import SUPPORTED
from cmd_env.evaluation.leaderboard import write_leaderboard

ROOT = Path(__file__).resolve().parents[2]
RESULTS = ROOT / "results"


def test_checked_in_leaderboard_regenerates_byte_for_byte(tmp_path):
    out = tmp_path / "leaderboard.md"
    write_leaderboard(RESULTS / "runs", out, tmp_path / "figures" / "leaderboard", plots=False)
    assert out.read_bytes() == (RESULTS / "leaderboard.md").read_bytes()
    assert out.with_suffix(".csv").read_bytes() == (RESULTS / "leaderboard.csv").read_bytes()


def test_main_has_every_baseline_on_every_task_and_backend():
    runs = {p.name for p in (RESULTS / "runs").iterdir() if (p / "result.json").is_file()}
    for kind, tasks in SUPPORTED.items():
        for task in tasks:
            for backend in ("analytic", "mujoco"):
                assert f"{kind}--standard--{task}--{backend}" in runs
