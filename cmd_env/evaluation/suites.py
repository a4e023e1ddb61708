"""Scenario suites: versioned YAML files under ``configs/suites/``, expanded to frozen scenarios.

A suite file (``configs/suites/<name>.yaml``)::

    name: standard
    version: 1
    grid_dt: 0.01                 # common scoring grid [s]
    tasks:
      BodyVelocity:
        duration: 10.0            # default scenario length [s]
        tracking_scale: [0.5, 0.5, 2.0]   # per error axis (metrics.score)
        env: {}                   # env keyword arguments for every scenario of the task
        scenarios:                # explicit scenarios
          - id: fig5
            reference: [[0.0, 1.0, 1.0, 4.0]]    # rows [t_start, r_0, r_1, r_2]
            duration: 30.0
            init: {p: [0, 0, 0, 0], v: [0, 0, 0, 0]}
            env: {constraints: {theta_bar_p: 0.6}}
            seed: 7               # env seed (noise, pushes); default: the suite's base seed
            window: [0.0, 30.0]   # scored time window [s] (default: the whole scenario)
        random:                   # seeded random scenarios, expanded deterministically
          - prefix: rand
            count: 8
            seed: 1000
            segments: 3
            segment_duration: [2.0, 4.0]
            ref_max: [0.5, 0.5, 2.0]     # uniform in [-max, max] per axis
            init_theta_p: 0.05           # initial lean uniform in [-x, x] [rad]
        sweeps:                   # robustness curves: one scenario per (value, base scenario)
          - name: m_p_scale
            values: [0.8, 1.0, 1.2]
            env: {params: {m_p: "{paper.m_p * value}"}}   # "{...}": evaluated with `value`,
                                                          # `paper`, `prototype` (CMDParams), `math`;
                                                          # "{int(...)}" gives an integer
            base: [fig5]

Users add scenarios without code. The file's SHA-256 (of its bytes) is recorded in every result.
Random draws use ``numpy.random.default_rng(seed)`` (PCG64; stable across numpy versions).
"""

from __future__ import annotations

import copy
import hashlib
import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from cmd_env.errors import ParameterError

TASKS = ("Balance", "BodyVelocity", "InertialVelocity", "Position", "Trajectory")
VELOCITY_TASKS = ("BodyVelocity", "InertialVelocity")
DEFAULT_SEED = 1000


@dataclass(frozen=True)
class Scenario:
    """One frozen scenario of a task."""

    id: str
    task: str
    duration: float
    seed: int
    reference: tuple | None = None  #: rows (t_start, r0, r1, r2); None: the env's own draw
    init_p: tuple | None = None
    init_v: tuple | None = None
    env: dict = field(default_factory=dict, hash=False, compare=False)
    window: tuple | None = None
    sweep: dict | None = field(default=None, hash=False, compare=False)

    def reference_at(self, t: np.ndarray) -> np.ndarray:
        """The reference (len(t), 3) at times ``t`` (zeros without a schedule)."""
        t = np.asarray(t, dtype=float)
        if self.reference is None:
            return np.zeros((len(t), 3))
        rows = np.asarray(self.reference, dtype=float)
        seg = np.searchsorted(rows[:, 0], t + 1e-9, side="right") - 1
        return rows[np.clip(seg, 0, len(rows) - 1), 1:]

    def reset_options(self) -> dict:
        o = {}
        if self.init_p is not None:
            o["p"] = list(self.init_p)
        if self.init_v is not None:
            o["v"] = list(self.init_v)
        if self.reference is not None:
            o["reference"] = [list(r) for r in self.reference]
        return o


@dataclass(frozen=True)
class TaskSuite:
    task: str
    tracking_scale: tuple
    scenarios: tuple


@dataclass(frozen=True)
class Suite:
    name: str
    version: int
    hash: str
    grid_dt: float
    tasks: dict  #: task name -> TaskSuite
    path: str = ""

    def task(self, name: str) -> TaskSuite:
        if name not in self.tasks:
            raise ParameterError("task", name, f"a task of suite {self.name!r}: {sorted(self.tasks)}")
        return self.tasks[name]

    def provenance(self) -> dict:
        return {"name": self.name, "version": self.version, "hash": self.hash}


def suites_dir() -> Path:
    from cmd_env import configs_dir

    return configs_dir() / "suites"


def available() -> list[str]:
    return sorted(p.stem for p in suites_dir().glob("*.yaml"))


def _num(where, x, lo=None, hi=None, integer=False):
    if isinstance(x, bool) or not isinstance(x, (int, float)) or (integer and not float(x).is_integer()):
        raise ParameterError(where, x, "an integer" if integer else "a number")
    x = int(x) if integer else float(x)
    if not math.isfinite(x) or (lo is not None and x < lo) or (hi is not None and x > hi):
        raise ParameterError(where, x, f"[{lo}, {hi}]")
    return x


def _vec(where, x, n):
    if not isinstance(x, (list, tuple)) or len(x) != n:
        raise ParameterError(where, x, f"a list of {n} numbers")
    return tuple(_num(f"{where}[{i}]", v) for i, v in enumerate(x))


def _rows(where, x):
    if not isinstance(x, (list, tuple)) or not x:
        raise ParameterError(where, x, "a non-empty list of rows [t_start, r_0, r_1, r_2]")
    rows = tuple(_vec(f"{where}[{i}]", r, 4) for i, r in enumerate(x))
    if rows[0][0] != 0 or any(b[0] <= a[0] for a, b in zip(rows, rows[1:])):
        raise ParameterError(where, [r[0] for r in rows], "starts 0, then strictly increasing [s]")
    return rows


def _check_keys(where, d, allowed):
    if not isinstance(d, dict):
        raise ParameterError(where, d, "a mapping")
    for k in d:
        if k not in allowed:
            import difflib

            near = difflib.get_close_matches(str(k), allowed, n=1)
            raise ParameterError(f"{where}.{k}", d[k], f"one of the keys {sorted(allowed)}",
                                 f"did you mean {near[0]!r}?" if near else "")


def _substitute(obj, value):
    """Evaluate ``"{expr}"`` strings of a sweep's env overrides with ``value`` bound."""
    if isinstance(obj, dict):
        return {k: _substitute(v, value) for k, v in obj.items()}
    if isinstance(obj, list):
        return [_substitute(v, value) for v in obj]
    if isinstance(obj, str) and obj.startswith("{") and obj.endswith("}"):
        from cmd_env.model import CMDParams

        ns = {"value": value, "paper": CMDParams.paper(), "prototype": CMDParams.prototype(), "int": int,
              "abs": abs, "min": min, "max": max}
        x = float(eval(obj[1:-1], {"__builtins__": {}, "math": math}, ns))  # noqa: S307 (suite files are trusted input)
        return int(x) if x.is_integer() and "int" in obj[1:4] else x
    return obj


def _merge(a: dict, b: dict) -> dict:
    out = copy.deepcopy(a)
    for k, v in b.items():
        out[k] = _merge(out[k], v) if isinstance(v, dict) and isinstance(out.get(k), dict) else copy.deepcopy(v)
    return out


def _scenario(where, task, d, defaults) -> Scenario:
    _check_keys(where, d, ["id", "reference", "duration", "init", "env", "seed", "window"])
    if "id" not in d or not isinstance(d["id"], str) or not d["id"]:
        raise ParameterError(where + ".id", d.get("id"), "a non-empty string")
    dur = _num(where + ".duration", d.get("duration", defaults["duration"]), 1e-3, 3600.0)
    ref = _rows(where + ".reference", d["reference"]) if "reference" in d else None
    init = d.get("init", {}) or {}
    _check_keys(where + ".init", init, ["p", "v"])
    win = d.get("window")
    if win is not None:
        win = _vec(where + ".window", win, 2)
        if not 0 <= win[0] < win[1] <= dur:
            raise ParameterError(where + ".window", list(win), f"0 <= start < stop <= duration {dur}")
    return Scenario(
        id=d["id"], task=task, duration=dur,
        seed=_num(where + ".seed", d.get("seed", defaults["seed"]), 0, 2**63, integer=True),
        reference=ref,
        init_p=_vec(where + ".init.p", init["p"], 4) if "p" in init else None,
        init_v=_vec(where + ".init.v", init["v"], 4) if "v" in init else None,
        env=_merge(defaults["env"], d.get("env", {}) or {}), window=win,
    )


def _random(where, task, d, defaults) -> list[Scenario]:
    _check_keys(where, d, ["prefix", "count", "seed", "segments", "segment_duration", "ref_max", "init_theta_p",
                           "duration", "env"])
    count = _num(where + ".count", d.get("count", 1), 1, 10000, integer=True)
    seed = _num(where + ".seed", d.get("seed", DEFAULT_SEED), 0, 2**63, integer=True)
    nseg = _num(where + ".segments", d.get("segments", 1), 1, 1000, integer=True)
    sd = _vec(where + ".segment_duration", d.get("segment_duration", [defaults["duration"]] * 2), 2)
    if not 0 < sd[0] <= sd[1]:
        raise ParameterError(where + ".segment_duration", list(sd), "0 < low <= high [s]")
    rmax = _vec(where + ".ref_max", d.get("ref_max", [0.0, 0.0, 0.0]), 3)
    th = _num(where + ".init_theta_p", d.get("init_theta_p", 0.0), 0.0, 0.5)
    prefix = d.get("prefix", "rand")
    g = np.random.default_rng(seed)
    out = []
    for k in range(count):
        durs = sd[0] + (sd[1] - sd[0]) * g.random(nseg)
        vals = (2 * g.random((nseg, 3)) - 1) * np.asarray(rmax)
        starts = np.concatenate([[0.0], np.cumsum(durs)[:-1]])
        th0 = (2 * g.random() - 1) * th
        dur = float(d.get("duration", defaults["duration"]))
        rows = [[round(float(s), 6)] + [round(float(x), 6) for x in v] for s, v in zip(starts, vals)]
        out.append(_scenario(f"{where}[{k}]", task, {"id": f"{prefix}-{k:02d}", "reference": rows,
                                                      "duration": round(dur, 6), "seed": seed + k,
                                                      "init": {"p": [0, 0, 0, round(float(th0), 6)], "v": [0, 0, 0, 0]},
                                                      "env": d.get("env", {}) or {}}, defaults))
    return out


def load(name_or_path) -> Suite:
    """Load and expand a suite by name (``configs/suites/<name>.yaml``) or path."""
    import yaml

    p = Path(name_or_path)
    if not p.suffix:
        p = suites_dir() / f"{name_or_path}.yaml"
        if not p.exists():
            raise ParameterError("suite", name_or_path, f"one of {available()} or a path to a suite YAML")
    if not p.exists():
        raise ParameterError("suite", str(p), "an existing suite YAML file")
    raw = p.read_bytes()
    try:
        d = yaml.safe_load(raw)
    except yaml.YAMLError as e:
        raise ParameterError(f"suite file {p}", "unparsable", f"valid YAML ({str(e).splitlines()[0]})") from None
    where = p.name
    _check_keys(where, d, ["name", "version", "grid_dt", "tasks", "description"])
    grid = _num(where + ".grid_dt", d.get("grid_dt", 0.01), 1e-4, 1.0)
    tasks = {}
    for task, td in (d.get("tasks") or {}).items():
        w = f"{where}.tasks.{task}"
        if task not in TASKS:
            raise ParameterError(w, task, f"one of {TASKS}")
        _check_keys(w, td, ["duration", "tracking_scale", "env", "scenarios", "random", "sweeps", "seed"])
        n_err = 4 if task == "Balance" else 3
        scale = _vec(w + ".tracking_scale", td.get("tracking_scale", [1.0] * n_err), n_err)
        if min(scale) <= 0:
            raise ParameterError(w + ".tracking_scale", list(scale), "positive numbers")
        defaults = {"duration": _num(w + ".duration", td.get("duration", 10.0), 1e-3, 3600.0),
                    "env": td.get("env", {}) or {}, "seed": td.get("seed", DEFAULT_SEED)}
        scen = [_scenario(f"{w}.scenarios[{i}]", task, s, defaults) for i, s in enumerate(td.get("scenarios") or [])]
        for i, r in enumerate(td.get("random") or []):
            scen += _random(f"{w}.random[{i}]", task, r, defaults)
        by_id = {s.id: s for s in scen}
        for i, sw in enumerate(td.get("sweeps") or []):
            ws = f"{w}.sweeps[{i}]"
            _check_keys(ws, sw, ["name", "values", "env", "base"])
            base = sw.get("base") or list(by_id)
            for b in base:
                if b not in by_id:
                    raise ParameterError(ws + ".base", b, f"a scenario id of {task}: {sorted(by_id)}")
            for v in sw.get("values") or []:
                v = _num(ws + ".values[]", v)
                for b in base:
                    s = by_id[b]
                    env = _merge(s.env, _substitute(sw.get("env", {}) or {}, v))
                    scen.append(Scenario(id=f"{b}@{sw['name']}={v:g}", task=task, duration=s.duration, seed=s.seed,
                                         reference=s.reference, init_p=s.init_p, init_v=s.init_v, env=env,
                                         window=s.window, sweep={"name": sw["name"], "value": v, "base": b}))
        ids = [s.id for s in scen]
        if len(set(ids)) != len(ids):
            dup = sorted({i for i in ids if ids.count(i) > 1})
            raise ParameterError(w + ".scenarios", dup, "unique scenario ids")
        for s in scen:
            if round(s.duration / grid) * grid - s.duration > 1e-9 * max(1.0, s.duration) or s.duration < grid:
                raise ParameterError(f"{w}.{s.id}.duration", s.duration, f"a multiple of grid_dt = {grid} s")
        tasks[task] = TaskSuite(task, scale, tuple(scen))
    return Suite(name=str(d.get("name", p.stem)), version=_num(where + ".version", d.get("version", 1), 0, 10**6, True),
                 hash=hashlib.sha256(raw).hexdigest(), grid_dt=grid, tasks=tasks, path=str(p))
