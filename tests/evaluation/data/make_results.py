"""Writes the synthetic result files under tests/evaluation/data/results/ (checked in).

Run from the repository root: ``python tests/evaluation/data/make_results.py``. The numbers are
chosen so that every figure of the leaderboard can be derived by hand (see the docstring of
tests/evaluation/test_leaderboard.py): per-scenario tracking scores take at most two values,
one scenario in four carrying the larger one.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent / "results"
STANDARD = {"name": "standard", "version": 1, "hash": "5a1e" + "0" * 56 + "beef"}
ROBUST = {"name": "robustness", "version": 2, "hash": "70b0" + "1" * 56 + "cafe"}
IDS = ("bv-a", "bv-b", "bv-c", "bv-d")


def metrics(ts, wb, wv, fell, eff):
    return {
        "tracking_score": ts, "tracking_rms": [ts, ts, ts], "tracking_rms_pct": [None, 1.0, 2.0],
        "itae": [0.0, 0.0, 0.0], "settling_time": [None, 0.5, 0.5], "overshoot": [0.0, 0.0, 0.0],
        "within_bounds_frac": wb, "worst_violation": wv,
        "constraint_max_ratio": {"theta_p": wv, "v_x_dot": 0.1, "phi_ddot": 0.1, "tau": 0.1},
        "integrated_violation": 0.0, "time_to_first_violation": None, "min_margin": 1.0 - wv,
        "fell": fell, "fall_time": 1.0 if fell else None, "diverged": False,
        "effort_rms": eff, "smoothness_rms": 0.01, "duration": 5.0,
    }


def write(entry, kind, backend, suite, commit, runs, ids=IDS, sweeps=None, task="BodyVelocity"):
    """runs: list (one per run) of per-scenario tuples (ts, wb, wv, fell, eff)."""
    scen = []
    for r, per in enumerate(runs):
        for j, (sid, vals) in enumerate(zip(ids, per, strict=True)):
            rec = {"id": sid, "run": r, "seed": 1000 + j, "metrics": metrics(*vals)}
            if sweeps is not None:
                rec["sweep"] = {"name": "m_p_scale", "value": sweeps[j]}
            scen.append(rec)
    scen.sort(key=lambda s: (s["run"], s["id"]))
    doc = {
        "format": "cmd-bench-result/1",
        "entry": {"name": entry, "kind": kind, "dt": 0.01, "config": {}},
        "task": task, "env_id": f"cmd_env/{task}-v0", "backend": backend, "suite": suite,
        "grid_dt": 0.01, "provenance": {"commit": commit, "version": "0.1.0"},
        "scenarios": scen,
    }
    d = HERE / f"{entry}--{suite['name']}--{task}--{backend}"
    d.mkdir(parents=True, exist_ok=True)
    (d / "result.json").write_text(json.dumps(doc, sort_keys=True, indent=1) + "\n")
    return d


def main():
    ok = False
    # --- standard, analytic
    d = write("backstepping", "baseline", "analytic", STANDARD, "abc1234",
              [[(0.1, 1.0, 0.5, ok, 0.2), (0.1, 1.0, 0.6, ok, 0.2), (0.1, 1.0, 0.7, ok, 0.2),
                (0.5, 0.9, 1.2, ok, 0.2)]])
    t = np.linspace(0.0, 1.0, 51)
    np.savez(d / "trajectories.npz", **{
        "bv-a/t": t, "bv-a/theta_p": 0.1 * np.sin(2 * np.pi * t),
        "bv-a/tau": np.stack([np.cos(2 * np.pi * t + k) for k in range(4)], axis=1),
        "bv-a/meta/ignored": np.zeros(3),
    })
    write("lqr", "baseline", "analytic", STANDARD, "abc1234",
          [[(0.2, 1.0, 0.8, ok, 0.3)] * 3 + [(0.2, 1.0, 0.8, True, 0.3)]])
    write("ppo", "agent", "analytic", STANDARD, "def5678",
          [[(0.05, 0.9, 1.5, ok, 0.4)] * 4, [(0.05, 0.9, 1.5, ok, 0.4)] * 4])
    # --- standard, mujoco
    write("backstepping", "baseline", "mujoco", STANDARD, "abc1234",
          [[(0.2, 1.0, 0.9, ok, 0.25)] * 3 + [(1.0, 0.9996, 1.01, ok, 0.25)]])
    write("lqr", "baseline", "mujoco", STANDARD, "abc1234",
          [[(0.3, 1.0, 0.9, True, 0.35)] * 2 + [(0.3, 1.0, 0.9, ok, 0.35)] * 2])
    write("residual", "residual", "mujoco", STANDARD, "abc1234",
          [[(0.15, 1.0, 0.95, ok, 0.2)] * 4])
    # --- robustness, analytic: a sweep of the pendulum mass
    sw = (0.8, 0.9, 1.1, 1.2)
    rid = ("rb-0.8", "rb-0.9", "rb-1.1", "rb-1.2")
    write("backstepping", "baseline", "analytic", ROBUST, "abc1234",
          [[(0.1, 1.0, 0.5, ok, 0.2)] * 3 + [(0.5, 1.0, 0.9, ok, 0.2)]], ids=rid, sweeps=sw)
    write("lqr", "baseline", "analytic", ROBUST, "abc1234",
          [[(0.2, 1.0, 0.8, ok, 0.3)] * 3 + [(0.2, 0.5, 2.0, True, 0.3)]], ids=rid, sweeps=sw)


if __name__ == "__main__":
    main()
