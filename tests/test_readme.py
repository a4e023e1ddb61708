"""Every ```python block of README.md runs (issue #9: the model snippet used undefined p, v, tau).

Each block runs as pasted, in a fresh interpreter from the repository root. Blocks that build
Gymnasium environments (a 1024-env vector env, a MuJoCo env, an SB3 VecEnv: ~40 s with warm
numba caches on the 2-core machine) are marked slow; the others run in the default suite.
"""

from __future__ import annotations

import re
import subprocess
import sys

import pytest

from cmd_env import repo_root

HEAVY = ("gym.make", "make_sb3_vec_env", "gymnasium")


def python_blocks() -> list[str]:
    text = (repo_root() / "README.md").read_text()
    return re.findall(r"^```python\n(.*?)^```", text, flags=re.S | re.M)


def _params():
    out = []
    for i, b in enumerate(python_blocks()):
        heavy = any(h in b for h in HEAVY)
        out.append(pytest.param(b, id=f"block{i}", marks=[pytest.mark.slow] if heavy else []))
    return out


def test_readme_has_python_blocks():
    blocks = python_blocks()
    assert len(blocks) >= 2
    assert any("rk4_step" in b for b in blocks)
    assert any(not any(h in b for h in HEAVY) for b in blocks)  # at least one in the fast suite


@pytest.mark.parametrize("block", _params())
def test_readme_python_block_runs(block):
    r = subprocess.run([sys.executable, "-c", block], cwd=repo_root(), capture_output=True,
                       text=True, timeout=600)
    assert r.returncode == 0, f"README block failed:\n{block}\n{r.stderr[-3000:]}"
