"""docs/envs.md carries the generated observation tables verbatim; the docstrings carry them too."""

from __future__ import annotations

from pathlib import Path

import cmd_env.envs as E
from cmd_env.envs.docs import observation_tables_markdown, privileged_table_markdown
from cmd_env.envs.env import observation_table

DOC = Path(__file__).resolve().parents[2] / "docs" / "envs.md"


def test_docs_tables_match_the_code():
    text = DOC.read_text()
    assert observation_tables_markdown() in text
    assert privileged_table_markdown() in text


def test_env_docstrings_carry_the_table():
    for name, task in E.TASKS.items():
        cls = getattr(E, f"{name}Env")
        assert observation_table(task) in cls.__doc__
        for entry in task.obs_spec:
            assert entry[0] in cls.__doc__
