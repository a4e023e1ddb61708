"""Aggregate statistics over scenarios and runs: IQM, mean, bootstrap CIs, probability of
improvement, performance profiles (rliable, Agarwal et al. 2021, "Deep RL at the edge of the
statistical precipice").

Every function takes a **score matrix** of shape ``(runs, scenarios)``: row ``r`` holds one
entry's per-scenario values of one metric for training seed / run ``r`` (a deterministic
baseline has one run), column ``m`` one scenario of the suite, in the same order for every
entry compared. The statistics are rliable's; this module fixes the conventions:

* **IQM** is the 25 %-trimmed mean over *all* cells of the matrix
  (``rliable.metrics.aggregate_iqm`` = ``scipy.stats.trim_mean(..., 0.25, axis=None)``): it
  drops ``floor(0.25 n)`` cells from each end of the sorted ``n = runs x scenarios`` values.
  **Mean** is the mean over scenarios of the per-scenario mean over runs
  (``rliable.metrics.aggregate_mean``), for a full matrix the mean of all cells.
* **95 % CIs** are percentile intervals of a stratified bootstrap
  (``rliable.library.get_interval_estimates``). With ``runs > 1`` the runs are resampled with
  replacement *within each scenario* (rliable's default: the uncertainty of repeating the
  experiment with other seeds on the same scenarios). With **a single run** (a deterministic
  baseline) that resampling is degenerate (the CI would collapse onto the point), so the
  convention here is to **bootstrap over scenarios instead**: the scenario vector is treated as
  the sample and resampled with replacement (rliable's ``task_bootstrap=True``). The CI then says
  how much the aggregate depends on which scenarios the suite happens to contain.
* **Determinism**: rliable 1.2's ``StratifiedBootstrap`` draws its resampling indices from
  numpy's *global* generator (``np.random.choice``), not from the ``random_state`` it is handed.
  Every bootstrap here therefore seeds the global generator with ``seed`` for its duration and
  restores the caller's global state afterwards, so the same matrix and seed give the same CI
  whatever ran before, and callers' random streams are not disturbed.
* **Non-finite scores**: a metric that came back non-finite (``null`` in a result file) is
  passed as ``+inf`` for a lower-is-better metric -- the worst possible value. IQM then stays
  finite while fewer than a quarter of the cells are infinite. A bootstrap percentile that falls
  between two infinite resample values is ``inf`` (numpy's interpolation would give ``nan``;
  it is mapped back to ``+inf``). NaN itself is refused (:class:`~cmd_env.errors.ParameterError`).
* **Probability of improvement** ``P(X > Y)`` is rliable's: per scenario, the Mann-Whitney
  probability that a run of X beats a run of Y (ties count one half), averaged over scenarios.
  For a **lower-is-better** metric (tracking score, violations, effort) both matrices are
  **negated** first, so the result is ``P(X's score < Y's score)``. With one run each, a
  scenario contributes 1 (X lower), 0 (X higher) or 1/2 (equal).
* **Performance profiles** here are for lower-is-better scores: ``F(tau)`` is the fraction of
  cells (runs x scenarios) with ``score <= tau`` -- rliable's run-score distribution with the
  inequality turned round for a cost. CIs as above (``create_performance_profile`` with a custom
  profile function).
"""

from __future__ import annotations

from collections.abc import Iterator, Sequence
from contextlib import contextmanager
from dataclasses import dataclass

import numpy as np

from cmd_env.errors import ParameterError

#: bootstrap replications used by default. rliable's own default (50 000) costs ~20 s per matrix
#: with its per-replication Python loop (arch); 2 000 keeps a whole leaderboard to seconds. At
#: that count a CI endpoint moves by a few per cent of the CI width from one seed to another
#: (the seed is fixed, so a table does not move; pass ``reps`` for tighter endpoints).
DEFAULT_REPS = 2000
#: seed of every bootstrap (global numpy generator, see the module docstring).
DEFAULT_SEED = 0
#: coverage of every confidence interval.
CI_SIZE = 0.95


@dataclass(frozen=True)
class Interval:
    """A point estimate with its confidence interval ``[low, high]``."""

    point: float
    low: float
    high: float


def score_matrix(values, name: str = "scores") -> np.ndarray:
    """``values`` as a float ``(runs, scenarios)`` matrix; a 1-D sequence is one run.

    Raises :class:`ParameterError` for a wrong shape, an empty axis, NaN or ``-inf``.
    """
    arr = np.asarray(values, dtype=float)
    if arr.ndim == 1:
        arr = arr[None, :]
    if arr.ndim != 2 or arr.shape[0] < 1 or arr.shape[1] < 1:
        raise ParameterError(
            f"{name}.shape", tuple(arr.shape),
            "a 2-D (runs x scenarios) matrix with at least one run and one scenario",
        )
    if np.isnan(arr).any():
        raise ParameterError(
            name, "NaN", "finite values or +inf",
            "pass a non-finite lower-is-better score as +inf (the worst value)",
        )
    if np.isneginf(arr).any():
        raise ParameterError(name, "-inf", "finite values or +inf")
    return arr


def bootstraps_over_scenarios(scores) -> bool:
    """Whether the CIs of ``scores`` resample scenarios (one run) rather than runs."""
    return score_matrix(scores).shape[0] == 1


def iqm(scores) -> float:
    """Interquartile mean over all cells (``rliable.metrics.aggregate_iqm``)."""
    from rliable import metrics

    return float(metrics.aggregate_iqm(score_matrix(scores)))


def mean(scores) -> float:
    """Mean over scenarios of the per-scenario run mean (``rliable.metrics.aggregate_mean``)."""
    from rliable import metrics

    return float(metrics.aggregate_mean(score_matrix(scores)))


def _iqm_cells(x: np.ndarray) -> float:
    """``rliable.metrics.aggregate_iqm`` without scipy's per-call argument inspection (~1 ms,
    80 % of a bootstrap replication): the same operations as ``scipy.stats.trim_mean(x, 0.25,
    axis=None)`` (ravel, partition at the cut points, mean of the middle), so bit-identical
    (tested). Used inside the bootstrap loop only; point estimates call rliable itself."""
    a = np.ravel(x)
    lo = int(0.25 * a.size)
    hi = a.size - lo
    return float(np.mean(np.partition(a, (lo, hi - 1))[lo:hi]))


@contextmanager
def _seeded_global_rng(seed: int) -> Iterator[None]:
    """Seed numpy's global generator for the block (rliable draws from it); restore it after."""
    saved = np.random.get_state()
    np.random.seed(seed)
    try:
        with np.errstate(invalid="ignore"):  # percentiles between two +inf resamples
            yield
    finally:
        np.random.set_state(saved)


def _check_boot_args(reps: int, ci: float) -> None:
    if not isinstance(reps, (int, np.integer)) or isinstance(reps, bool) or reps < 10:
        raise ParameterError("reps", reps, "an integer >= 10")
    if not 0.0 < float(ci) < 1.0:
        raise ParameterError("ci", ci, "a coverage in (0, 1), e.g. 0.95")


def _clean(x: np.ndarray) -> np.ndarray:
    """Percentiles that interpolated between two +inf resamples come back NaN: they are +inf."""
    x = np.asarray(x, dtype=float)
    return np.where(np.isnan(x), np.inf, x)


def interval_estimates(
    scores,
    *,
    reps: int = DEFAULT_REPS,
    seed: int = DEFAULT_SEED,
    ci: float = CI_SIZE,
) -> dict[str, Interval]:
    """IQM and mean of ``scores`` with stratified-bootstrap percentile CIs.

    Returns ``{"iqm": Interval, "mean": Interval}``. One bootstrap serves both statistics
    (rliable's ``get_interval_estimates`` with a two-valued function); with one run it
    resamples scenarios (see the module docstring).
    """
    from rliable import library, metrics

    arr = score_matrix(scores)
    _check_boot_args(reps, ci)

    def both(x: np.ndarray) -> np.ndarray:
        return np.array([_iqm_cells(x), metrics.aggregate_mean(x)])

    with _seeded_global_rng(seed):
        _, cis = library.get_interval_estimates(
            {"x": arr}, both, reps=int(reps), confidence_interval_size=float(ci),
            task_bootstrap=arr.shape[0] == 1,
        )
    pt, lo_hi = (metrics.aggregate_iqm(arr), metrics.aggregate_mean(arr)), _clean(cis["x"])
    return {
        name: Interval(float(pt[i]), float(lo_hi[0, i]), float(lo_hi[1, i]))
        for i, name in enumerate(("iqm", "mean"))
    }


def probability_of_improvement(scores_x, scores_y, *, lower_is_better: bool = True) -> float:
    """``P(X improves on Y)``, averaged over scenarios (``rliable.metrics``).

    ``scores_x`` ``(runs_x, scenarios)`` and ``scores_y`` ``(runs_y, scenarios)`` must have
    their scenarios in the same order. For a lower-is-better metric both are negated, so the
    result is the probability that X's score is *lower*. 1.0: X better on every scenario and
    run pair; 0.5: indistinguishable; 0.0: always worse.
    """
    from rliable import metrics

    x = score_matrix(scores_x, "scores_x")
    y = score_matrix(scores_y, "scores_y")
    if x.shape[1] != y.shape[1]:
        raise ParameterError(
            "scores_y.shape[1]", y.shape[1],
            f"{x.shape[1]} (the number of scenarios of scores_x: both must score the same "
            "scenarios, in the same order)",
        )
    if lower_is_better:
        x, y = -x, -y
    return float(metrics.probability_of_improvement(x, y))


def performance_profile(
    scores,
    taus: Sequence[float],
    *,
    reps: int = DEFAULT_REPS,
    seed: int = DEFAULT_SEED,
    ci: float = CI_SIZE,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Fraction of cells with ``score <= tau`` for each ``tau``, with its bootstrap CI.

    Returns ``(profile, low, high)``, each of ``len(taus)``. Bootstrap as in
    :func:`interval_estimates` (runs within scenarios; scenarios with one run).
    """
    from rliable import library

    arr = score_matrix(scores)
    _check_boot_args(reps, ci)
    tau = np.asarray(taus, dtype=float)
    if tau.ndim != 1 or tau.size < 1 or not np.isfinite(tau).all():
        raise ParameterError("taus", taus, "a non-empty 1-D sequence of finite thresholds")

    def at_most(x: np.ndarray, tau_list) -> np.ndarray:
        return np.mean(np.ravel(x)[:, None] <= np.asarray(tau_list)[None, :], axis=0)

    with _seeded_global_rng(seed):
        profiles, cis = library.create_performance_profile(
            {"x": arr}, tau, custom_profile_func=at_most, reps=int(reps),
            confidence_interval_size=float(ci), task_bootstrap=arr.shape[0] == 1,
        )
    band = np.asarray(cis["x"], dtype=float)
    return np.asarray(profiles["x"], dtype=float), band[0], band[1]


def profile_taus(matrices: Sequence[np.ndarray], n: int = 101) -> np.ndarray:
    """A common tau grid for the profiles of several score matrices: ``n`` points from 0 to the
    largest finite cell (or 1 when there is none)."""
    finite = [m[np.isfinite(m)] for m in (score_matrix(x) for x in matrices)]
    top = max((float(f.max()) for f in finite if f.size), default=1.0)
    return np.linspace(0.0, top if top > 0 else 1.0, n)
