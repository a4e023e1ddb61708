"""Scenario metrics: tracking, constraint satisfaction, falls, effort -- one definition each.

Every entry is scored from the same record (:class:`Record`): samples on the suite's common
time grid ``t_k = k * grid_dt`` (``k = 1..n``, the end of each grid period), whatever the
entry's control period (an entry at 1 ms is sampled every 10th step on a 10 ms grid). Each
metric below is a pure function of the record; ``tests/evaluation/test_metrics.py`` checks
each against a closed form.

Conventions
-----------
* **Tracking error** ``e`` is the task's own error vector (``info["tracking_error"]``, SI:
  ``reference - measured quantity``; see the env docs for each task).
* **RMS** per axis: ``sqrt(mean_k e_i(t_k)^2)``. **RMS %**: ``100 * RMS_i / rms_k(r_i)``, the
  axis' RMS over the axis' RMS reference magnitude (``None`` where the reference is 0
  throughout). For the velocity tasks the **combined planar** figure
  ``100 * sqrt(mean(e_0^2 + e_1^2)) / sqrt(mean((r_0^2 + r_1^2) / 2))`` is the paper's Fig 7
  convention (4.1 % printed; ``baselines.scenarios`` "rms velocity error % (per-axis ref)",
  4.04 % in our reproduction): the combined error over the RMS per-axis reference.
* **tracking_score** (the ranking scalar): ``mean_i RMS_i / scale_i`` with the suite's per-task
  ``tracking_scale`` (e.g. 0.5 m/s, 0.5 m/s, 2 rad/s for body velocities): dimensionless,
  lower is better.
* **Reference segments**: maximal runs of constant reference. Per axis and segment whose
  reference changes by ``d = r_new - r_old != 0`` at its start (the first segment: from the
  initial value of the tracked quantity, ``r - e`` at the first sample):
  **settling time** = time from the segment start until ``|e_i|`` stays within
  ``settle_frac * max(|d|, settle_floor_i)`` for the rest of the segment (``None`` if never;
  the metric is the mean over the segments that have a step, ``None`` if any never settles);
  **overshoot** = ``max(0, max_k -e_i sign(d)) / |d|`` (fraction of the step; the max over
  segments); **ITAE** = ``sum_k (t_k - t_seg) |e_i(t_k)| grid_dt`` summed over segments
  (time measured from each segment's start).
* **Constraints**: ``ratio_c(t_k) = value_c / bound_c`` for every constraint of the env's
  constraint spec. ``within_bounds_frac`` = fraction of samples with every ratio <= 1;
  ``worst_violation`` = max ratio (x bound); ``constraint_max_ratio`` per constraint;
  ``integrated_violation`` = ``sum_c sum_k max(0, ratio - 1) grid_dt`` [s];
  ``time_to_first_violation`` = first ``t_k`` with any ratio > 1 (``None`` if none);
  ``min_margin`` = ``min 1 - ratio``.
* **Falls**: an episode that ends early (fall or divergence) is scored over the scenario's whole
  duration: for the remaining samples the robot lies where it fell -- velocity tasks: the
  tracked velocities are 0 (``e = r``); pose tasks: the pose is frozen (``e = e_fall + r -
  r_fall``); every constraint ratio is the larger of its value at the fall and 1 + 1e-9 (a
  fallen robot violates). So a fall never scores better than staying up.
* **Effort**: RMS over samples and wheels of the applied torque [N m]; **smoothness**: RMS
  of the change of the applied torque between consecutive samples [N m].
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

VIOLATED = 1.0 + 1e-9  # ratio given to every constraint after a fall


@dataclass
class Record:
    """Samples of one scenario on the common grid (``n`` samples)."""

    t: np.ndarray  #: (n,) sample times [s], t_k = k * grid_dt
    error: np.ndarray  #: (n, e) tracking error (SI)
    reference: np.ndarray  #: (n, 3) reference (SI)
    ratios: dict  #: constraint name -> (n,) value / bound
    tau: np.ndarray  #: (n, n_w) applied torque [N m]
    grid_dt: float
    fell: bool = False
    diverged: bool = False
    fall_time: float | None = None
    episode_return: float = 0.0
    extra: dict = field(default_factory=dict)


def rms(x, axis=0):
    x = np.asarray(x, dtype=float)
    return np.sqrt(np.mean(x * x, axis=axis))


def segments(reference: np.ndarray):
    """``[(start, stop), ...]`` index ranges of constant reference rows."""
    r = np.asarray(reference)
    change = np.nonzero(np.any(r[1:] != r[:-1], axis=1))[0] + 1
    edges = np.concatenate([[0], change, [len(r)]])
    return [(int(a), int(b)) for a, b in zip(edges[:-1], edges[1:]) if b > a]


def step_metrics(t, e, r, grid_dt, settle_frac=0.02, settle_floor=None):
    """Per-axis settling time, overshoot and ITAE over the reference segments (module doc).

    ``t`` (n,), ``e`` (n, a), ``r`` (n, a) for the ``a`` axes with a reference."""
    e = np.asarray(e, dtype=float)
    r = np.asarray(r, dtype=float)
    a = e.shape[1]
    floor = np.zeros(a) if settle_floor is None else np.asarray(settle_floor, dtype=float)
    segs = segments(r)
    settle = [[] for _ in range(a)]
    never = [False] * a
    over = [0.0] * a
    itae = [0.0] * a
    y0 = r[0] - e[0]  # the tracked quantity at the first sample
    for si, (i0, i1) in enumerate(segs):
        t0 = t[i0] - grid_dt  # the segment starts one period before its first sample
        prev = y0 if si == 0 else r[i0 - 1]
        for ax in range(a):
            ee = e[i0:i1, ax]
            itae[ax] += float(np.sum((t[i0:i1] - t0) * np.abs(ee)) * grid_dt)
            d = r[i0, ax] - prev[ax]
            if d == 0.0:
                continue
            tol = settle_frac * max(abs(d), floor[ax])
            bad = np.nonzero(np.abs(ee) > tol)[0]
            if bad.size == 0:
                settle[ax].append(0.0)
            elif bad[-1] == len(ee) - 1:
                never[ax] = True
            else:
                settle[ax].append(float(t[i0 + bad[-1] + 1] - t0))
            over[ax] = max(over[ax], float(max(0.0, np.max(-ee * math.copysign(1.0, d))) / abs(d)))
    ts = [None if never[ax] or not settle[ax] else float(np.mean(settle[ax])) for ax in range(a)]
    return ts, over, itae


def constraint_metrics(t, ratios: dict, grid_dt):
    names = sorted(ratios)
    R = np.stack([np.asarray(ratios[c], dtype=float) for c in names], axis=1)
    worst = R.max(axis=1)
    viol = np.nonzero(worst > 1.0)[0]
    return {
        "within_bounds_frac": float(np.mean(worst <= 1.0)),
        "worst_violation": float(worst.max()),
        "constraint_max_ratio": {c: float(R[:, i].max()) for i, c in enumerate(names)},
        "integrated_violation": float(np.sum(np.maximum(0.0, R - 1.0)) * grid_dt),
        "time_to_first_violation": float(t[viol[0]]) if viol.size else None,
        "min_margin": float(np.min(1.0 - R)),
    }


def score(rec: Record, tracking_scale, n_ref_axes: int = 3, settle_floor=None) -> dict:
    """Every metric of one scenario (module doc); ``tracking_scale`` one scale per error axis."""
    e, r = rec.error, rec.reference
    scale = np.asarray(tracking_scale, dtype=float)
    if scale.shape != (e.shape[1],):
        from cmd_env.errors import ParameterError

        raise ParameterError("tracking_scale", list(scale), f"{e.shape[1]} positive scales, one per error axis")
    r_rms = rms(r)
    e_rms = rms(e)
    m = {
        "tracking_rms": [float(x) for x in e_rms],
        "tracking_score": float(np.mean(e_rms / scale)),
        "tracking_rms_pct": [None if i >= r.shape[1] or r_rms[i] == 0 else float(100 * e_rms[i] / r_rms[i])
                             for i in range(e.shape[1])],
    }
    k = min(n_ref_axes, e.shape[1], r.shape[1])
    ts, over, itae = step_metrics(rec.t, e[:, :k], r[:, :k], rec.grid_dt, settle_floor=settle_floor)
    m["settling_time"], m["overshoot"], m["itae"] = ts, over, itae
    m.update(constraint_metrics(rec.t, rec.ratios, rec.grid_dt))
    m["fell"] = bool(rec.fell)
    m["diverged"] = bool(rec.diverged)
    m["fall_time"] = rec.fall_time
    m["effort_rms"] = float(rms(rec.tau.ravel()))
    m["smoothness_rms"] = float(rms(np.diff(rec.tau, axis=0).ravel())) if len(rec.tau) > 1 else 0.0
    m["duration"] = float(rec.t[-1]) if len(rec.t) else 0.0
    m["return"] = float(rec.episode_return)
    m.update(rec.extra)
    return m


def planar_rms_pct(e, r) -> float | None:
    """The paper's Fig 7 convention: ``100 sqrt(mean(e_0^2 + e_1^2)) / sqrt(mean(r_0^2 + r_1^2) / 2)``."""
    e = np.asarray(e, dtype=float)
    r = np.asarray(r, dtype=float)
    den = math.sqrt(float(np.mean(r[:, 0] ** 2 + r[:, 1] ** 2)) / 2)
    if den == 0:
        return None
    return 100 * math.sqrt(float(np.mean(e[:, 0] ** 2 + e[:, 1] ** 2))) / den


def fill_after_fall(n_total: int, error, reference_full, ratios, tau, velocity_task: bool, start_error=None):
    """Extend the samples of an episode that ended early to ``n_total`` (module doc: the robot
    lies where it fell). ``reference_full`` (n_total, 3) is the scenario's reference at every
    sample; the others have the survived length ``n``; ``start_error`` (pose tasks with no
    sample, ``n = 0``): the error of the start pose against a zero reference. Returns
    (error, ratios, tau)."""
    n = len(error)
    if n >= n_total:
        return error, ratios, tau
    m = n_total - n
    ref_rest = reference_full[n:]
    if velocity_task:
        e_rest = np.zeros((m, error.shape[1]))
        e_rest[:, :3] = ref_rest
    elif n == 0:
        e_rest = np.repeat(np.asarray(start_error, dtype=float)[None], m, axis=0)
        e_rest[:, :3] += ref_rest
    else:
        e_rest = np.repeat(error[-1:], m, axis=0).astype(float)
        e_rest[:, :3] += ref_rest - reference_full[n - 1]
    out_r = {c: np.concatenate([v, np.full(m, max(float(v[-1]) if n else 0.0, VIOLATED))]) for c, v in ratios.items()}
    tau_rest = np.zeros((m, tau.shape[1]))
    return np.concatenate([error, e_rest]), out_r, np.concatenate([tau, tau_rest])
