"""``cmd-bench demo``: the baselines through the harness on the smoke suite, and the leaderboard."""

from cmd_env import cli


def test_demo_prints_a_leaderboard_of_both_baselines(tmp_path, capsys):
    assert cli.run_command("demo", ["--tasks", "BodyVelocity", "--out", str(tmp_path)]) == 0
    out = capsys.readouterr().out
    assert "## BodyVelocity · analytic · suite smoke" in out
    assert "`backstepping`" in out and "`lqr`" in out
    assert (tmp_path / "runs" / "lqr--smoke--BodyVelocity--analytic" / "result.json").exists()
    assert "Figures: " not in out and not (tmp_path / "figures").exists()  # none drawn, none linked
    assert cli.run_command("demo", ["--tasks", "Bodyvelocity", "--out", str(tmp_path)]) == 1
