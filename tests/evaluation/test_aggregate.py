"""Known answers for cmd_env.evaluation.aggregate.

IQM / mean against closed forms on hand-made matrices; the bootstrap CIs against a direct numpy
stratified bootstrap written here (a second implementation of the same statistic); probability
of improvement and performance profiles against values counted by hand.
"""

from __future__ import annotations

import numpy as np
import pytest

from cmd_env.errors import ParameterError
from cmd_env.evaluation import aggregate as agg


# ---------------------------------------------------------------------------------- IQM, mean
def test_iqm_of_one_to_eight_is_the_mean_of_the_middle_half():
    # 8 cells: floor(8/4) = 2 cut from each end -> mean(3, 4, 5, 6) = 4.5
    assert agg.iqm(np.arange(1.0, 9.0)) == 4.5
    # cells are pooled over runs and scenarios: the same 8 values as a 2 x 4 matrix
    assert agg.iqm([[8.0, 1.0, 6.0, 3.0], [2.0, 7.0, 4.0, 5.0]]) == 4.5
    # an outlier in the trimmed quarter does not move it
    assert agg.iqm([1.0, 2.0, 3.0, 4.0, 5.0, 6.0, 7.0, 1e6]) == 4.5
    # 10 cells: floor(2.5) = 2 cut from each end -> mean(3..8) = 5.5
    assert agg.iqm(np.arange(1.0, 11.0)) == 5.5
    # 3 cells: nothing cut -> the plain mean
    assert agg.iqm([1.0, 2.0, 6.0]) == 3.0


def test_mean_is_the_mean_of_per_scenario_means():
    # scenario means (1 + 3) / 2 = 2 and (2 + 10) / 2 = 6 -> 4
    assert agg.mean([[1.0, 2.0], [3.0, 10.0]]) == 4.0


def test_fast_bootstrap_iqm_equals_rliable_bit_for_bit():
    from rliable import metrics

    rng = np.random.default_rng(7)
    for n_runs in (1, 2, 5):
        for n_scen in (1, 2, 3, 7, 13):
            x = rng.normal(size=(n_runs, n_scen))
            assert agg._iqm_cells(x) == metrics.aggregate_iqm(x)


def test_non_finite_lower_is_better_scores_enter_as_worst():
    # one +inf among 8 cells lies in the trimmed top quarter: IQM = mean(4, 5, 6, 7)
    x = [[1.0, 2.0, np.inf, 4.0, 5.0, 6.0, 7.0, 8.0]]
    assert agg.iqm(x) == 5.5
    ci = agg.interval_estimates(x, reps=500)
    assert ci["mean"].point == np.inf
    assert ci["iqm"].high == np.inf  # numpy's interpolation between two +inf gives NaN: mapped
    assert not any(np.isnan([v.low for v in ci.values()] + [v.high for v in ci.values()]))


# ------------------------------------------------------------------------------- bootstrap CIs
def _direct_bootstrap(x: np.ndarray, reps: int, over_scenarios: bool, seed: int):
    """Percentile 95 % CIs of (IQM, mean): resample runs within each scenario, or (one run)
    resample the scenario vector; IQM as sort-and-trim, written out here."""
    rng = np.random.default_rng(seed)
    n_runs, n_scen = x.shape
    stats = np.empty((reps, 2))
    for b in range(reps):
        if over_scenarios:
            xb = x[:, rng.integers(0, n_scen, n_scen)]
        else:
            xb = x[rng.integers(0, n_runs, (n_runs, n_scen)), np.arange(n_scen)[None, :]]
        cells = np.sort(xb.ravel())
        cut = cells.size // 4
        stats[b] = cells[cut:cells.size - cut].mean(), xb.mean()
    return np.percentile(stats, [2.5, 97.5], axis=0)  # (2, 2): [low, high] x [iqm, mean]


def _matrix(shape):
    """Scenarios of very different levels (1 ... 2^(S-1)), runs scattered 30 % around them:
    resampling runs within scenarios gives a narrow CI, pooling cells a much wider one."""
    rng = np.random.default_rng(3)
    return 2.0 ** np.arange(shape[1])[None, :] * rng.lognormal(0.0, 0.3, size=shape)


def test_stratification_matters_for_the_test_matrix():
    """The comparison below can tell a stratified bootstrap from a pooled one on this matrix."""
    x = _matrix((4, 6))
    strat = _direct_bootstrap(x, 2000, over_scenarios=False, seed=1)
    pooled = _direct_bootstrap(x.reshape(1, -1), 2000, over_scenarios=True, seed=1)
    width = strat[1, 1] - strat[0, 1]
    assert pooled[1, 1] - pooled[0, 1] > 3 * width


@pytest.mark.parametrize(
    "shape, reps",
    [((4, 6), 5000),  # several runs: stratified over runs
     ((1, 12), 5000)],  # one run: over scenarios
)
def test_ci_matches_a_direct_numpy_bootstrap(shape, reps):
    """Two independent Monte-Carlo estimates of the same percentile CI (different generators
    and seeds) must agree to 10 % of the CI width. Over 4 seed pairs x both shapes x both
    statistics x both endpoints at 5000 replications the largest difference seen was 3.7 %;
    a pooled (unstratified) bootstrap of the 4 x 6 matrix gives a CI more than 3x as wide
    (test above), so the comparison tells the schemes apart."""
    x = _matrix(shape)
    ours = agg.interval_estimates(x, reps=reps, seed=11)
    ref = _direct_bootstrap(x, reps, over_scenarios=shape[0] == 1, seed=5)
    for j, name in enumerate(("iqm", "mean")):
        width = ref[1, j] - ref[0, j]
        assert width > 0
        assert ours[name].low == pytest.approx(ref[0, j], abs=0.10 * width)
        assert ours[name].high == pytest.approx(ref[1, j], abs=0.10 * width)
        assert ours[name].low < ours[name].point < ours[name].high


def test_ci_of_a_constant_vector_is_the_point():
    ci = agg.interval_estimates(np.full((1, 5), 0.25), reps=200)
    assert ci["iqm"] == agg.Interval(0.25, 0.25, 0.25)
    assert ci["mean"] == agg.Interval(0.25, 0.25, 0.25)


def test_single_run_bootstraps_over_scenarios():
    assert agg.bootstraps_over_scenarios([[1.0, 2.0, 3.0]])
    assert not agg.bootstraps_over_scenarios([[1.0, 2.0], [3.0, 4.0]])
    # resampling the one run would give a zero-width CI; resampling scenarios does not
    ci = agg.interval_estimates([[1.0, 2.0, 3.0, 4.0, 5.0]], reps=500)
    assert ci["mean"].low < 3.0 < ci["mean"].high


def test_bootstrap_is_deterministic_and_leaves_the_global_rng_alone():
    x = np.random.default_rng(0).random((3, 5))
    np.random.seed(123)
    before = np.random.get_state()
    a = agg.interval_estimates(x, reps=300, seed=4)
    after = np.random.get_state()
    assert all(np.array_equal(u, v) for u, v in zip(before, after, strict=True))
    np.random.rand(17)  # whatever the caller did in between
    b = agg.interval_estimates(x, reps=300, seed=4)
    assert a == b
    assert agg.interval_estimates(x, reps=300, seed=5) != a


# --------------------------------------------------------------------- probability of improvement
def test_probability_of_improvement_known_answers():
    low, high = [[0.1, 0.2, 0.3]], [[1.0, 2.0, 3.0]]
    assert agg.probability_of_improvement(low, high) == 1.0  # lower is better: always better
    assert agg.probability_of_improvement(high, low) == 0.0
    assert agg.probability_of_improvement(low, low) == 0.5  # identical -> 1/2
    assert agg.probability_of_improvement(high, low, lower_is_better=False) == 1.0
    # one run each: per scenario 1 (lower), 0 (higher), 1/2 (equal) -> mean 1/2
    assert agg.probability_of_improvement([[1.0, 5.0, 2.0]], [[2.0, 4.0, 2.0]]) == 0.5
    # two runs vs two runs on one scenario: pairs (1<2, 1<4, 3<2, 3<4) -> 3 of 4
    assert agg.probability_of_improvement([[1.0], [3.0]], [[2.0], [4.0]]) == 0.75


def test_probability_of_improvement_needs_the_same_scenarios():
    with pytest.raises(ParameterError, match=r"scores_y\.shape\[1\]"):
        agg.probability_of_improvement([[1.0, 2.0]], [[1.0, 2.0, 3.0]])


# ---------------------------------------------------------------------- performance profiles
def test_performance_profile_counts_scores_at_most_tau():
    x = [[0.1, 0.2, 0.3, 0.4]]
    prof, lo, hi = agg.performance_profile(x, [0.0, 0.15, 0.25, 0.4, 1.0], reps=300)
    np.testing.assert_array_equal(prof, [0.0, 0.25, 0.5, 1.0, 1.0])
    assert np.all(lo <= prof) and np.all(prof <= hi)
    # at or above the largest score every resample has all cells below: a zero-width band
    assert lo[-1] == hi[-1] == 1.0 and lo[0] == hi[0] == 0.0
    # runs are pooled: 2 runs x 2 scenarios, 3 of the 4 cells <= 0.5
    prof2, _, _ = agg.performance_profile([[0.1, 0.9], [0.2, 0.5]], [0.5], reps=100)
    assert prof2[0] == 0.75


def test_profile_taus_cover_the_finite_scores():
    taus = agg.profile_taus([np.array([[0.5, np.inf]]), np.array([[2.0, 1.0]])], n=5)
    np.testing.assert_array_equal(taus, [0.0, 0.5, 1.0, 1.5, 2.0])


# ------------------------------------------------------------------------------------ errors
@pytest.mark.parametrize(
    "bad, field",
    [([[1.0, np.nan]], "scores"), ([[1.0, -np.inf]], "scores"),
     (np.zeros((2, 2, 2)), "scores.shape"), (np.zeros((1, 0)), "scores.shape")],
)
def test_bad_matrices_are_refused_by_name(bad, field):
    with pytest.raises(ParameterError) as exc:
        agg.iqm(bad)
    assert exc.value.field == field


def test_bad_bootstrap_settings_are_refused():
    with pytest.raises(ParameterError, match="reps"):
        agg.interval_estimates([[1.0, 2.0]], reps=3)
    with pytest.raises(ParameterError, match="ci"):
        agg.interval_estimates([[1.0, 2.0]], ci=95)
    with pytest.raises(ParameterError, match="taus"):
        agg.performance_profile([[1.0, 2.0]], [np.nan])
