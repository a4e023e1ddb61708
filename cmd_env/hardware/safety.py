"""The safety layer between the entry and the motors. Always on; every torque passes through it.

Per control tick, :meth:`SafetyLayer.apply` turns the entry's demanded torques into the torques
and the mode sent to the robot, in this order (the first rule that fires decides):

1. **e-stop** (:meth:`SafetyLayer.estop`, or an e-stop request from the operator): mode ESTOP,
   zero torque, latched for the rest of the run.
2. **fault latch**: a tilt beyond ``tilt_cutoff`` (``|theta_p|`` of the estimate) latches the
   motors off (mode IDLE, zero torque) for the rest of the run; so does an exception of the
   entry (``fault("...")``). Re-arming needs a new run (a real robot: a person picks it up).
3. **safe start**: until the state estimate is valid (:class:`~cmd_env.hardware.estimator.
   StateEstimator` warm-up), mode IDLE, zero torque.
4. **watchdog**: if the last ``watchdog_periods`` ticks (default 2) brought no new sensor
   packet, zero torque (mode IDLE) until packets arrive again (then RUN resumes, rate-limited
   from zero).
5. **NaN/inf guard**: a non-finite demanded torque (or estimate) gives zero torque for this
   tick (counted in ``stats["nonfinite"]``).
6. **clamp and rate limit**: ``tau`` clipped to ``[-tau_max, tau_max]`` per wheel, then each
   wheel's change per tick limited to ``rate_limit * dt`` [N m/s * s]. Rules 1-5 go to zero
   immediately (cutting torque is never rate limited); the rate limit applies when torque
   returns.

Every torque the layer returns is finite and within ``[-tau_max, tau_max]`` (tested with
fuzzed packets in tests/hardware/test_fuzz.py). Counts of every rule are in :attr:`stats`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from cmd_env.errors import ParameterError
from cmd_env.hardware.protocol import Mode


@dataclass(frozen=True)
class SafetyConfig:
    """Limits of the safety layer (SI units)."""

    tau_max: float = 1.0
    """per-wheel torque clamp [N m] (default: params.tau_max)"""
    rate_limit: float = 200.0
    """largest torque change per second [N m/s] per wheel (200: 0 -> 1 N m in 5 ms)"""
    tilt_cutoff: float = 0.8
    """|theta_p| beyond which the motors latch off [rad]"""
    watchdog_periods: int = 2
    """ticks without a new sensor packet before the torque goes to zero"""

    def __post_init__(self):
        for name in ("tau_max", "rate_limit", "tilt_cutoff"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v) or v <= 0:
                raise ParameterError(f"safety.{name}", v, "a finite number > 0")
        if not self.tilt_cutoff < math.pi / 2:
            raise ParameterError("safety.tilt_cutoff", self.tilt_cutoff, "(0, pi/2) rad")
        w = self.watchdog_periods
        if isinstance(w, bool) or not isinstance(w, (int, np.integer)) or not 1 <= w <= 100:
            raise ParameterError("safety.watchdog_periods", w, "an integer in [1, 100]")


class SafetyLayer:
    """State machine of the rules in the module docstring; one instance per run."""

    def __init__(self, config: SafetyConfig, n_w: int, dt: float):
        if not (isinstance(dt, (int, float)) and math.isfinite(dt) and dt > 0):
            raise ParameterError("dt", dt, "a finite control period > 0 [s]")
        self.cfg = config
        self.n_w = int(n_w)
        self.dt = float(dt)
        self.prev = np.zeros(self.n_w)
        self.estopped = False
        self.latched: str | None = None
        self.stats = dict(estop=0, latched=0, safe_start=0, watchdog=0, nonfinite=0, clamped=0,
                          rate_limited=0, run=0)

    def estop(self) -> None:
        self.estopped = True

    def fault(self, reason: str) -> None:
        """Latch the motors off for the rest of the run (``reason`` kept in :attr:`latched`)."""
        if self.latched is None:
            self.latched = str(reason)

    def _zero(self, key: str, mode: Mode):
        self.stats[key] += 1
        self.prev = np.zeros(self.n_w)
        return self.prev.copy(), mode

    def apply(self, tau_demanded, estimate_valid: bool, theta_p: float, missed_ticks: int):
        """``(tau (n_w,), mode)`` for this tick (module docstring, rules 1-6)."""
        cfg = self.cfg
        if self.estopped:
            return self._zero("estop", Mode.ESTOP)
        if self.latched is None and estimate_valid and not (math.isfinite(theta_p) and abs(theta_p) <= cfg.tilt_cutoff):
            self.fault(f"tilt |theta_p| = {abs(theta_p):.3g} rad > tilt_cutoff = {cfg.tilt_cutoff:g} rad"
                       if math.isfinite(theta_p) else "non-finite pitch estimate")
        if self.latched is not None:
            return self._zero("latched", Mode.IDLE)
        if not estimate_valid:
            return self._zero("safe_start", Mode.IDLE)
        if missed_ticks >= cfg.watchdog_periods:
            return self._zero("watchdog", Mode.IDLE)
        try:
            tau = np.asarray(tau_demanded, dtype=float).reshape(-1)
        except (TypeError, ValueError):
            tau = np.full(self.n_w, np.nan)
        if tau.shape != (self.n_w,) or not np.all(np.isfinite(tau)):
            return self._zero("nonfinite", Mode.IDLE)
        # clamp, then rate-limit, then clamp again, per wheel in Python floats (n_w numbers:
        # cheaper than a dozen numpy calls per tick)
        lim = cfg.tau_max
        step = cfg.rate_limit * self.dt
        vals = []
        clamped = limited = False
        for x, p in zip(tau.tolist(), self.prev.tolist()):
            c = lim if x > lim else -lim if x < -lim else x
            clamped |= c != x
            o = p + step if c > p + step else p - step if c < p - step else c
            limited |= o != c
            vals.append(lim if o > lim else -lim if o < -lim else o)
        if clamped:
            self.stats["clamped"] += 1
        if limited:
            self.stats["rate_limited"] += 1
        out = np.array(vals)
        self.prev = out
        self.stats["run"] += 1
        return out.copy(), Mode.RUN
