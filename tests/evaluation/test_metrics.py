"""Known-answer tests of every metric (closed forms of textbook signals)."""

import math

import numpy as np
import pytest

from cmd_env.evaluation import metrics as M

G = 1e-3  # grid [s]


def _t(T):
    return G * np.arange(1, int(round(T / G)) + 1)


def test_rms_of_a_sine_is_amplitude_over_sqrt2():
    t = _t(10.0)
    e = 0.3 * np.sin(2 * np.pi * t)  # 10 full periods
    assert M.rms(e) == pytest.approx(0.3 / math.sqrt(2), rel=1e-9)


def test_first_order_step_settling_overshoot_itae():
    """e(t) = d exp(-t/T) after a step of size d: settles within 2 % at T ln 50, no overshoot,
    ITAE = integral t |e| dt = d T^2 (long horizon)."""
    T, d = 0.5, 2.0
    t = _t(20.0)
    y = d * (1 - np.exp(-t / T))  # the segment starts at t = 0, one period before the first sample
    r = np.full((len(t), 1), d)
    e = r - y[:, None]
    ts, over, itae = M.step_metrics(t, e, r, G)
    assert ts[0] == pytest.approx(T * math.log(50), abs=2 * G)
    assert over[0] == 0.0
    assert itae[0] == pytest.approx(d * T * T, rel=1e-3)


def test_second_order_overshoot_closed_form():
    """Underdamped unit step: overshoot exp(-zeta pi / sqrt(1 - zeta^2))."""
    z, wn = 0.3, 4.0
    t = _t(20.0)
    s = t
    wd = wn * math.sqrt(1 - z * z)
    y = 1 - np.exp(-z * wn * s) * (np.cos(wd * s) + z / math.sqrt(1 - z * z) * np.sin(wd * s))
    r = np.ones((len(t), 1))
    _, over, _ = M.step_metrics(t, r - y[:, None], r, G)
    assert over[0] == pytest.approx(math.exp(-z * math.pi / math.sqrt(1 - z * z)), rel=1e-4)


def test_settling_never_and_segments():
    t = _t(2.0)
    r = np.zeros((len(t), 1))
    r[len(t) // 2:] = 1.0  # two segments: 0 then 1
    e = r.copy()  # the output never moves: the second step never settles
    ts, over, _ = M.step_metrics(t, e, r, G)
    assert ts[0] is None and over[0] == 0.0
    assert M.segments(r) == [(0, 1000), (1000, 2000)]


def test_constraint_metrics_known_answer():
    t = _t(1.0)  # 1000 samples
    a = np.full(1000, 0.5)
    a[100:200] = 1.5  # 10 % of the time at 1.5x the bound
    b = np.full(1000, 0.8)
    m = M.constraint_metrics(t, {"a": a, "b": b}, G)
    assert m["within_bounds_frac"] == pytest.approx(0.9)
    assert m["worst_violation"] == 1.5
    assert m["constraint_max_ratio"] == {"a": 1.5, "b": 0.8}
    assert m["integrated_violation"] == pytest.approx(0.5 * 100 * G)
    assert m["time_to_first_violation"] == pytest.approx(t[100])
    assert m["min_margin"] == pytest.approx(-0.5)
    ok = M.constraint_metrics(t, {"b": b}, G)
    assert ok["time_to_first_violation"] is None and ok["within_bounds_frac"] == 1.0


def test_planar_rms_pct_is_the_paper_convention():
    """Constant errors (0.04, 0.03) on a (1, 1) reference: 100 * 0.05 / 1 = 5 %."""
    e = np.tile([0.04, 0.03, 0.0], (100, 1))
    r = np.tile([1.0, 1.0, 6.0], (100, 1))
    assert M.planar_rms_pct(e, r) == pytest.approx(5.0)


def test_score_effort_smoothness_and_pct():
    t = _t(1.0)
    n = len(t)
    tau = np.zeros((n, 4))
    tau[::2] = 0.2  # alternating 0.2 / 0: RMS 0.2/sqrt2, every change 0.2
    e = np.tile([0.1, 0.0, 0.2], (n, 1))
    r = np.tile([0.5, 0.0, 1.0], (n, 1))
    rec = M.Record(t=t, error=e, reference=r, ratios={"x": np.zeros(n)}, tau=tau, grid_dt=G)
    m = M.score(rec, (0.5, 0.5, 2.0))
    assert m["effort_rms"] == pytest.approx(0.2 / math.sqrt(2))
    assert m["smoothness_rms"] == pytest.approx(0.2)
    assert m["tracking_rms"] == pytest.approx([0.1, 0.0, 0.2])
    assert m["tracking_score"] == pytest.approx((0.1 / 0.5 + 0 + 0.2 / 2.0) / 3)
    assert m["tracking_rms_pct"][0] == pytest.approx(20.0) and m["tracking_rms_pct"][1] is None
    with pytest.raises(ValueError, match="tracking_scale"):
        M.score(rec, (1.0, 1.0))


def test_fall_is_scored_as_lying_still():
    """Velocity task: after the fall e = r; constraints violated. Pose task: pose frozen."""
    n_tot = 10
    ref = np.tile([0.3, 0.0, 1.0], (n_tot, 1))
    err = np.tile([0.1, 0.0, 0.0], (4, 1))
    ratios = {"theta_p": np.full(4, 0.5)}
    e, rr, tau = M.fill_after_fall(n_tot, err, ref, ratios, np.ones((4, 4)), velocity_task=True)
    np.testing.assert_array_equal(e[4:], ref[4:])
    assert np.all(rr["theta_p"][4:] > 1) and np.all(tau[4:] == 0)
    ref2 = ref.copy()
    ref2[7:, 0] = 1.3  # the pose reference moves after the fall: the error grows by the move
    e2, _, _ = M.fill_after_fall(n_tot, err, ref2, ratios, np.ones((4, 4)), velocity_task=False)
    np.testing.assert_allclose(e2[4:7], np.tile([0.1, 0, 0], (3, 1)))
    np.testing.assert_allclose(e2[7:], np.tile([1.1, 0, 0], (3, 1)))
