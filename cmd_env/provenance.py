"""Provenance and safe output: atomic writes and the commit that produced a result."""

from __future__ import annotations

import contextlib
import os
import shutil
import subprocess
import tempfile
from pathlib import Path


def git_commit(short: bool = True) -> str:
    """The current commit (``+dirty`` when tracked files outside ``results/`` have changes), or
    ``unknown``. Changes under ``results/`` are outputs, not code: regenerating a result file
    (which rewrites or deletes the tracked one first) does not make the code that wrote it dirty."""
    from cmd_env import repo_root

    try:
        cmd = ["git", "rev-parse", "--short" if short else "--verify", "HEAD"]
        out = subprocess.run(cmd, cwd=repo_root(), capture_output=True, text=True, timeout=10)
        if out.returncode != 0 or not out.stdout.strip():
            return "uncommitted"
        dirty = subprocess.run(
            ["git", "status", "--porcelain", "--untracked-files=no", "--", ".", ":(exclude)results"],
            cwd=repo_root(), capture_output=True, text=True, timeout=10,
        ).stdout.strip()
        return out.stdout.strip() + ("+dirty" if dirty else "")
    except (OSError, subprocess.SubprocessError):
        return "unknown"


def write_atomic(path, data: str | bytes) -> Path:
    """Write ``data`` to ``path`` via a temp file in the same directory and ``os.replace``:
    readers never see a half-written file, and a crash leaves the old file intact."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    try:
        with os.fdopen(fd, "wb") as f:
            f.write(data.encode("utf-8") if isinstance(data, str) else data)
        umask = os.umask(0)
        os.umask(umask)
        os.chmod(tmp, 0o666 & ~umask)  # mkstemp creates 0600; give the usual file mode
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise
    return path


@contextlib.contextmanager
def atomic_dir(dest):
    """Build a directory atomically: yields an empty temp directory beside ``dest``; on a clean
    exit it replaces ``dest`` (the old one is renamed aside, the new one renamed in, the old one
    removed), on an exception the temp directory is removed and ``dest`` is left as it was."""
    dest = Path(dest)
    dest.parent.mkdir(parents=True, exist_ok=True)
    tmp = dest.parent / f".tmp-{dest.name}-{os.getpid()}"
    if tmp.exists():
        shutil.rmtree(tmp)
    tmp.mkdir()
    try:
        yield tmp
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    if dest.exists():
        old = dest.parent / f".old-{dest.name}-{os.getpid()}"
        os.replace(dest, old)
        os.replace(tmp, dest)
        shutil.rmtree(old)
    else:
        os.replace(tmp, dest)
