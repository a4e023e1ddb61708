"""The leaderboard: ``results/leaderboard.md`` (+ ``.csv``) regenerated from the result files.

``cmd-bench leaderboard`` reads every ``<results>/<run_id>/result.json`` (format
``cmd-bench-result/1``, written by ``cmd-bench eval``; see docs/evaluation.md), and writes one
table per suite x task x backend. Nothing in it is typed by hand, and the same result files give
the same bytes (fixed float formatting, sorted order, no timestamps, seeded bootstrap).

Columns and their conventions (statistics: :mod:`cmd_env.evaluation.aggregate`):

* **rank** first by the fall rate (``fell`` episodes / episodes: fewer first -- a robot on the
  floor has stopped tracking, and a pose frozen at the fall can score well), then by the IQM of
  ``tracking_score`` over all runs x scenarios (lower is better; ties by entry name). Beside it the IQM's and the mean's 95 % stratified-bootstrap CIs (over runs
  within each scenario; over scenarios for a single-run entry).
* **within bounds** -- the **mean** (not the IQM) over runs x scenarios of
  ``within_bounds_frac``, the fraction of time with every constraint within its bound: a mean
  so that one bad scenario shows. Printed with 3 significant digits, except that a value below
  1 that would round to ``1.00`` is printed ``>0.999`` (only exactly 1 prints as ``1.00``).
* **worst violation** -- the **max** over runs x scenarios of ``worst_violation`` (value /
  bound; <= 1 means every bound held), printed as a multiple of the bound (``1.20x``).
* **falls** -- ``fell`` episodes / episodes (runs x scenarios).
* **effort RMS** -- the mean over runs x scenarios of ``effort_rms`` [N m].
* **P(better than backstepping)** -- probability of improvement of the entry over the entry
  named ``backstepping`` in the same table, on ``tracking_score`` (lower is better, so both
  are negated: the probability that the entry's score is lower); 0.500 for backstepping itself,
  ``-`` where the table has no backstepping entry.
* **solver iterations / step** and **fallbacks** (only in tables where an entry reports its
  compute, i.e. its scenario records carry ``"compute"``: the MPC) -- the entry's solver
  iterations summed over runs x scenarios divided by its solves (control steps), and the
  number of control steps that fell back to the previous plan; ``-`` for entries that do not
  report. Compute *time* is wall clock, machine- and load-dependent, so it is not in the
  checked-in table (deterministic): iterations per step are its deterministic proxy, and the
  milliseconds per step are in the run directories' untracked ``timings.json``, summarised by
  ``cmd-bench leaderboard`` into the untracked ``results/timings/leaderboard-compute.md``
  (:func:`render_compute_timings`) and measured by ``benchmarks/bench_mpc.py``.
* **fidelity gap** (MuJoCo tables only) -- the entry's MuJoCo IQM tracking score divided by its
  analytic IQM tracking score: same entry name, same task, same suite (name and hash); ``-``
  where the analytic result is missing. 1 means the analytic model predicted the MuJoCo
  behaviour; 2 means tracking is twice as bad on MuJoCo.

A result metric that is ``null`` (non-finite in the run) counts as ``+inf`` for the
lower-is-better metrics above (the worst value); ``null`` in ``within_bounds_frac`` or ``fell``
is a malformed file.

Each table's header line names the suite, its version and content hash, the number of
scenarios and runs, and the commit(s) that produced its result files (provenance). Results of
one suite name with different hashes are refused (they were scored on different scenarios).

Robustness: scenarios may carry ``"sweep": {"name": "m_p_scale", "value": 1.2}``; a table with
sweeps is followed by the mean tracking score per sweep value and entry, and a robustness
curve figure. Figures (``--figures``, PNG, matplotlib Agg, not byte-deterministic, skipped with
``--no-plots``; the markdown links them either way): bars with CIs and performance profiles per
table, robustness curves, and example trajectories where a run directory holds a
``trajectories.npz`` (see :mod:`cmd_env.evaluation.plots`).
"""

from __future__ import annotations

import argparse
import csv
import io
import json
import math
import os
import re
import sys
import zipfile
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np

from cmd_env.errors import CMDError, ParameterError
from cmd_env.evaluation import aggregate

RESULT_FORMAT = "cmd-bench-result/1"
RESULT_FILE = "result.json"
TRAJECTORY_FILE = "trajectories.npz"
#: the reference entry of the probability-of-improvement column
BASELINE_ENTRY = "backstepping"
#: backends in table order; any other backend name sorts after them
BACKEND_ORDER = ("analytic", "mujoco")
#: the suite whose tables come first; the others follow by name
LEAD_SUITE = "standard"

#: metric -> how it is read: "cost" (number, null -> +inf), "fraction" (number in [0, 1]),
#: "flag" (bool)
METRICS: dict[str, str] = {
    "tracking_score": "cost",
    "within_bounds_frac": "fraction",
    "worst_violation": "cost",
    "fell": "flag",
    "effort_rms": "cost",
}


class ResultFileError(CMDError, ValueError):
    """A result file that cannot be used: names the file and the field."""

    def __init__(self, path, field: str, problem: str):
        self.path = Path(path)
        self.field = field
        super().__init__(f"{path}: {field}: {problem}")


class NoResultsError(CMDError, FileNotFoundError):
    """No result files where the leaderboard was asked to look."""


# ------------------------------------------------------------------------------------- loading
@dataclass(frozen=True, eq=False)
class RunResult:
    """One result file: an entry scored on one suite, task and backend."""

    path: Path
    entry: str
    kind: str
    task: str
    env_id: str
    backend: str
    suite: str
    suite_version: int
    suite_hash: str
    commit: str
    #: scenario ids, sorted; the columns of every matrix in :attr:`metrics`
    scenario_ids: tuple[str, ...]
    #: metric name -> ``(runs, scenarios)`` float matrix (flags as 0/1)
    metrics: Mapping[str, np.ndarray]
    #: per scenario: ``(sweep name, value)`` or None
    sweeps: tuple[tuple[str, float] | None, ...]
    #: trajectory groups in ``trajectories.npz`` beside the result (see plots), sorted
    trajectory_groups: tuple[str, ...] = ()
    #: the entry's compute counts summed over runs x scenarios (``solves``, ``iterations``,
    #: ``fallbacks``, ``slack_steps``) where every scenario record reports them, else None
    compute: Mapping[str, int] | None = None
    #: the simulator settings the result file records (``backend_model``, compact JSON), or
    #: ``"not recorded"`` (analytic results, and MuJoCo results written before it was recorded)
    backend_model: str = "not recorded"

    @property
    def runs(self) -> int:
        return int(next(iter(self.metrics.values())).shape[0])

    @property
    def run_dir(self) -> Path:
        return self.path.parent


def _need(obj, key: str, path: Path, where: str, types, what: str):
    name = f"{where}.{key}" if where else key
    if not isinstance(obj, dict) or key not in obj:
        raise ResultFileError(path, name, f"missing (expected {what})")
    val = obj[key]
    if not isinstance(val, types) or (isinstance(val, bool) and bool not in _as_tuple(types)):
        raise ResultFileError(path, name, f"{val!r} is not {what}")
    if isinstance(val, str) and not val:
        raise ResultFileError(path, name, f"empty (expected {what})")
    return val


def _as_tuple(types) -> tuple:
    return types if isinstance(types, tuple) else (types,)


def _metric(val, kind: str, path: Path, name: str) -> float:
    if kind == "flag":
        if not isinstance(val, bool):
            raise ResultFileError(path, name, f"{val!r} is not true/false")
        return float(val)
    if val is None:
        if kind == "cost":
            return math.inf
        raise ResultFileError(path, name, "null (expected a number in [0, 1])")
    if isinstance(val, bool) or not isinstance(val, (int, float)):
        raise ResultFileError(path, name, f"{val!r} is not a number")
    val = float(val)
    if kind == "fraction" and not 0.0 <= val <= 1.0:
        raise ResultFileError(path, name, f"{val!r} is outside the allowed range [0, 1]")
    if kind == "cost" and (val < 0.0 or math.isnan(val)):
        raise ResultFileError(path, name, f"{val!r} is outside the allowed range [0, inf)")
    return val


def _trajectory_groups(run_dir: Path) -> tuple[str, ...]:
    from cmd_env.evaluation.plots import trajectory_groups

    npz = run_dir / TRAJECTORY_FILE
    if not npz.is_file():
        return ()
    try:
        return trajectory_groups(npz)
    except (OSError, ValueError, zipfile.BadZipFile) as exc:
        raise ResultFileError(npz, "(file)", f"not a readable .npz of arrays: {exc}") from None


def load_result(path) -> RunResult:
    """Read and check one ``result.json``; :class:`ResultFileError` names file and field."""
    path = Path(path)
    try:
        doc = json.loads(path.read_text(encoding="utf-8"))
    except OSError as exc:
        raise ResultFileError(path, "(file)", f"cannot be read: {exc.strerror or exc}") from None
    except (json.JSONDecodeError, UnicodeDecodeError) as exc:
        raise ResultFileError(path, "(file)", f"not valid JSON: {exc}") from None
    if not isinstance(doc, dict):
        raise ResultFileError(path, "(file)", "not a JSON object")
    fmt = doc.get("format")
    if fmt != RESULT_FORMAT:
        raise ResultFileError(path, "format", f"{fmt!r}, expected {RESULT_FORMAT!r}")
    entry = _need(doc, "entry", path, "", dict, "an object")
    suite = _need(doc, "suite", path, "", dict, "an object")
    prov = _need(doc, "provenance", path, "", dict, "an object")
    scen = _need(doc, "scenarios", path, "", list, "a list of scenario records")
    if not scen:
        raise ResultFileError(path, "scenarios", "empty (expected at least one scenario)")

    cells: dict[tuple[int, str], dict[str, float]] = {}
    sweeps: dict[str, tuple[str, float] | None] = {}
    for i, rec in enumerate(scen):
        where = f"scenarios[{i}]"
        if not isinstance(rec, dict):
            raise ResultFileError(path, where, "not an object")
        sid = _need(rec, "id", path, where, str, "a scenario id")
        run = _need(rec, "run", path, where, int, "a run index >= 0")
        if run < 0:
            raise ResultFileError(path, f"{where}.run", f"{run} is outside the allowed range >= 0")
        met = _need(rec, "metrics", path, where, dict, "an object")
        if (run, sid) in cells:
            raise ResultFileError(path, where, f"duplicate scenario {sid!r} of run {run}")
        cells[(run, sid)] = {
            name: _metric(met.get(name), kind, path, f"{where}.metrics.{name}")
            if name in met else _missing(path, f"{where}.metrics.{name}", kind)
            for name, kind in METRICS.items()
        }
        sw = None
        if "sweep" in rec and rec["sweep"] is not None:
            sw_name = _need(rec["sweep"], "name", path, f"{where}.sweep", str, "a sweep name") \
                if isinstance(rec["sweep"], dict) else _bad(path, f"{where}.sweep", rec["sweep"])
            sw_val = _need(rec["sweep"], "value", path, f"{where}.sweep", (int, float),
                           "a number")
            if isinstance(sw_val, bool) or not math.isfinite(sw_val):
                raise ResultFileError(path, f"{where}.sweep.value", f"{sw_val!r} is not a number")
            sw = (sw_name, float(sw_val))
        if sid in sweeps and sweeps[sid] != sw:
            raise ResultFileError(path, f"{where}.sweep",
                                  f"{sw!r} differs from {sweeps[sid]!r} in another run of {sid!r}")
        sweeps[sid] = sw

    compute = _compute_counts(scen, path)
    ids = tuple(sorted({sid for _, sid in cells}))
    runs = sorted({run for run, _ in cells})
    if runs != list(range(len(runs))):
        raise ResultFileError(path, "scenarios[].run",
                              f"runs {runs}: expected every index 0..{len(runs) - 1}")
    for run in runs:
        for sid in ids:
            if (run, sid) not in cells:
                raise ResultFileError(path, "scenarios",
                                      f"run {run} has no scenario {sid!r} (every run must score "
                                      "every scenario)")
    metrics = {
        name: np.array([[cells[(r, s)][name] for s in ids] for r in runs], dtype=float)
        for name in METRICS
    }
    return RunResult(
        path=path,
        entry=_need(entry, "name", path, "entry", str, "the entry name"),
        kind=_need(entry, "kind", path, "entry", str, "the entry kind"),
        task=_need(doc, "task", path, "", str, "the task name"),
        env_id=str(doc.get("env_id", "")),
        backend=_need(doc, "backend", path, "", str, "the backend name"),
        suite=_need(suite, "name", path, "suite", str, "the suite name"),
        suite_version=_need(suite, "version", path, "suite", int, "the suite version"),
        suite_hash=_need(suite, "hash", path, "suite", str, "the suite content hash"),
        commit=_need(prov, "commit", path, "provenance", str, "the commit"),
        scenario_ids=ids,
        metrics=metrics,
        sweeps=tuple(sweeps[s] for s in ids),
        trajectory_groups=_trajectory_groups(path.parent),
        compute=compute,
        backend_model=("not recorded" if doc.get("backend_model") is None
                       else json.dumps(doc["backend_model"], sort_keys=True, separators=(", ", ": "))),
    )


#: the compute counts a scenario record's ``"compute"`` must carry (integers >= 0)
COMPUTE_COUNTS = ("solves", "iterations", "fallbacks", "slack_steps")


def _compute_counts(scen: list, path: Path) -> dict[str, int] | None:
    """Sum of the records' ``compute`` counts, None where no record has ``compute``; a file
    where only some records have it, or with a bad count, is malformed."""
    have = [isinstance(rec, dict) and rec.get("compute") is not None for rec in scen]
    if not any(have):
        return None
    tot = dict.fromkeys(COMPUTE_COUNTS, 0)
    for i, rec in enumerate(scen):
        where = f"scenarios[{i}].compute"
        c = rec.get("compute")
        if not isinstance(c, dict):
            raise ResultFileError(path, where, "missing in this record while other records have it "
                                  "(an entry reports its compute in every scenario or in none)")
        for k in COMPUTE_COUNTS:
            v = c.get(k)
            if isinstance(v, bool) or not isinstance(v, int) or v < 0:
                raise ResultFileError(path, f"{where}.{k}", f"{v!r} is not an integer >= 0")
            tot[k] += v
    return tot


def _missing(path: Path, name: str, kind: str):
    raise ResultFileError(path, name, "missing" + (" (expected true/false)" if kind == "flag"
                                                 else " (expected a number)"))


def _bad(path: Path, name: str, val):
    raise ResultFileError(path, name, f"{val!r} is not an object {{name, value}}")


def load_results(results_dir) -> list[RunResult]:
    """Every ``<results_dir>/*/result.json``, checked; :class:`NoResultsError` if there is none.

    Refuses two files for the same (suite, task, backend, entry) and one suite name with two
    content hashes (:class:`ResultFileError` naming both files).
    """
    root = Path(results_dir)
    if not root.is_dir():
        raise NoResultsError(f"no results directory {root}: run 'cmd-bench eval' first "
                             "(or pass --results DIR)")
    files = sorted(root.glob(f"*/{RESULT_FILE}"))
    if not files:
        raise NoResultsError(f"no result files ({root}/*/{RESULT_FILE}) found: run "
                             "'cmd-bench eval' first (or pass --results DIR)")
    results = [load_result(f) for f in files]
    seen: dict[tuple, RunResult] = {}
    hashes: dict[str, RunResult] = {}
    for r in results:
        key = (r.suite, r.task, r.backend, r.entry)
        if key in seen:
            raise ResultFileError(r.path, "entry.name",
                                  f"{r.entry!r} on {r.suite}/{r.task}/{r.backend} is also in "
                                  f"{seen[key].path}: keep one of them")
        seen[key] = r
        first = hashes.setdefault(r.suite, r)
        if first.suite_hash != r.suite_hash or first.suite_version != r.suite_version:
            raise ResultFileError(r.path, "suite.hash",
                                  f"suite {r.suite!r} v{r.suite_version} hash {r.suite_hash[:12]} "
                                  f"differs from v{first.suite_version} hash "
                                  f"{first.suite_hash[:12]} in {first.path}: re-run the older "
                                  "results on the current suite")
    return results


# ------------------------------------------------------------------------------------- tables
@dataclass(frozen=True)
class Row:
    """One entry's line in a table."""

    rank: int
    entry: str
    kind: str
    runs: int
    scenarios: int
    iqm: aggregate.Interval
    mean: aggregate.Interval
    within_bounds: float
    worst_violation: float
    falls: int
    episodes: int
    effort_rms: float
    p_improvement: float | None
    fidelity_gap: float | None
    commit: str
    #: solver iterations per control step (None: the entry does not report its compute)
    iterations_per_step: float | None = None
    #: control steps that fell back to the previous plan (None: not reported)
    fallbacks: int | None = None


@dataclass(frozen=True)
class Table:
    """The ranked rows of one suite x task x backend."""

    suite: str
    suite_version: int
    suite_hash: str
    task: str
    backend: str
    scenario_ids: tuple[str, ...]
    rows: tuple[Row, ...]
    results: tuple[RunResult, ...] = field(repr=False, default=())

    @property
    def key(self) -> str:
        return _safe(f"{self.suite}--{self.task}--{self.backend}")

    @property
    def commits(self) -> tuple[str, ...]:
        return tuple(sorted({r.commit for r in self.rows}))

    @property
    def backend_models(self) -> tuple[str, ...]:
        """The simulator settings of the table's result files (several: the table mixes models)."""
        return tuple(sorted({r.backend_model for r in self.results}))

    @property
    def has_sweeps(self) -> bool:
        return any(s is not None for r in self.results for s in r.sweeps)


def _safe(name: str) -> str:
    return re.sub(r"[^A-Za-z0-9._-]", "_", name)


def _table_order(key: tuple[str, str, str]):
    suite, task, backend = key
    b = BACKEND_ORDER.index(backend) if backend in BACKEND_ORDER else len(BACKEND_ORDER)
    return (suite != LEAD_SUITE, suite, task, b, backend)


def build_tables(
    results: Sequence[RunResult],
    *,
    reps: int = aggregate.DEFAULT_REPS,
    seed: int = aggregate.DEFAULT_SEED,
    progress=None,
) -> list[Table]:
    """Group ``results`` by suite x task x backend and rank each group (see module docstring).

    ``progress(done, total, label)``, if given, is called once per entry aggregated.
    """
    groups: dict[tuple[str, str, str], list[RunResult]] = {}
    for r in results:
        groups.setdefault((r.suite, r.task, r.backend), []).append(r)
    total, done = len(results), 0
    tables: list[Table] = []
    for key in sorted(groups, key=_table_order):
        members = sorted(groups[key], key=lambda r: r.entry)
        base = next((r for r in members if r.entry == BASELINE_ENTRY), None)
        stats = []
        for r in members:
            if base is not None and r.scenario_ids != base.scenario_ids:
                raise ResultFileError(
                    r.path, "scenarios",
                    f"scenario ids differ from {base.path} ({len(r.scenario_ids)} vs "
                    f"{len(base.scenario_ids)}): entries of one table must score the same "
                    "scenarios",
                )
            ci = aggregate.interval_estimates(r.metrics["tracking_score"], reps=reps, seed=seed)
            poi = None
            if base is not None:
                poi = aggregate.probability_of_improvement(
                    r.metrics["tracking_score"], base.metrics["tracking_score"],
                    lower_is_better=True)
            stats.append((r, ci, poi))
            done += 1
            if progress is not None:
                progress(done, total, f"{key[0]}/{key[1]}/{key[2]}/{r.entry}")
        stats.sort(key=lambda s: (float(np.mean(s[0].metrics["fell"])), s[1]["iqm"].point, s[0].entry))
        rows = tuple(
            Row(
                rank=i + 1, entry=r.entry, kind=r.kind, runs=r.runs,
                scenarios=len(r.scenario_ids), iqm=ci["iqm"], mean=ci["mean"],
                within_bounds=aggregate.mean(r.metrics["within_bounds_frac"]),
                worst_violation=float(np.max(r.metrics["worst_violation"])),
                falls=int(r.metrics["fell"].sum()), episodes=int(r.metrics["fell"].size),
                effort_rms=aggregate.mean(r.metrics["effort_rms"]),
                p_improvement=poi, fidelity_gap=None, commit=r.commit,
                iterations_per_step=_per_step(r.compute),
                fallbacks=None if r.compute is None else int(r.compute["fallbacks"]),
            )
            for i, (r, ci, poi) in enumerate(stats)
        )
        suite, task, backend = key
        tables.append(Table(suite, members[0].suite_version, members[0].suite_hash, task,
                            backend, members[0].scenario_ids, rows, tuple(members)))
    return _with_fidelity_gaps(tables)


def _per_step(compute) -> float | None:
    if compute is None or compute["solves"] == 0:
        return None
    return compute["iterations"] / compute["solves"]


def _with_fidelity_gaps(tables: list[Table]) -> list[Table]:
    analytic = {(t.suite, t.task, row.entry): row.iqm.point
                for t in tables if t.backend == "analytic" for row in t.rows}
    out = []
    for t in tables:
        if t.backend == "mujoco":
            rows = []
            for row in t.rows:
                ref = analytic.get((t.suite, t.task, row.entry))
                gap = None
                if ref is not None and ref > 0 and math.isfinite(ref):
                    gap = row.iqm.point / ref
                rows.append(replace(row, fidelity_gap=gap))
            t = replace(t, rows=tuple(rows))
        out.append(t)
    return out


def robustness_curves(table: Table) -> dict[str, dict[str, list[tuple[float, float, int, int]]]]:
    """sweep name -> entry -> ``[(value, mean tracking score, falls, episodes), ...]`` sorted by
    value: the mean over the runs x scenarios that carry that sweep value."""
    out: dict[str, dict[str, list[tuple[float, float, int, int]]]] = {}
    for r in table.results:
        by: dict[tuple[str, float], list[int]] = {}
        for j, sw in enumerate(r.sweeps):
            if sw is not None:
                by.setdefault(sw, []).append(j)
        for (name, value), cols in sorted(by.items()):
            ts = r.metrics["tracking_score"][:, cols]
            fell = r.metrics["fell"][:, cols]
            out.setdefault(name, {}).setdefault(r.entry, []).append(
                (value, aggregate.mean(ts), int(fell.sum()), int(fell.size)))
    return out


# ---------------------------------------------------------------------------------- formatting
def fmt(x: float | None, digits: int = 3) -> str:
    """``digits`` significant digits, trailing zeros kept (``0.500``, ``12.0``, ``1.23e+03``);
    ``-`` for None, ``inf``/``nan`` spelled out."""
    if x is None:
        return "-"
    if math.isnan(x):
        return "nan"
    if math.isinf(x):
        return "inf" if x > 0 else "-inf"
    if x == 0:
        x = 0.0  # no "-0.00"
    s = f"{x:#.{digits}g}"
    return s[:-1] if s.endswith(".") else s


def fmt_fraction(x: float) -> str:
    """A fraction in [0, 1] to 3 digits that never rounds a value below 1 up to ``1.00``."""
    s = fmt(x)
    if x < 1.0 and s in ("1.00", "1.000"):
        return ">0.999"
    return s


def _ci(iv: aggregate.Interval) -> str:
    return f"{fmt(iv.point)} [{fmt(iv.low)}, {fmt(iv.high)}]"


def _rel(target: Path, start: Path) -> str:
    return Path(os.path.relpath(target, start)).as_posix()


@dataclass(frozen=True)
class Figures:
    """Where the figures of a leaderboard go, and how the markdown links them."""

    directory: Path
    link_base: str  # relative path from the markdown's folder to ``directory``

    def bars(self, t: Table) -> str:
        return f"{t.key}--bars.png"

    def profile(self, t: Table) -> str:
        return f"{t.key}--profile.png"

    def robustness(self, t: Table, sweep: str) -> str:
        return f"{t.key}--{_safe(sweep)}--robustness.png"

    def trajectory(self, r: RunResult, group: str) -> str:
        return _safe(f"trajectory--{r.run_dir.name}" + (f"--{group}" if group else "")) + ".png"

    def link(self, name: str) -> str:
        return f"{self.link_base}/{name}" if self.link_base not in ("", ".") else name


def render_markdown(tables: Sequence[Table], figures: Figures, *, reps: int, seed: int) -> str:
    """The leaderboard as markdown (deterministic for given tables)."""
    out = [
        "# Leaderboard",
        "",
        "Regenerated from the result files by `cmd-bench leaderboard`; do not edit by hand.",
        "",
        "Ranked by the fall rate (fewer falls first), then by the IQM (interquartile mean) of the "
        "tracking score (mean over the task's axes of RMS tracking error / axis scale; lower is "
        "better) over runs x scenarios. "
        f"95 % CIs: percentile, stratified bootstrap over runs ({reps} replications, seed "
        f"{seed}); for single-run entries over scenarios. *Within bounds*: mean fraction of time "
        "with every constraint within its bound. *Worst violation*: max over scenarios of "
        "value / bound. *Falls*: episodes that fell / episodes. *Effort*: mean RMS wheel "
        f"torque. *P(better)*: probability of improvement over `{BASELINE_ENTRY}` on the "
        "tracking score. *Fidelity gap*: MuJoCo IQM / analytic IQM of the same entry. "
        + ("*Solver iterations / step*, *fallbacks* (tables with an entry that reports its "
           "compute): solver iterations per control step and steps that fell back to the previous "
           "plan; milliseconds per step are machine-dependent and kept out of this file "
           "(`results/timings/leaderboard-compute.md`, untracked). "
           if any(row.iterations_per_step is not None for t in tables for row in t.rows) else "")
        + "Conventions: `cmd_env/evaluation/leaderboard.py`.",
    ]
    for t in tables:
        mj = t.backend == "mujoco"
        runs = sorted({r.runs for r in t.rows})
        out += [
            "",
            f"## {t.task} · {t.backend} · suite {t.suite}",
            "",
            f"Suite `{t.suite}` v{t.suite_version} (sha256 `{t.suite_hash[:12]}`), "
            f"{len(t.scenario_ids)} scenarios, {' or '.join(map(str, runs))} run(s) per entry; "
            f"result files from commit{'s' if len(t.commits) > 1 else ''} "
            + ", ".join(f"`{c}`" for c in t.commits) + "."
            + (" MuJoCo model" + ("s" if len(t.backend_models) > 1 else "") + ": "
               + "; ".join(f"`{m}`" for m in t.backend_models) + "." if mj else ""),
            "",
        ]
        head = ["#", "entry", "kind", "runs", "tracking score IQM [95 % CI]",
                "mean [95 % CI]", "within bounds", "worst violation", "falls",
                "effort RMS [N m]", "P(better)"]
        if mj:
            head.append("fidelity gap")
        comp = any(row.iterations_per_step is not None for row in t.rows)
        if comp:
            head += ["solver iterations / step", "fallbacks"]
        out.append("| " + " | ".join(head) + " |")
        out.append("|" + "|".join(["---:", "---", "---", "---:"] + ["---:"] * (len(head) - 4))
                   + "|")
        for row in t.rows:
            cells = [str(row.rank), f"`{row.entry}`", row.kind, str(row.runs), _ci(row.iqm),
                     _ci(row.mean), fmt_fraction(row.within_bounds),
                     f"{fmt(row.worst_violation)}x", f"{row.falls}/{row.episodes}",
                     fmt(row.effort_rms), fmt(row.p_improvement)]
            if mj:
                cells.append(fmt(row.fidelity_gap))
            if comp:
                cells += [fmt(row.iterations_per_step), "-" if row.fallbacks is None else str(row.fallbacks)]
            out.append("| " + " | ".join(cells) + " |")
        links = [f"[bars with CIs]({figures.link(figures.bars(t))})",
                 f"[performance profile]({figures.link(figures.profile(t))})"]
        curves = robustness_curves(t) if t.has_sweeps else {}
        for sweep in curves:
            links.append(f"[robustness: {sweep}]({figures.link(figures.robustness(t, sweep))})")
        for r in t.results:
            for g in r.trajectory_groups:
                label = f"trajectory: {r.entry}" + (f" {g}" if g else "")
                links.append(f"[{label}]({figures.link(figures.trajectory(r, g))})")
        out += ["", "Figures: " + " · ".join(links) + "."]
        for sweep, per_entry in curves.items():
            values = sorted({v for pts in per_entry.values() for v, *_ in pts})
            out += ["", f"Robustness, mean tracking score vs `{sweep}` "
                        "(falls/episodes where any fell):", ""]
            out.append("| entry | " + " | ".join(fmt(v) for v in values) + " |")
            out.append("|---|" + "---:|" * len(values))
            for row in t.rows:
                pts = {v: (m, f, n) for v, m, f, n in per_entry.get(row.entry, [])}
                cells = []
                for v in values:
                    if v not in pts:
                        cells.append("-")
                        continue
                    m, f, n = pts[v]
                    cells.append(fmt(m) + (f", {f}/{n} fell" if f else ""))
                out.append(f"| `{row.entry}` | " + " | ".join(cells) + " |")
    return "\n".join(out) + "\n"


CSV_COLUMNS = (
    "suite", "suite_version", "suite_hash", "task", "backend", "rank", "entry", "kind", "runs",
    "scenarios", "tracking_iqm", "tracking_iqm_low", "tracking_iqm_high", "tracking_mean",
    "tracking_mean_low", "tracking_mean_high", "within_bounds_mean", "worst_violation_max",
    "falls", "episodes", "effort_rms_mean", "p_improvement_vs_backstepping", "fidelity_gap",
    "commit", "solver_iterations_per_step", "solver_fallbacks",
)


def _num(x: float | None) -> str:
    return "" if x is None else fmt(x, 6)


def render_csv(tables: Sequence[Table]) -> str:
    """One row per table x entry (6 significant digits; empty cell for not applicable)."""
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(CSV_COLUMNS)
    for t in tables:
        for r in t.rows:
            w.writerow([
                t.suite, t.suite_version, t.suite_hash, t.task, t.backend, r.rank, r.entry,
                r.kind, r.runs, r.scenarios, _num(r.iqm.point), _num(r.iqm.low),
                _num(r.iqm.high), _num(r.mean.point), _num(r.mean.low), _num(r.mean.high),
                _num(r.within_bounds), _num(r.worst_violation), r.falls, r.episodes,
                _num(r.effort_rms), _num(r.p_improvement), _num(r.fidelity_gap), r.commit,
                _num(r.iterations_per_step), "" if r.fallbacks is None else r.fallbacks,
            ])
    return buf.getvalue()


# ------------------------------------------------------------------------------------- writing
@dataclass(frozen=True)
class Written:
    """What :func:`write_leaderboard` wrote."""

    markdown: Path
    csv: Path
    figures: tuple[Path, ...]
    tables: tuple[Table, ...]


def write_leaderboard(
    results_dir,
    out,
    figures_dir,
    *,
    plots: bool = True,
    reps: int = aggregate.DEFAULT_REPS,
    seed: int = aggregate.DEFAULT_SEED,
    progress=None,
) -> Written:
    """Load, rank, write ``out`` (markdown), ``out`` with suffix ``.csv``, and (``plots``) the
    figures under ``figures_dir``. Files are written atomically."""
    from cmd_env.provenance import write_atomic

    out = Path(out)
    figures_dir = Path(figures_dir)
    results = load_results(results_dir)
    tables = build_tables(results, reps=reps, seed=seed, progress=progress)
    figs = Figures(figures_dir, _rel(figures_dir, out.parent if str(out.parent) else Path(".")))
    md = render_markdown(tables, figs, reps=reps, seed=seed)
    csv_path = out.with_suffix(".csv")
    write_atomic(out, md)
    write_atomic(csv_path, render_csv(tables))
    timing_md = render_compute_timings(results)
    if timing_md is not None:  # untracked (results/timings/ is git-ignored): wall-clock figures
        write_atomic(out.parent / "timings" / "leaderboard-compute.md", timing_md)
    written: list[Path] = []
    if plots:
        from cmd_env.evaluation import plots as plotting

        written = plotting.write_figures(tables, figs, reps=reps, seed=seed, progress=progress)
    return Written(out, csv_path, tuple(written), tuple(tables))


def render_compute_timings(results: Sequence[RunResult]) -> str | None:
    """Wall-clock compute per control step of the entries that report it, from each run
    directory's untracked ``timings.json`` (``solve_ms_median`` / ``solve_ms_p99`` per scenario):
    the median over scenarios of the per-scenario medians, the max of the p99s, and whether
    that p99 fits the control period. Not deterministic (machine, load): written only to the
    untracked ``results/timings/``. None where no run has such timings."""
    lines = []
    for r in sorted(results, key=lambda r: (_table_order((r.suite, r.task, r.backend)), r.entry)):
        f = r.run_dir / "timings.json"
        if r.compute is None or not f.is_file():
            continue
        try:
            tim = json.loads(f.read_text(encoding="utf-8"))
        except (OSError, json.JSONDecodeError):
            continue
        med = [t["solve_ms_median"] for t in tim if isinstance(t, dict) and t.get("solve_ms_median") is not None]
        p99 = [t["solve_ms_p99"] for t in tim if isinstance(t, dict) and t.get("solve_ms_p99") is not None]
        per = [t.get("period_ms") for t in tim if isinstance(t, dict) and t.get("period_ms")]
        load = [t["load_1min"] for t in tim if isinstance(t, dict) and t.get("load_1min") is not None]
        if not med:
            continue
        period = float(per[0]) if per else float("nan")
        worst = max(p99) if p99 else float("nan")
        lines.append(f"| {r.suite} | {r.task} | {r.backend} | `{r.entry}` | {period:g} | {float(np.median(med)):.1f} | "
                     f"{worst:.1f} | {'yes' if worst <= period else 'no'} | {fmt(_per_step(r.compute))} | "
                     f"{f'{min(load):.1f}-{max(load):.1f}' if load else '-'} |")
    if not lines:
        return None
    head = ["# Compute time per control step (untracked: wall clock on the machine that ran each result)", "",
            "From each run's `timings.json` (written by `cmd-bench eval` beside `result.json`): median over "
            "scenarios of the per-scenario median solve time, the largest per-scenario p99, and the range of "
            "the machine's 1-minute load average at the end of the scenarios (on a shared machine the wall "
            "clock includes waiting for a core).", "",
            "| suite | task | backend | entry | period [ms] | median [ms] | worst p99 [ms] | p99 <= period "
            "| iterations / step | load |", "|---|---|---|---|---:|---:|---:|---|---:|---:|"]
    return "\n".join(head + lines) + "\n"


def _parser() -> argparse.ArgumentParser:
    from cmd_env import results_dir

    res = results_dir()
    p = argparse.ArgumentParser(
        prog="cmd-bench leaderboard",
        description="Regenerate the leaderboard (markdown + CSV + figures) from the result "
                    "files written by 'cmd-bench eval'.",
    )
    p.add_argument("--results", type=Path, default=res / "runs", metavar="DIR",
                   help="directory of run directories holding result.json (default: %(default)s)")
    p.add_argument("--out", type=Path, default=res / "leaderboard.md", metavar="FILE",
                   help="markdown file; the CSV goes beside it (default: %(default)s)")
    p.add_argument("--figures", type=Path, default=res / "figures" / "leaderboard",
                   metavar="DIR", help="figure directory (default: %(default)s)")
    p.add_argument("--no-plots", action="store_true",
                   help="write only the markdown and the CSV (the markdown still links figures)")
    p.add_argument("--reps", type=int, default=aggregate.DEFAULT_REPS,
                   help="bootstrap replications (default: %(default)s)")
    p.add_argument("--quiet", action="store_true", help="print nothing but errors")
    return p


def main(argv: Sequence[str] | None = None) -> int:
    """``cmd-bench leaderboard``: returns 0, or 1 with one line on stderr for a user error."""
    ns = _parser().parse_args(list(sys.argv[1:] if argv is None else argv))
    say = (lambda *a: None) if ns.quiet else (lambda *a: print(*a, flush=True))

    def progress(done: int, total: int, label: str) -> None:
        say(f"[{done}/{total}] {label}")

    try:
        if ns.reps < 10:
            raise ParameterError("--reps", ns.reps, "an integer >= 10")
        w = write_leaderboard(ns.results, ns.out, ns.figures, plots=not ns.no_plots,
                              reps=ns.reps, progress=progress)
    except CMDError as exc:
        print(f"cmd-bench leaderboard: error: {exc}", file=sys.stderr)
        return 1
    n_rows = sum(len(t.rows) for t in w.tables)
    say(f"wrote {w.markdown} and {w.csv}: {len(w.tables)} tables, {n_rows} rows"
        + (f"; {len(w.figures)} figures under {ns.figures}" if w.figures else ""))
    return 0


if __name__ == "__main__":
    sys.exit(main())
