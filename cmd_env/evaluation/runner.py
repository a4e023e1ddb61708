"""The runner: one code path that scores every entry on a suite's frozen scenarios.

``evaluate(entry, suite, task, backend)`` runs each scenario of the task in a fresh env built
at **the entry's control period** (``dt``), through the Gymnasium API only (``reset(seed,
options)`` with the scenario's initial state and reference schedule, ``predict`` -> ``step``),
samples ``info`` on the suite's common grid and scores the record with
:mod:`cmd_env.evaluation.metrics`. The same code runs on the analytic and the MuJoCo backend
(the IDs ``cmd_env/<Task>-v0`` and ``cmd_env/<Task>-MuJoCo-v0``).

Output (``results/runs/<run_id>/``, written atomically, deterministic: same inputs -> the same
bytes): ``result.json`` (provenance, every scenario's metrics), ``result.csv`` (one row per
scenario) and the untracked ``timings.json`` (compute time per step). An entry whose policy
has ``episode_stats() -> (counts, timings)`` (the MPC) adds ``"compute": counts`` to each
scenario record (deterministic: solver iterations, fallbacks, ...) and ``timings`` to the
scenario's line of ``timings.json`` (wall clock: solve ms median/p99). Finished scenarios are kept
in ``.resume/`` while a run is under way, so an interrupted run leaves no partial result file
and ``resume=True`` skips the finished scenarios; the folder is removed when the run completes.
"""

from __future__ import annotations

import csv
import importlib
import io
import json
import math
import os
import shutil
import time
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from cmd_env.errors import ConvergenceError, InfeasibleError, ParameterError
from cmd_env.evaluation import metrics as M
from cmd_env.evaluation.suites import VELOCITY_TASKS, Scenario, Suite

FORMAT = "cmd-bench-result/1"


@dataclass(frozen=True)
class Entry:
    """What is evaluated: a name, a kind, a control period and how to build its policy.

    ``builder`` is ``"module:function"``, called as ``function(env, **args) -> Policy`` (so
    entries cross process boundaries as data). Built-in: the baselines (:func:`baseline`).

    ``runs``: an entry with several independent runs (training seeds of one learned entry) lists
    one ``args`` dict per run, each merged over ``args``; the runner scores every scenario once
    per run and records it with ``"run": r`` (the leaderboard's runs axis: IQM and CIs over
    runs x scenarios). Empty (the default): one run, ``args`` as they are.

    ``env``: env keyword arguments that are part of the entry's interface (a trained agent's
    ``action_mode`` / ``w_scale`` / ``u_scale`` / ``privileged``: what its actions and
    observations mean), merged over each scenario's env options. Never the constraint spec, the
    reward or the task: every entry is scored against the same ones. Empty for the baselines."""

    name: str
    kind: str
    dt: float
    builder: str
    args: dict = field(default_factory=dict, hash=False, compare=False)
    runs: tuple = field(default=(), hash=False, compare=False)
    env: dict = field(default_factory=dict, hash=False, compare=False)

    @property
    def n_runs(self) -> int:
        return max(1, len(self.runs))

    def run_args(self, run: int = 0) -> dict:
        if not self.runs:
            if run != 0:
                raise ParameterError("run", run, "0 (the entry has one run)")
            return dict(self.args)
        if not 0 <= run < len(self.runs):
            raise ParameterError("run", run, f"0..{len(self.runs) - 1}")
        return {**self.args, **self.runs[run]}

    def build(self, env, run: int = 0):
        mod, fn = self.builder.split(":")
        return getattr(importlib.import_module(mod), fn)(env, **self.run_args(run))

    def describe(self) -> dict:
        out = {"name": self.name, "kind": self.kind, "dt": self.dt, "config": _jsonable(self.args)}
        if self.runs:
            out["runs"] = _jsonable(list(self.runs))
        if self.env:
            out["env"] = _jsonable(dict(self.env))
        return out


#: the env period of the MPC entry: the suites' scoring grid (10 ms); the MPC acts every
#: ``period / MPC_ENV_DT`` steps (entries.HeldPolicy)
MPC_ENV_DT = 0.01


def baseline(kind: str, dt: float | None = None, **gains) -> Entry:
    """A baseline entry: backstepping or LQR at control period ``dt`` (default: the YAML's
    1 ms); ``"mpc"`` at control period ``dt`` (default: configs/baselines/mpc.yaml's 20 ms) in
    an env at :data:`MPC_ENV_DT` (or at ``dt`` where that is shorter), the torque held between
    its solves. ``gains``: the kind's overrides (MPC: dotted config keys)."""
    from cmd_env.evaluation.entries import KINDS

    if kind not in KINDS:
        raise ParameterError("entry", kind, f"one of {KINDS}")
    if kind == "mpc":
        from baselines.mpc import load_config

        period = float(dt) if dt is not None else float(load_config().dt)
        env_dt = min(MPC_ENV_DT, period)
        hold = round(period / env_dt)
        if not (period > 0 and abs(hold * env_dt - period) <= 1e-9 * period):
            raise ParameterError("dt", dt, f"an MPC period that is a multiple of {MPC_ENV_DT} s, or at most "
                                 f"{MPC_ENV_DT} s (the env steps at {MPC_ENV_DT} s and the MPC holds its torque "
                                 "over whole steps)")
        return Entry(name="mpc", kind="baseline", dt=env_dt, builder="cmd_env.evaluation.entries:baseline_policy",
                     args={"kind": "mpc", "period": period, **gains})
    return Entry(name=kind, kind="baseline", dt=float(0.001 if dt is None else dt),
                 builder="cmd_env.evaluation.entries:baseline_policy", args={"kind": kind, **gains})


def env_id(task: str, backend: str) -> str:
    if backend == "analytic":
        return f"cmd_env/{task}-v0"
    if backend == "mujoco":
        return f"cmd_env/{task}-MuJoCo-v0"
    raise ParameterError("backend", backend, "'analytic' or 'mujoco'")


def make_env(task: str, backend: str, dt: float, duration: float, overrides: dict | None = None):
    """The scenario's env at the entry's period (``gymnasium.make`` of the registered ID)."""
    import gymnasium as gym

    import cmd_env.envs  # noqa: F401  (registers the IDs)

    n = int(round(duration / dt))
    if abs(n * dt - duration) > 1e-9 * max(1.0, duration):
        raise ParameterError("duration", duration, f"a multiple of the entry's period {dt} s")
    kw = dict(overrides or {})
    kw["dt"] = dt
    kw["episode_seconds"] = duration
    if backend == "mujoco":
        from cmd_env.mujoco.builder import MujocoOptions

        if dt < MujocoOptions().timestep:  # an entry faster than the model's step: step MuJoCo at its period
            kw["mujoco"] = {**kw.get("mujoco", {}), "timestep": dt}
    return gym.make(env_id(task, backend), **kw)


def backend_model(env) -> dict | None:
    """The simulator settings an env steps, for the result file: on MuJoCo the ``MujocoCMD``
    keyword arguments of its backend (``cmd_env.mujoco.batch.ENV_DEFAULT_OPTIONS``, the
    benchmark model, with the env's and the entry's overrides), sorted; ``None`` on the analytic
    model (its equations have no settings)."""
    options = getattr(env.unwrapped.core.backend, "options", None)
    return None if options is None else {k: options[k] for k in sorted(options)}


def _stride(grid_dt: float, dt: float) -> int:
    k = int(round(grid_dt / dt))
    if k < 1 or abs(k * dt - grid_dt) > 1e-9 * grid_dt:
        raise ParameterError("grid_dt", grid_dt, f"a multiple of the entry's control period {dt} s")
    return k


def run_scenario(entry: Entry, scenario: Scenario, tracking_scale, grid_dt: float, backend: str, run: int = 0):
    """Run and score one scenario with run ``run`` of the entry; returns ``(record dict, timing dict)``."""
    env = make_env(scenario.task, backend, entry.dt, scenario.duration, {**(scenario.env or {}), **entry.env})
    policy = None
    try:
        policy = entry.build(env, run)
        stride = _stride(grid_dt, entry.dt)
        obs, _ = env.reset(seed=scenario.seed, options=scenario.reset_options())
        policy.reset()
        ts, errs, refs, cvs, taus = [], [], [], [], []
        bounds = None
        ret = 0.0
        fell = diverged = False
        fall_time = None
        compute = []
        first = True
        k = 0
        entry_error = None
        while True:
            c0 = time.perf_counter()
            try:
                action, _ = policy.predict(obs, episode_start=np.array([first]), deterministic=True)
            except (InfeasibleError, ConvergenceError) as e:
                # the entry cannot act here (a reference outside its feasible set, a solver that
                # did not converge): the episode ends and is scored as a fall at this time
                entry_error = f"{type(e).__name__}: {e}"
                fell = True
                fall_time = float(k * entry.dt)
                break
            compute.append(time.perf_counter() - c0)
            first = False
            obs, r, term, trunc, info = env.step(np.asarray(action))
            ret += float(r)
            k += 1
            if bounds is None:
                bounds = _bounds(env, info)
            if k % stride == 0:
                ts.append(info["t"])
                errs.append(np.array(info["tracking_error"], dtype=float))
                refs.append(np.array(info["reference"], dtype=float))
                cvs.append([info["constraint_values"][c] for c in bounds])
                taus.append(np.array(info["tau"], dtype=float))
            if term:
                fell = bool(info.get("fell", False)) or bool(info.get("diverged", False))
                diverged = bool(info.get("diverged", False))
                fall_time = float(info["t"])
                break
            if trunc:
                break
    finally:
        model = backend_model(env)
        env.close()
    if bounds is None:  # (the entry failed before the first step)
        bounds = _bounds(env, {"constraint_values": dict.fromkeys(env.unwrapped.constraint_spec.bounds())})
    rec_out = score_samples(scenario, np.array(ts), errs, refs, cvs, bounds, taus, grid_dt, tracking_scale, fell,
                            diverged, fall_time, ret, n_w=env.unwrapped.core.n_w)
    rec_out["metrics"]["entry_failed"] = entry_error is not None
    rec_out["metrics"]["entry_error"] = entry_error
    c = np.array(compute) * 1e6
    rec_out["run"] = int(run)
    if model is not None:
        rec_out["backend_model"] = model
    timing = {"id": scenario.id, "run": int(run), "steps": len(c), "predict_us_median": float(np.median(c)) if len(c) else None,
              "predict_us_p99": float(np.percentile(c, 99)) if len(c) else None}
    stats = getattr(policy, "episode_stats", None) if policy is not None else None
    if callable(stats):
        # an entry that reports its compute (the MPC): deterministic counts (solver iterations,
        # fallbacks) into the record, wall-clock solve times only into the untracked timings
        counts, tim = stats()
        rec_out["compute"] = _jsonable(counts)
        timing.update(_jsonable(tim))
    return rec_out, timing


def score_samples(scenario: Scenario, ts, errs, refs, cvs, bounds: dict, taus, grid_dt, tracking_scale, fell=False,
                  diverged=False, fall_time=None, ret=0.0, n_w: int = 4) -> dict:
    """Score grid samples (lists of per-sample arrays) of one scenario: the record of a run or
    of a log; an episode that ended early is filled to the scenario's duration (metrics doc)."""
    n_grid = int(round(scenario.duration / grid_dt))
    names = list(bounds)
    err = np.array(errs, dtype=float).reshape(len(errs), len(tracking_scale))
    tau = np.array(taus, dtype=float).reshape(len(taus), n_w)
    cv = np.array(cvs, dtype=float).reshape(len(cvs), len(names))
    ratios = {c: constraint_ratio(c, cv[:, i], bounds[c]) for i, c in enumerate(names)}
    t_full = grid_dt * np.arange(1, n_grid + 1)
    ref_full = scenario.reference_at(t_full) if scenario.reference is not None else None
    if fell and len(ts) < n_grid:
        if ref_full is None:
            last = np.array(refs[-1:] or [[0.0, 0.0, 0.0]], dtype=float)
            ref_full = np.concatenate([np.array(refs, dtype=float).reshape(-1, 3),
                                       np.repeat(last, n_grid - len(refs), axis=0)])
        start = None
        if len(err) == 0:  # failed before the first sample: the robot stands at its start pose
            p0 = np.asarray(scenario.init_p if scenario.init_p is not None else (0.0, 0.0, 0.0, 0.0), dtype=float)
            start = np.zeros(err.shape[1])
            start[:3] = -p0[:3]
            if err.shape[1] > 3:
                start[3] = p0[3]
        err, ratios, tau = M.fill_after_fall(n_grid, err, ref_full, ratios, tau, scenario.task in VELOCITY_TASKS,
                                             start_error=start)
        ref = ref_full
    else:
        ref = np.array(refs, dtype=float).reshape(-1, 3)
        t_full = np.asarray(ts, dtype=float)
    if scenario.window is not None:
        a, z = scenario.window
        w = (t_full >= a - 1e-9) & (t_full <= z + 1e-9)
    else:
        w = np.ones(len(t_full), bool)
    rec = M.Record(t=t_full[w], error=err[w], reference=ref[w], ratios={c: v[w] for c, v in ratios.items()},
                   tau=tau[w], grid_dt=grid_dt, fell=fell, diverged=diverged, fall_time=fall_time,
                   episode_return=ret)
    if scenario.task in VELOCITY_TASKS:
        rec.extra["planar_rms_pct"] = M.planar_rms_pct(rec.error, rec.reference)
    m = M.score(rec, tracking_scale)
    out = {"id": scenario.id, "seed": scenario.seed, "metrics": _jsonable(m)}
    if scenario.sweep is not None:
        out["sweep"] = _jsonable(scenario.sweep)
    return out


def constraint_ratio(name: str, value, bound):
    """``value / bound`` (<= 1: within the bound). ``lift_off`` is a lower bound on the smallest
    wheel normal force [N]: its ratio is ``1 - (value - bound) / F_static`` with ``F_static`` the
    paper robot's static normal force per wheel (``(m_p + n_w m_w) g / n_w``, 7.8 N): 0 at rest,
    1 at the bound (a wheel lifting off), above 1 beyond it."""
    value = np.asarray(value, dtype=float)
    if name == "lift_off":
        from cmd_env.model import CMDParams

        P = CMDParams.paper()
        f_static = (P.m_p + P.n_w * P.m_w) * P.g / P.n_w
        return 1.0 - (value - bound) / f_static
    return value / bound


def _bounds(env, info) -> dict:
    from cmd_env.evaluation.entries import constraint_bounds

    b = constraint_bounds(env)
    return {c: float(b[c]) for c in info["constraint_values"] if c in b}


def _jsonable(x):
    if isinstance(x, dict):
        return {str(k): _jsonable(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_jsonable(v) for v in x]
    if isinstance(x, (bool, np.bool_)):
        return bool(x)
    if isinstance(x, (int, np.integer)):
        return int(x)
    if isinstance(x, (float, np.floating)):
        x = float(x)
        return x if math.isfinite(x) else None
    return x


def run_id(entry: Entry, suite: Suite, task: str, backend: str) -> str:
    safe = lambda s: "".join(ch if ch.isalnum() or ch in "-_." else "_" for ch in s)  # noqa: E731
    return f"{safe(entry.name)}--{safe(suite.name)}--{task}--{backend}"


def _job(args):
    entry, scen, scale, grid, backend, run = args
    return run_scenario(entry, scen, scale, grid, backend, run)


def evaluate(entry: Entry, suite: Suite, task: str, backend: str = "analytic", out_dir=None, workers: int = 1,
             resume: bool = False, progress: bool = True, scenario_ids=None) -> dict:
    """Score ``entry`` on ``suite``'s scenarios of ``task`` on ``backend``; returns the result
    dict and (if ``out_dir``) writes ``out_dir/<run_id>/result.json``, ``.csv``, ``timings.json``."""
    from cmd_env.provenance import git_commit, write_atomic

    ts = suite.task(task)
    scen = list(ts.scenarios)
    if scenario_ids is not None:
        scen = [s for s in scen if s.id in set(scenario_ids)]
        if not scen:
            raise ParameterError("scenarios", list(scenario_ids), f"ids of {task} in {suite.name}")
    rdir = Path(out_dir) / run_id(entry, suite, task, backend) if out_dir is not None else None
    done = {}
    cache = rdir / ".resume" if rdir is not None else None
    if cache is not None:
        if cache.exists() and not resume:
            shutil.rmtree(cache)
        if resume and cache.exists():
            for f in cache.glob("*.json"):
                d = json.loads(f.read_text())
                if d.get("key") == _cache_key(entry, suite, backend):
                    done[(d["record"].get("run", 0), d["record"]["id"])] = (d["record"], d["timing"])
        cache.mkdir(parents=True, exist_ok=True)
    cells = [(r, s) for r in range(entry.n_runs) for s in scen]
    todo = [(r, s) for r, s in cells if (r, s.id) not in done]
    bar = _progress(len(cells), f"{entry.name} {task} {backend}", progress, initial=len(cells) - len(todo))
    jobs = [(entry, s, ts.tracking_scale, suite.grid_dt, backend, r) for r, s in todo]

    def keep(rec, tim):
        done[(rec["run"], rec["id"])] = (rec, tim)
        if cache is not None:
            write_atomic(cache / f"{rec['run']}-{_fname(rec['id'])}.json",
                         json.dumps({"key": _cache_key(entry, suite, backend), "record": rec, "timing": tim}))
        bar.update(1)

    try:
        if workers > 1 and len(jobs) > 1:
            import multiprocessing as mp

            with ProcessPoolExecutor(max_workers=workers, mp_context=mp.get_context("spawn")) as ex:
                for rec, tim in ex.map(_job, jobs):
                    keep(rec, tim)
        else:
            for j in jobs:
                keep(*_job(j))
    finally:
        bar.close()
    records = [done[(r, s.id)][0] for r, s in cells]
    models = []  # the MuJoCo settings the scenarios ran on (one, unless the entry's env differs per scenario)
    for rec in records:
        m = rec.pop("backend_model", None)
        if m is not None and m not in models:
            models.append(m)
    result = {
        "format": FORMAT,
        "entry": entry.describe(),
        "task": task,
        "env_id": env_id(task, backend),
        "backend": backend,
        "suite": suite.provenance(),
        "grid_dt": suite.grid_dt,
        "provenance": {"commit": git_commit(), "version": _version()},
        "scenarios": sorted(records, key=lambda r: (r["run"], r["id"])),
    }
    if models:
        result["backend_model"] = models[0] if len(models) == 1 else models
    if rdir is not None:
        rdir.mkdir(parents=True, exist_ok=True)
        write_atomic(rdir / "result.json", dumps(result))
        write_atomic(rdir / "result.csv", to_csv(result))
        write_atomic(rdir / "timings.json", json.dumps([done[(r, s.id)][1] for r, s in cells], indent=1, sort_keys=True))
        shutil.rmtree(cache, ignore_errors=True)
    return result


def _cache_key(entry, suite, backend):
    return [entry.describe(), suite.hash, backend]


def _fname(sid: str) -> str:
    return "".join(ch if ch.isalnum() or ch in "-_.=" else "_" for ch in sid)


def _version():
    from cmd_env import __version__

    return __version__


def dumps(result: dict) -> str:
    return json.dumps(_jsonable(result), sort_keys=True, indent=1) + "\n"


def flat_metrics(m: dict) -> dict:
    out = {}
    for k in sorted(m):
        v = m[k]
        if isinstance(v, list):
            for i, x in enumerate(v):
                out[f"{k}_{i}"] = x
        elif isinstance(v, dict):
            for kk in sorted(v):
                out[f"{k}_{kk}"] = v[kk]
        else:
            out[k] = v
    return out


def to_csv(result: dict) -> str:
    rows = [{"run": r["run"], "id": r["id"], "seed": r["seed"], **flat_metrics(r["metrics"])} for r in result["scenarios"]]
    cols = []
    for r in rows:
        for c in r:
            if c not in cols:
                cols.append(c)
    buf = io.StringIO()
    w = csv.DictWriter(buf, fieldnames=cols, lineterminator="\n")
    w.writeheader()
    for r in rows:
        w.writerow({c: ("" if r.get(c) is None else repr(r[c]) if isinstance(r.get(c), float) else r.get(c)) for c in cols})
    return buf.getvalue()


class _NoBar:
    def update(self, n=1):
        pass

    def close(self):
        pass


def _progress(total, desc, on, initial=0):
    if not on:
        return _NoBar()
    from tqdm import tqdm

    return tqdm(total=total, desc=desc, initial=initial, unit="scenario", leave=False,
                disable=bool(os.environ.get("CMD_BENCH_QUIET")))
