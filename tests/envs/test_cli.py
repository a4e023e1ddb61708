"""``cmd-bench envs`` (cmd_env.envs.cli): list, info and a short run."""

from __future__ import annotations

from cmd_env.envs.cli import main


def test_list_info_run(capsys, tmp_path):
    assert main(["list"]) == 0
    lines = capsys.readouterr().out.strip().splitlines()
    assert len(lines) == 15 and lines[0].startswith("cmd_env/Balance-v0")
    # the episode length in seconds (and in steps at the default 10 ms), not a max_episode_steps=None
    assert "episode 10 s = 1000 steps at dt = 0.01 s" in lines[0] and "None" not in "".join(lines)
    assert any(ln.startswith("cmd_env/Trajectory-MuJoCo-v0") and "episode 20 s = 2000 steps" in ln for ln in lines)
    assert main(["info", "cmd_env/Position-v0"]) == 0
    out = capsys.readouterr().out
    assert "`e_x_body`" in out and "torque mode" in out
    path = tmp_path / "run.mp4"
    assert main(["run", "cmd_env/Balance-v0", "--steps", "15", "--record", str(path)]) == 0
    out = capsys.readouterr().out
    assert "15 steps" in out and "violation rate" in out
    assert path.stat().st_size > 0


import pytest  # noqa: E402

from cmd_env.envs.cli import closest_id  # noqa: E402


@pytest.mark.parametrize(
    "cmd, env_id, suggestion",
    [
        ("info", "cmd_env/BodyVelocty-v0", "cmd_env/BodyVelocity-v0"),  # typo
        ("info", "BodyVelocity-v0", "cmd_env/BodyVelocity-v0"),  # namespace left out
        ("run", "Position-MuJoCo-v0", "cmd_env/Position-MuJoCo-v0"),
        ("run", "cmd_env/trajectory-v0", "cmd_env/Trajectory-v0"),  # case
    ],
)
def test_unknown_id_is_one_line_with_the_closest_id(cmd, env_id, suggestion, capsys):
    assert main([cmd, env_id]) == 2
    cap = capsys.readouterr()
    assert cap.err.count("\n") == 1 and "Traceback" not in cap.err
    assert f"unknown env ID {env_id!r}; did you mean {suggestion}?" in cap.err
    assert cap.out == ""


def test_unrelated_id_gives_no_wrong_hint():
    ids = ["cmd_env/Balance-v0", "cmd_env/Position-v0"]
    assert closest_id("CartPole-v1", ids) is None
    assert closest_id("Balance-v0", ids) == "cmd_env/Balance-v0"


@pytest.mark.parametrize("steps", ["-5", "0", "1.5", "10000001"])
def test_run_rejects_bad_step_counts(steps, capsys):
    with pytest.raises(SystemExit) as info:
        main(["run", "cmd_env/Balance-v0", "--steps", steps])
    assert info.value.code == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "--steps" in err and "usage:" not in err
