"""``cmd-bench envs`` (cmd_env.envs.cli): list, info and a short run."""

from __future__ import annotations

from cmd_env.envs.cli import main


def test_list_info_run(capsys, tmp_path):
    assert main(["list"]) == 0
    lines = capsys.readouterr().out.strip().splitlines()
    assert len(lines) == 15 and lines[0].startswith("cmd_env/Balance-v0")
    assert main(["info", "cmd_env/Position-v0"]) == 0
    out = capsys.readouterr().out
    assert "`e_x_body`" in out and "torque mode" in out
    path = tmp_path / "run.mp4"
    assert main(["run", "cmd_env/Balance-v0", "--steps", "15", "--record", str(path)]) == 0
    out = capsys.readouterr().out
    assert "15 steps" in out and "violation rate" in out
    assert path.stat().st_size > 0
