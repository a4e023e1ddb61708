"""Malformed or missing baseline YAMLs: typed errors naming the file and the field.

Reproduces issue #9: a YAML that is a list, or ``gains: [1, 2]``, raised a bare
AttributeError / TypeError; a missing YAML silently fell back to the code defaults. The
choice (documented in baselines/config.py): a missing YAML is an error (MissingConfigError, a
FileNotFoundError naming the path); ``use_yaml=False`` builds from the dataclass defaults.
"""

from __future__ import annotations

import shutil

import pytest

from baselines.config import GAINS, ConfigError, MissingConfigError, load_gains
from cmd_env import cli, configs_dir
from cmd_env.errors import CMDError


@pytest.fixture
def configs(tmp_path, monkeypatch):
    """A copy of configs/ under tmp_path, selected with CMD_BENCH_CONFIGS."""
    dst = tmp_path / "configs"
    shutil.copytree(configs_dir(), dst)
    monkeypatch.setenv("CMD_BENCH_CONFIGS", str(dst))
    return dst


@pytest.mark.parametrize(
    "text, field, problem",
    [
        ("- 1\n- 2\n", "(top level)", "must be a mapping"),
        ("gains: [1, 2]\n", "gains", "must be a mapping 'name: value', got a list"),
        ("gains: 3\n", "gains", "got a int"),
        ("gains:\n  q_vx: [1, 2]\n", "gains.q_vx", "must be a number"),
        ("gains:\n  q_vx: fast\n", "gains.q_vx", "must be a number"),
        ("gains:\n  q_vx: yes\n", "gains.q_vx", "must be a number"),
        ("gains:\n  q_vxx: 1.0\n", "gains.q_vxx", "did you mean 'q_vx'?"),
        ("gains:\n  q_vx: -1.0\n", "gains.q_vx", "> 0"),
        ("gains:\n  dt: null\n", "gains.dt", "a real number"),
        ("gains: {q_vx: 1\n", "(file)", "not valid YAML"),
    ],
)
def test_malformed_yaml_names_file_and_field(configs, text, field, problem):
    path = configs / "baselines" / "lqr.yaml"
    path.write_text(text)
    with pytest.raises(ConfigError) as info:
        load_gains("lqr")
    msg = str(info.value)
    assert msg.startswith(f"{path}: {field}: "), msg
    assert problem in msg, msg
    assert isinstance(info.value, ValueError) and isinstance(info.value, CMDError)


def test_empty_yaml_means_the_defaults(configs):
    (configs / "baselines" / "lqr.yaml").write_text("# nothing set\n")
    assert load_gains("lqr") == GAINS["lqr"]()


def test_missing_yaml_is_an_error_not_a_silent_fallback(configs):
    path = configs / "baselines" / "position.yaml"
    path.unlink()
    with pytest.raises(MissingConfigError) as info:
        load_gains("position")
    assert isinstance(info.value, FileNotFoundError)
    assert str(path) in str(info.value) and "use_yaml=False" in str(info.value)
    # the explicit way to the code defaults
    assert load_gains("position", use_yaml=False) == GAINS["position"]()


def test_overrides_still_apply_and_are_checked(configs):
    assert load_gains("lqr", ["q_vx=3"]).q_vx == 3.0
    with pytest.raises(CMDError):
        load_gains("lqr", ["q_vx=-3"])


def test_cli_reports_a_bad_yaml_in_one_line(configs, capsys):
    (configs / "baselines" / "lqr.yaml").write_text("gains: [1, 2]\n")
    rc = cli.run_command("baseline", ["lqr", "--reference", "0", "0", "0", "--t-end", "0.01"])
    err = capsys.readouterr().err
    assert rc == 1
    assert err.count("\n") == 1 and "Traceback" not in err
    assert "lqr.yaml: gains: must be a mapping" in err
    (configs / "baselines" / "lqr.yaml").unlink()
    assert cli.run_command("baseline", ["lqr", "--reference", "0", "0", "0", "--t-end", "0.01"]) == 1
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "lqr.yaml not found" in err
