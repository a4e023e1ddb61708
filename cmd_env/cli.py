"""The ``cmd-bench`` command line.

Every subcommand is one row of :data:`COMMANDS`: ``name -> (module, function, help)``. The
module is imported only when its subcommand runs (so ``cmd-bench --help`` stays fast and does
not import mujoco, torch or gymnasium), and ``function(argv)`` receives the remaining arguments
as a list of strings and returns an exit code (``None`` means 0). Each subcommand parses its own
arguments (``argparse.ArgumentParser(prog="cmd-bench NAME")``), so ``cmd-bench NAME --help``
is answered by the subcommand itself.

To add a subcommand, add one row to ``COMMANDS`` (see docs/quickstart.md).

User mistakes never show a traceback: :func:`run_command` turns the project's typed errors
(:class:`cmd_env.errors.CMDError`), ``ValueError`` and ``OSError`` (a bad path, a missing file)
raised by a subcommand into one line on stderr and exit code 1 (``cmd-bench --traceback
COMMAND ...`` re-raises them); Ctrl-C exits with 130. Any other exception is a bug and keeps its
traceback. Long-running commands report progress on stderr with :class:`Progress`.
"""

from __future__ import annotations

import argparse
import difflib
import importlib
import os
import subprocess
import sys
import time
from collections.abc import Callable, Mapping, Sequence

from cmd_env import __version__

#: name -> (module path, function name, one-line help). Keep the rows sorted by name.
COMMANDS: dict[str, tuple[str, str, str]] = {
    "balance-demo": (
        "cmd_env.demo",
        "main",
        "LQR balancing rollout of the paper robot (< 1 min); writes results/demo.md",
    ),
    "baseline": ("baselines.run", "main", "run a baseline controller on the analytic model"),
    "bench": ("cmd_env.cli", "run_benchmarks", "run every benchmarks/*.py script and summarise"),
    "check-paper": (
        "cmd_env.reports.paper_checks",
        "main",
        "check the model against the paper's printed numbers",
    ),
    "demo": ("cmd_env.evaluation.demo", "main", "the baselines scored on the smoke suite, and their leaderboard (< 2 min)"),
    "envs": ("cmd_env.envs.cli", "main", "list the Gymnasium env IDs, describe one, or smoke-run/record it"),
    "eval": ("cmd_env.evaluation.cli", "main", "score an entry (baseline, agent, bundle) or a log on a scenario suite"),
    "export": ("agents.export", "main", "export an SB3 policy or a controller to a robot bundle (ONNX/numpy)"),
    "figures": ("cmd_env.reports.figures", "main", "regenerate the paper-figure reproductions"),
    "hw": ("cmd_env.hardware.cli", "main", "hardware adapter (hw run) and simulated robot (hw sim-robot) over UDP"),
    "leaderboard": ("cmd_env.evaluation.leaderboard", "main", "regenerate results/leaderboard.md from the result files"),
    "limits": ("cmd_env.analysis.limits", "main", "performance limits of causal tracking on BodyVelocity under the bounds"),
    "mujoco-study": ("cmd_env.mujoco.fidelity", "main", "MuJoCo vs analytic model: envelope and controller study"),
    "render": ("cmd_env.mujoco.render", "main", "render a MuJoCo rollout to a video"),
    "sweep": ("agents.sweep", "main", "train algorithms x tasks x seeds (process pool or Ray)"),
    "train": ("agents.train", "main", "train an SB3 agent (rl-zoo YAML configs, checkpoints, --resume)"),
}

_PROJECT_PACKAGES = ("cmd_env", "baselines", "agents")
EXIT_USAGE = 2  # argparse's exit code for bad usage; also used for unavailable subcommands
EXIT_ERROR = 1  # a subcommand failed with a user error (one line on stderr)
EXIT_INTERRUPTED = 130


class CommandUnavailable(Exception):
    """A subcommand whose module or function cannot be loaded (not written yet, or broken)."""


def _epilog(table: Mapping[str, tuple[str, str, str]]) -> str:
    width = max(len(name) for name in table)
    lines = ["commands:"]
    for name in sorted(table):
        lines.append(f"  {name.ljust(width)}  {table[name][2]}")
    lines.append("")
    lines.append("Run 'cmd-bench COMMAND --help' for the options of one command.")
    return "\n".join(lines)


def build_parser(table: Mapping[str, tuple[str, str, str]] = COMMANDS) -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="cmd-bench",
        description="Collinear Mecanum Drive benchmark: model, controllers, RL tasks, reports.",
        epilog=_epilog(table),
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    parser.add_argument("--version", action="version", version=f"cmd-bench {__version__}")
    parser.add_argument(
        "--traceback",
        action="store_true",
        help="show the full traceback when a command fails with a cmd-bench error",
    )
    parser.add_argument("command", nargs="?", metavar="COMMAND", help="one of the commands below")
    parser.add_argument("args", nargs=argparse.REMAINDER, help=argparse.SUPPRESS)
    return parser


def suggest(name: str, choices: Sequence[str]) -> list[str]:
    """The closest command names to ``name`` (difflib), best first."""
    return difflib.get_close_matches(name, list(choices), n=3, cutoff=0.5)


def resolve(name: str, table: Mapping[str, tuple[str, str, str]] = COMMANDS) -> Callable:
    """The function behind subcommand ``name``; raises CommandUnavailable with a clear reason."""
    module_name, func_name, _ = table[name]
    try:
        module = importlib.import_module(module_name)
    except ModuleNotFoundError as exc:
        missing = exc.name or ""
        if missing == module_name or module_name.startswith(missing + "."):
            raise CommandUnavailable(
                f"'{name}' is not available in this checkout: module {module_name} does not "
                "exist yet"
            ) from None
        if missing.split(".")[0] in _PROJECT_PACKAGES:
            raise CommandUnavailable(
                f"'{name}' is not available in this checkout: {module_name} imports {missing}, "
                "which does not exist yet"
            ) from exc
        raise CommandUnavailable(
            f"'{name}' needs the Python package '{missing.split('.')[0]}', which is not "
            f"installed (imported by {module_name}); run `make venv` or "
            f"`pip install -e '.[test]'`"
        ) from exc
    func = getattr(module, func_name, None)
    if not callable(func):
        raise CommandUnavailable(
            f"'{name}' is not available: {module_name} has no function {func_name}(argv)"
        )
    return func


def run_command(
    name: str,
    argv: Sequence[str],
    table: Mapping[str, tuple[str, str, str]] = COMMANDS,
    traceback: bool = False,
) -> int:
    """Run subcommand ``name`` with ``argv``; return its exit code."""
    if name not in table:
        msg = f"cmd-bench: unknown command '{name}'."
        close = suggest(name, table)
        if close:
            msg += " Did you mean " + " or ".join(f"'{c}'" for c in close) + "?"
        msg += " Run 'cmd-bench --help' for the list of commands."
        print(msg, file=sys.stderr)
        return EXIT_USAGE
    try:
        func = resolve(name, table)
    except CommandUnavailable as exc:
        if traceback:
            raise
        print(f"cmd-bench: {exc}", file=sys.stderr)
        return EXIT_USAGE
    from cmd_env.errors import CMDError

    try:
        code = func(list(argv))
    except KeyboardInterrupt:
        if traceback:
            raise
        print(f"cmd-bench {name}: interrupted", file=sys.stderr)
        return EXIT_INTERRUPTED
    except (CMDError, ValueError, OSError) as exc:
        if traceback:
            raise
        print(f"cmd-bench {name}: error: {error_line(exc)}", file=sys.stderr)
        return EXIT_ERROR
    if code is None:
        return 0
    return int(code)


class ArgumentParser(argparse.ArgumentParser):
    """``argparse.ArgumentParser`` whose usage errors are ONE line on stderr (exit code 2):
    ``cmd-bench NAME: error: MESSAGE (see 'cmd-bench NAME --help')`` -- no usage block. The
    subcommands build their parsers from this class."""

    def error(self, message: str):
        self.exit(EXIT_USAGE, f"{self.prog}: error: {message} (see '{self.prog} --help')\n")


def error_line(exc: BaseException) -> str:
    """One line for a user error: the message (first line; the type name for a builtin error,
    or when there is no message), pointing at ``--traceback`` for builtin errors."""
    from cmd_env.errors import CMDError

    text = str(exc).strip().splitlines()
    msg = text[0] if text else type(exc).__name__
    if not isinstance(exc, CMDError):
        msg = f"{type(exc).__name__}: {msg} (cmd-bench --traceback ... shows where)"
    return msg


class Progress:
    """Periodic progress lines on stderr for work that can take more than a few seconds.

    ``Progress("render", total=6.0, unit="s")`` prints a start line at once, then at most one
    line every ``every`` seconds of wall time from :meth:`update` (``done`` in the units of
    ``total``: share done, elapsed wall time, estimated time left), and a final line from
    :meth:`close`. Lines, not a redrawn bar, so logs and pipes stay readable.
    """

    def __init__(self, label: str, total: float, unit: str = "", every: float = 2.0,
                 stream=None, clock=time.perf_counter):
        self.label, self.total, self.unit, self.every = label, float(total), unit, every
        self.stream = sys.stderr if stream is None else stream
        self.clock = clock
        self.t0 = self._last = clock()
        self.done = self._last_done = 0.0
        self._print(f"{label}: started ({self._amount(self.total)})")

    def _amount(self, x: float) -> str:
        return f"{x:g} {self.unit}".strip()

    def _print(self, line: str) -> None:
        print(line, file=self.stream, flush=True)

    def update(self, done: float) -> None:
        self.done = float(done)
        now = self.clock()
        if now - self._last < self.every:
            return
        # time left from the rate over the last interval, not from the start: start-up costs
        # (a numba compile, a GL context) would distort it; none on the first line
        rate = (self.done - self._last_done) / (now - self._last)
        first = self._last_done == 0.0
        self._last, self._last_done = now, self.done
        el = now - self.t0
        frac = self.done / self.total if self.total > 0 else 1.0
        left = (f", ~{(self.total - self.done) / rate:.0f} s left"
                if 0 < frac < 1 and rate > 0 and not first else "")
        self._print(f"{self.label}: {round(self.done, 3):g}/{self._amount(self.total)} "
                    f"({100 * frac:.0f} %), {el:.0f} s elapsed{left}")

    def close(self) -> float:
        """Print the final line; returns the elapsed wall time [s]."""
        el = self.clock() - self.t0
        self._print(f"{self.label}: done in {el:.1f} s")
        return el


def main(argv: Sequence[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    parser = build_parser()
    ns = parser.parse_args(argv)
    if ns.command is None:
        parser.print_help(sys.stderr)
        return EXIT_USAGE
    return run_command(ns.command, ns.args, traceback=ns.traceback)


# -------------------------------------------------------------------------------- bench


def run_benchmarks(argv: Sequence[str]) -> int:
    """``cmd-bench bench``: run each ``benchmarks/*.py`` as its own process and summarise.

    Each script prints its own table (ratios against a baseline run in the same process).
    Exits non-zero if any script fails, or if there is no script to run.
    """
    from cmd_env import repo_root

    parser = ArgumentParser(prog="cmd-bench bench", description=run_benchmarks.__doc__)
    parser.add_argument(
        "names",
        nargs="*",
        metavar="NAME",
        help="run only these scripts (file names with or without .py); default: all",
    )
    parser.add_argument("--list", action="store_true", help="list the scripts and exit")
    parser.add_argument(
        "--dir", default=None, help="benchmark directory (default: <repo>/benchmarks)"
    )
    ns = parser.parse_args(list(argv))

    bench_dir = (repo_root() / "benchmarks") if ns.dir is None else os.path.abspath(ns.dir)
    bench_dir = os.fspath(bench_dir)
    scripts = (
        sorted(
            f for f in os.listdir(bench_dir) if f.endswith(".py") and not f.startswith("_")
        )
        if os.path.isdir(bench_dir)
        else []
    )
    if ns.names:
        wanted = {n if n.endswith(".py") else n + ".py" for n in ns.names}
        unknown = sorted(wanted - set(scripts))
        if unknown:
            for u in unknown:
                close = suggest(u, scripts)
                hint = f" (did you mean {close[0]}?)" if close else ""
                print(f"cmd-bench bench: no benchmark {u} in {bench_dir}{hint}", file=sys.stderr)
            return EXIT_USAGE
        scripts = [s for s in scripts if s in wanted]
    if ns.list:
        for s in scripts:
            print(s)
        return 0
    if not scripts:
        print(f"cmd-bench bench: no benchmark scripts found in {bench_dir}", file=sys.stderr)
        return 1

    rows = []
    t_all = time.perf_counter()
    for i, script in enumerate(scripts, 1):
        path = os.path.join(bench_dir, script)
        # progress: which script of how many, then its own table, then its wall time
        print(f"=== [{i}/{len(scripts)}] {script}", flush=True)
        t0 = time.perf_counter()
        proc = subprocess.run([sys.executable, path], cwd=os.fspath(repo_root()))
        wall = time.perf_counter() - t0
        rows.append((script, proc.returncode, wall))
        status = "ok" if proc.returncode == 0 else f"rc={proc.returncode}"
        print(f"--- {script}: {status} in {wall:.1f} s "
              f"({time.perf_counter() - t_all:.0f} s elapsed in all)", flush=True)
        print(flush=True)
    width = max(len(r[0]) for r in rows)
    print(f"{'script'.ljust(width)}  status  wall [s]")
    for script, rc, wall in rows:
        status = "ok" if rc == 0 else f"rc={rc}"
        print(f"{script.ljust(width)}  {status:6}  {wall:8.1f}")
    failed = [r for r in rows if r[1] != 0]
    print(f"{len(rows) - len(failed)} of {len(rows)} benchmark scripts succeeded")
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
