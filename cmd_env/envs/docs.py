"""Generated documentation fragments (observation tables) for docs/envs.md and the README.

``python -m cmd_env.envs.docs`` prints the tables; ``tests/envs/test_docs.py`` checks that
docs/envs.md contains them verbatim, so the README tables cannot drift from the code.
"""

from __future__ import annotations

from cmd_env.envs.env import observation_table
from cmd_env.envs.registration import builtin_tasks


def observation_tables_markdown() -> str:
    """The tables of the package's tasks (from the task registry)."""
    parts = []
    for name, task in builtin_tasks().items():
        parts.append(f"#### `cmd_env/{name}-v0` observation ({len(task.obs_spec) + 5} entries; "
                     f"+9 with `privileged=True`)\n")
        parts.append(observation_table(task, privileged=False, fmt="md"))
        parts.append("")
    return "\n".join(parts)


def privileged_table_markdown() -> str:
    from cmd_env.envs.core import PRIVILEGED_SPEC

    lines = ["| offset | name | unit | low | high |", "|---:|---|---|---:|---:|"]
    for i, (n, u, lo, hi) in enumerate(PRIVILEGED_SPEC):
        lines.append(f"| +{i} | `{n}` | {u} | {lo:g} | {hi:g} |")
    return "\n".join(lines)


if __name__ == "__main__":
    print(observation_tables_markdown())
    print(privileged_table_markdown())
