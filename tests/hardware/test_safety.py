"""Safety layer rules (module docstring of cmd_env.hardware.safety), one by one."""

import math

import numpy as np
import pytest

from cmd_env.errors import ParameterError
from cmd_env.hardware.protocol import Mode
from cmd_env.hardware.safety import SafetyConfig, SafetyLayer

DT = 0.005


def layer(**kw):
    return SafetyLayer(SafetyConfig(**kw), 4, DT)


def test_clamp_and_rate_limit():
    s = layer(tau_max=1.0, rate_limit=100.0)  # 0.5 N m per tick
    tau, mode = s.apply([5.0, -5.0, 0.2, 0.0], True, 0.0, 0)
    assert mode is Mode.RUN
    np.testing.assert_allclose(tau, [0.5, -0.5, 0.2, 0.0])
    tau, _ = s.apply([5.0, -5.0, 0.2, 0.0], True, 0.0, 0)
    np.testing.assert_allclose(tau, [1.0, -1.0, 0.2, 0.0])  # clamped at tau_max
    assert s.stats["clamped"] == 2 and s.stats["rate_limited"] == 1


def test_tilt_cutoff_latches():
    s = layer(tilt_cutoff=0.5, rate_limit=1e6)
    assert s.apply([0.3] * 4, True, 0.49, 0)[1] is Mode.RUN
    tau, mode = s.apply([0.3] * 4, True, -0.51, 0)
    assert mode is Mode.IDLE and not tau.any() and "tilt" in s.latched
    for _ in range(5):  # upright again: still off
        tau, mode = s.apply([0.3] * 4, True, 0.0, 0)
        assert mode is Mode.IDLE and not tau.any()


def test_watchdog_zeroes_at_the_second_missed_tick_and_recovers():
    s = layer(rate_limit=1e6, watchdog_periods=2)
    assert s.apply([0.3] * 4, True, 0.0, 1)[0].any()  # one missed tick: still running
    tau, mode = s.apply([0.3] * 4, True, 0.0, 2)
    assert not tau.any() and mode is Mode.IDLE
    assert s.apply([0.3] * 4, True, 0.0, 0)[1] is Mode.RUN  # packets back: runs again


def test_rate_limit_applies_when_torque_returns_but_not_when_cut():
    s = layer(rate_limit=20.0)  # 0.1 N m per tick
    for _ in range(10):
        s.apply([1.0] * 4, True, 0.0, 0)
    assert np.allclose(s.prev, 1.0)
    assert not s.apply([1.0] * 4, True, 0.0, 5)[0].any()  # cut at once
    np.testing.assert_allclose(s.apply([1.0] * 4, True, 0.0, 0)[0], 0.1)  # back up slowly


@pytest.mark.parametrize("bad", [[np.nan, 0, 0, 0], [0, np.inf, 0, 0], [0.1, 0.2], "x", None])
def test_nonfinite_or_malformed_demand_gives_zero(bad):
    s = layer()
    tau, mode = s.apply(bad, True, 0.0, 0)
    assert not tau.any() and tau.shape == (4,) and s.stats["nonfinite"] == 1


def test_nonfinite_pitch_latches():
    s = layer()
    tau, mode = s.apply([0.1] * 4, True, math.nan, 0)
    assert not tau.any() and s.latched == "non-finite pitch estimate"


def test_safe_start_and_estop():
    s = layer()
    tau, mode = s.apply([0.5] * 4, False, 0.0, 0)
    assert mode is Mode.IDLE and not tau.any()
    s.estop()
    for _ in range(3):
        tau, mode = s.apply([0.5] * 4, True, 0.0, 0)
        assert mode is Mode.ESTOP and not tau.any()


@pytest.mark.parametrize("kw", [dict(tau_max=0), dict(rate_limit=-1), dict(tilt_cutoff=2.0),
                                dict(watchdog_periods=0), dict(tau_max=math.nan)])
def test_config_validation_names_the_field(kw):
    with pytest.raises(ParameterError, match=f"safety.{next(iter(kw))}"):
        SafetyConfig(**kw)
