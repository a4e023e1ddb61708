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
    assert "--tilt" in proc.stdout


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
    assert "=== a_ok.py" in out and "=== b_fail.py" in out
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
