"""The cmd-bench command line: help, dispatch table, unknown commands, unavailable commands."""

from __future__ import annotations

import importlib.util
import os
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

from cmd_env import cli

HEAVY = ("sympy", "mujoco", "torch", "gymnasium", "stable_baselines3", "matplotlib", "control")


def run_cli(*args, timeout=120):
    return subprocess.run(
        [sys.executable, "-m", "cmd_env.cli", *args],
        capture_output=True,
        text=True,
        timeout=timeout,
    )


def console_script() -> Path:
    return Path(sys.executable).with_name("cmd-bench")


def test_help_lists_every_subcommand():
    proc = run_cli("--help")
    assert proc.returncode == 0, proc.stderr
    for name, (_, _, help_text) in cli.COMMANDS.items():
        assert name in proc.stdout
        assert help_text in proc.stdout
    for expected in ("demo", "figures", "check-paper", "render", "bench"):
        assert expected in cli.COMMANDS


def test_console_script_is_installed_and_answers_help():
    script = console_script()
    assert script.exists(), f"{script} missing: install the project with `make venv`"
    proc = subprocess.run([str(script), "--help"], capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr
    assert "demo" in proc.stdout and "check-paper" in proc.stdout


def test_no_command_prints_usage_and_fails():
    proc = run_cli()
    assert proc.returncode == 2
    assert "usage: cmd-bench" in proc.stderr


def test_version():
    from cmd_env import __version__

    proc = run_cli("--version")
    assert proc.returncode == 0
    assert __version__ in proc.stdout


@pytest.mark.parametrize(
    "typo, suggestion",
    [("dmeo", "demo"), ("figure", "figures"), ("checkpaper", "check-paper"), ("bnech", "bench")],
)
def test_unknown_command_suggests_closest(typo, suggestion):
    proc = run_cli(typo)
    assert proc.returncode == 2
    assert f"unknown command '{typo}'" in proc.stderr
    assert f"Did you mean '{suggestion}'" in proc.stderr
    assert "Traceback" not in proc.stderr


def test_unknown_command_without_close_match():
    proc = run_cli("zzzzzz")
    assert proc.returncode == 2
    assert "unknown command 'zzzzzz'" in proc.stderr
    assert "Did you mean" not in proc.stderr


def test_subcommand_help_is_answered_by_the_subcommand():
    proc = run_cli("demo", "--help")
    assert proc.returncode == 0, proc.stderr
    assert "usage: cmd-bench demo" in proc.stdout
    assert "--suite" in proc.stdout
    proc = run_cli("balance-demo", "--help")
    assert proc.returncode == 0, proc.stderr
    assert "usage: cmd-bench balance-demo" in proc.stdout and "--tilt" in proc.stdout


def test_table_entries_resolve_when_their_module_exists():
    """Every row whose module exists must name a callable; the others fail cleanly (below)."""
    resolved = 0
    for name, (module, func, _) in cli.COMMANDS.items():
        try:
            spec = importlib.util.find_spec(module)
        except ModuleNotFoundError:  # a parent package does not exist yet
            spec = None
        if spec is None:
            with pytest.raises(cli.CommandUnavailable, match="does not exist yet"):
                cli.resolve(name)
            continue
        assert callable(cli.resolve(name)), name
        resolved += 1
    assert resolved >= 2  # at least demo and bench are part of this skeleton


def test_missing_module_gives_a_clear_error(capsys):
    table = {"ghost": ("cmd_env._no_such_module_xyz", "main", "not written yet")}
    assert cli.run_command("ghost", [], table=table) == 2
    err = capsys.readouterr().err
    assert "'ghost' is not available" in err
    assert "cmd_env._no_such_module_xyz does not exist yet" in err
    assert "Traceback" not in err


def test_missing_parent_package_gives_a_clear_error(capsys):
    table = {"ghost": ("cmd_env._no_such_pkg_xyz.sub", "main", "not written yet")}
    assert cli.run_command("ghost", [], table=table) == 2
    assert "does not exist yet" in capsys.readouterr().err


def test_missing_function_gives_a_clear_error(capsys):
    table = {"ghost": ("cmd_env.cli", "no_such_function", "typo in the table")}
    assert cli.run_command("ghost", [], table=table) == 2
    assert "has no function no_such_function(argv)" in capsys.readouterr().err


def test_missing_third_party_dependency_names_the_package(tmp_path, monkeypatch, capsys):
    (tmp_path / "cmdbench_fake_cmd.py").write_text(
        "import not_a_real_package_xyz\n\ndef main(argv):\n    return 0\n"
    )
    monkeypatch.syspath_prepend(str(tmp_path))
    table = {"fake": ("cmdbench_fake_cmd", "main", "needs a missing package")}
    assert cli.run_command("fake", [], table=table) == 2
    err = capsys.readouterr().err
    assert "needs the Python package 'not_a_real_package_xyz'" in err


def test_exit_codes_and_project_errors_propagate(tmp_path, monkeypatch, capsys):
    (tmp_path / "cmdbench_codes.py").write_text(
        textwrap.dedent(
            """
            from cmd_env.errors import ParameterError

            def ok(argv):
                return None

            def three(argv):
                assert argv == ["--x", "1"], argv
                return 3

            def bad(argv):
                raise ParameterError("m_p", -1.0, "finite and > 0")
            """
        )
    )
    monkeypatch.syspath_prepend(str(tmp_path))
    table = {
        "ok": ("cmdbench_codes", "ok", ""),
        "three": ("cmdbench_codes", "three", ""),
        "bad": ("cmdbench_codes", "bad", ""),
    }
    assert cli.run_command("ok", [], table=table) == 0
    assert cli.run_command("three", ["--x", "1"], table=table) == 3
    assert cli.run_command("bad", [], table=table) == 1
    assert "cmd-bench bad: error: invalid parameter m_p=-1.0" in capsys.readouterr().err
    with pytest.raises(ValueError):
        cli.run_command("bad", [], table=table, traceback=True)


def test_import_is_light():
    code = (
        "import sys, cmd_env, cmd_env.cli; "
        f"print(','.join(m for m in {HEAVY!r} if m in sys.modules))"
    )
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60)
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.strip() == "", f"heavy modules imported: {proc.stdout.strip()}"


# ------------------------------------------------------------------ bench


def _write(path: Path, text: str) -> None:
    path.write_text(textwrap.dedent(text))


def test_bench_runs_every_script_and_fails_if_one_fails(tmp_path, capsys):
    _write(tmp_path / "a_ok.py", "print('table from a')\n")
    _write(tmp_path / "b_fail.py", "import sys\nprint('table from b')\nsys.exit(3)\n")
    _write(tmp_path / "_helper.py", "raise SystemExit('helpers are not benchmarks')\n")
    (tmp_path / "notes.txt").write_text("not a script")
    assert cli.run_benchmarks(["--dir", str(tmp_path)]) == 1
    out = capsys.readouterr().out
    assert "=== [1/2] a_ok.py" in out and "=== [2/2] b_fail.py" in out
    assert "_helper.py" not in out
    assert "1 of 2 benchmark scripts succeeded" in out
    assert "rc=3" in out


def test_bench_selects_by_name_and_succeeds(tmp_path, capsys):
    _write(tmp_path / "a_ok.py", "print('ok')\n")
    _write(tmp_path / "b_fail.py", "raise SystemExit(1)\n")
    assert cli.run_benchmarks(["--dir", str(tmp_path), "a_ok"]) == 0
    assert "1 of 1 benchmark scripts succeeded" in capsys.readouterr().out
    assert cli.run_benchmarks(["--dir", str(tmp_path), "a_ko"]) == 2
    assert "did you mean a_ok.py" in capsys.readouterr().err


def test_bench_with_no_scripts_fails(tmp_path, capsys):
    assert cli.run_benchmarks(["--dir", str(tmp_path)]) == 1
    assert "no benchmark scripts found" in capsys.readouterr().err
    assert cli.run_benchmarks(["--dir", os.fspath(tmp_path / "missing")]) == 1


def test_test_directories_are_not_packages():
    """tests/ runs in importlib mode without __init__.py files (see pyproject.toml).

    An __init__.py in, e.g., tests/mujoco/ would make that directory the package ``mujoco``
    and shadow the real MuJoCo bindings inside the test session.
    """
    tests_dir = Path(__file__).resolve().parent
    inits = sorted(str(p.relative_to(tests_dir)) for p in tests_dir.rglob("__init__.py"))
    assert inits == [], f"remove these __init__.py files from tests/: {inits}"


# ------------------------------------------------------------------ user errors: one line, no traceback


def _errors_module(tmp_path, monkeypatch) -> dict:
    (tmp_path / "cmdbench_errs.py").write_text(
        textwrap.dedent(
            """
            def value(argv):
                raise ValueError("reference must have 3 entries\\nsecond line")

            def missing(argv):
                open("/nonexistent_dir_xyz/file.yaml")

            def interrupt(argv):
                raise KeyboardInterrupt

            def bug(argv):
                raise RuntimeError("a bug, not a user error")
            """
        )
    )
    monkeypatch.syspath_prepend(str(tmp_path))
    return {n: ("cmdbench_errs", n, "") for n in ("value", "missing", "interrupt", "bug")}


def test_value_and_os_errors_are_one_line_and_exit_1(tmp_path, monkeypatch, capsys):
    table = _errors_module(tmp_path, monkeypatch)
    assert cli.run_command("value", [], table=table) == cli.EXIT_ERROR
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "Traceback" not in err
    assert err.startswith("cmd-bench value: error: ValueError: reference must have 3 entries")
    assert "--traceback" in err
    assert cli.run_command("missing", [], table=table) == cli.EXIT_ERROR
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "FileNotFoundError" in err and "/nonexistent_dir_xyz" in err
    assert cli.run_command("interrupt", [], table=table) == cli.EXIT_INTERRUPTED
    assert "interrupted" in capsys.readouterr().err
    with pytest.raises(ValueError):
        cli.run_command("value", [], table=table, traceback=True)
    with pytest.raises(RuntimeError):  # a bug keeps its traceback
        cli.run_command("bug", [], table=table)


def test_argument_errors_are_one_line(capsys):
    ap = cli.ArgumentParser(prog="cmd-bench x")
    ap.add_argument("--n", type=int)
    with pytest.raises(SystemExit) as info:
        ap.parse_args(["--n", "abc"])
    assert info.value.code == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "usage:" not in err
    assert err.startswith("cmd-bench x: error: argument --n: invalid int value: 'abc'")


def test_progress_lines():
    import io

    clock = iter([0.0, 1.0, 3.0, 6.0, 9.0, 9.5])
    buf = io.StringIO()
    prog = cli.Progress("work", 10.0, unit="s", every=2.0, stream=buf,
                        clock=lambda: next(clock))  # t = 0
    prog.update(1.0)  # t = 1: within `every` of the start line, silent
    prog.update(3.0)  # t = 3: printed, no estimate on the first line
    prog.update(6.0)  # t = 6: rate 1 unit/s over the last interval -> 4 s left
    prog.update(9.0)  # t = 9
    assert prog.close() == 9.5
    lines = buf.getvalue().splitlines()
    assert lines == [
        "work: started (10 s)",
        "work: 3/10 s (30 %), 3 s elapsed",
        "work: 6/10 s (60 %), 6 s elapsed, ~4 s left",
        "work: 9/10 s (90 %), 9 s elapsed, ~1 s left",
        "work: done in 9.5 s",
    ]


def test_bench_shows_which_script_of_how_many(tmp_path, capsys):
    _write(tmp_path / "a.py", "print('a')\n")
    _write(tmp_path / "b.py", "print('b')\n")
    assert cli.run_benchmarks(["--dir", str(tmp_path)]) == 0
    out = capsys.readouterr().out
    assert "=== [1/2] a.py" in out and "=== [2/2] b.py" in out
    assert "--- b.py: ok in" in out


# ------------------------------------------------------------------ baseline


def _one_line_exit(capsys, argv, code=2, table=None):
    """Run ``cmd-bench *argv`` in-process; returns its one stderr line."""
    try:
        rc = cli.run_command(argv[0], argv[1:], **({"table": table} if table else {}))
    except SystemExit as exc:  # argparse
        rc = exc.code
    err = capsys.readouterr().err
    assert rc == code, err
    assert err.count("\n") == 1 and "Traceback" not in err, err
    return err


@pytest.mark.parametrize("t_end", ["-1", "nan", "1e9", "inf", "0"])
def test_baseline_t_end_out_of_range_is_one_line(t_end, capsys):
    err = _one_line_exit(capsys, ["baseline", "lqr", "--reference", "0", "0", "0", "--t-end", t_end])
    assert "--t-end" in err and ("allowed 0 < t_end <= 600 s" in err or "finite" in err)


def test_baseline_reference_must_be_finite(capsys):
    err = _one_line_exit(capsys, ["baseline", "lqr", "--reference", "0", "nan", "0"])
    assert "--reference" in err and "finite" in err


def test_baseline_out_directory_and_suffix(tmp_path, capsys):
    import numpy as np

    d = tmp_path / "runs_dir"
    d.mkdir()
    assert cli.run_command("baseline", ["lqr", "--reference", "0.1", "0", "0", "--t-end", "0.02",
                                        "--out", str(d)]) == 0
    out = capsys.readouterr().out
    assert f"wrote {d / 'lqr.npz'}" in out
    assert sorted(os.listdir(d)) == ["lqr.npz"]  # inside the directory, not next to it as DIR.npz
    assert not (tmp_path / "runs_dir.npz").exists()
    with np.load(d / "lqr.npz") as z:
        assert z["p"].shape == (21, 4) and z["t"][-1] == pytest.approx(0.02)
    f = tmp_path / "one.npz"
    assert cli.run_command("baseline", ["lqr", "--reference", "0", "0", "0", "--t-end", "0.01",
                                        "--out", str(f)]) == 0
    assert f.is_file()
    capsys.readouterr()
    # a path with another suffix is refused before the run, in one line
    err = _one_line_exit(capsys, ["baseline", "lqr", "--reference", "0", "0", "0",
                                  "--out", str(tmp_path / "x.txt")], code=1)
    assert "allowed a path ending in .npz, or a directory" in err
    assert not (tmp_path / "x.txt").exists() and not (tmp_path / "x.txt.npz").exists()


# ------------------------------------------------------------------ render (checked before MuJoCo starts)


@pytest.mark.parametrize(
    "args, fragment",
    [
        (["--seconds", "-1"], "--seconds: '-1': allowed 0.1 <= value <= 120"),
        (["--seconds", "nan"], "--seconds"),
        (["--width", "0"], "--width: '0': allowed 16 <= value"),
        (["--height", "-3"], "--height"),
        (["--fps", "0"], "--fps: '0': allowed 1 <= value <= 240"),
        (["--fps", "2.5"], "is not an integer"),
        (["--tilt", "2"], "--tilt"),
        (["--out", "video.avi"], "ending in .mp4"),
    ],
)
def test_render_rejects_bad_arguments_in_one_line(args, fragment, capsys, tmp_path):
    err = _one_line_exit(capsys, ["render", *args])
    assert fragment in err
    assert "wrote" not in capsys.readouterr().out


@pytest.mark.slow
def test_render_prints_progress_and_writes_the_file(tmp_path):
    out = tmp_path / "v.mp4"
    proc = run_cli("render", "--seconds", "0.3", "--width", "64", "--height", "48",
                   "--out", str(out), timeout=300)
    if proc.returncode == 2 and "GL" in proc.stderr:
        pytest.skip(f"no offscreen GL here: {proc.stderr.strip()}")
    assert proc.returncode == 0, proc.stderr
    assert "render v.mp4: started (0.3 s simulated)" in proc.stderr
    assert "render v.mp4: done in" in proc.stderr
    assert out.stat().st_size > 0 and f"wrote {out}" in proc.stdout
