"""git_commit: ``+dirty`` for changed code, not for regenerated result files under results/."""

import shutil
import subprocess

import pytest

from cmd_env.provenance import git_commit

pytestmark = pytest.mark.skipif(shutil.which("git") is None, reason="git not installed")


def _git(root, *args):
    subprocess.run(["git", *args], cwd=root, check=True, capture_output=True)


def test_dirty_ignores_results_but_not_code(tmp_path, monkeypatch):
    root = tmp_path / "repo"
    (root / "results" / "runs").mkdir(parents=True)
    (root / "pkg").mkdir()
    (root / "pkg" / "code.py").write_text("x = 1\n")
    (root / "results" / "runs" / "r.json").write_text("{}\n")
    _git(root, "init", "-q")
    _git(root, "-c", "user.email=t@t", "-c", "user.name=t", "add", ".")
    _git(root, "-c", "user.email=t@t", "-c", "user.name=t", "commit", "-qm", "init")
    monkeypatch.setenv("CMD_BENCH_ROOT", str(root))
    clean = git_commit()
    assert clean and not clean.endswith("+dirty") and clean not in ("unknown", "uncommitted")
    (root / "results" / "runs" / "r.json").unlink()          # a result being regenerated
    assert git_commit() == clean
    (root / "pkg" / "code.py").write_text("x = 2\n")          # changed code
    assert git_commit() == clean + "+dirty"
