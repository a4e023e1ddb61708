"""The adapter: a fixed-rate loop ``read -> estimate -> entry -> safety -> write`` (100-1000 Hz).

Tick ``k`` (deadline ``start + k dt``; the loop sleeps until ``spin_s`` before the deadline,
then spins):

1. **read** every packet that has arrived; malformed ones (:class:`~cmd_env.hardware.protocol.
   ProtocolError`, wrong ``n_w``, non-finite or implausible readings, :data:`PLAUSIBLE`) are
   counted and dropped; of the sensor
   packets only one newer (sequence number) than the last one used is kept (late, reordered
   packets are dropped); the newest truth packet (simulated robots) is kept for the log.
2. **estimate**: :class:`~cmd_env.hardware.estimator.StateEstimator` folds in the new sensor
   packet (if any; otherwise the estimate is held and the tick counts as missed).
3. **entry**: ``obs = bundle.observe(p, v, reference(t))``, ``action = bundle.predict(obs)``,
   ``tau = bundle.torque(action)`` -- only once the estimate is valid and while no fault is
   latched. The bundle is reset on the first such tick. An exception of the entry latches a
   fault (the safety layer turns the motors off; the run continues and is reported).
4. **safety**: :class:`~cmd_env.hardware.safety.SafetyLayer` (clamp, rate limit, tilt latch,
   watchdog, NaN guard, e-stop, safe start).
5. **write** one command packet (mode, torques, ``ack`` = the sensor sequence number used).

**Log** (the format of ``cmd-bench eval --log``, docs/hardware.md): metadata lines, the header
``t,x,y,phi,theta_p,v_x,v_y,phi_dot,theta_p_dot,ref_0,ref_1,ref_2,tau_0..``, then one row per
control period ``k`` with ``t = (k + 1) dt`` (the end of the period, relative to the first RUN
tick), the state at that time (the truth packet's state when the robot sends one -- ``# state:
truth`` -- else the estimate, ``# state: estimate``), the reference at that time ``t`` (as the
env reports ``info["reference"]`` at the end of a step: the reference of the next period) and
the torques sent for period ``k``. Rows start at the first tick in mode RUN; the file is written atomically at the
end of the run (also after an error or Ctrl-C).

**Entry period**: the loop period ``1 / rate_hz`` may be the bundle's ``dt`` or an integer
fraction of it (``policy_every = dt * rate_hz`` ticks per entry period, e.g. a 10 ms policy in a
200 Hz loop every 2nd tick, in a 500 Hz loop every 5th). The entry then runs on the RUN ticks
``run_k, run_k + m, ...`` and its torque is held over the ``m`` ticks in between (the
zero-order hold the env applies over one control period); reading, estimating, the safety layer
(watchdog, tilt, clamp, rate limit) and the command packet run every tick. The log has one row
per loop tick (``dt`` = the loop period; ``# entry_dt`` = the bundle's).

**Timing** (``summary["timing"]``): per tick the lateness of the tick start after its deadline
and the compute time; a *missed deadline* is a tick whose command was sent after the next
tick's deadline. The loop (:meth:`Adapter.run`) waits with :func:`~cmd_env.hardware.rt.
wait_until` (sleep, then spin the last ``spin_s``), runs with Python's cyclic garbage collector
off (``gc.freeze`` of everything allocated before, ``gc.disable`` while looping: a full
collection would stall a tick by milliseconds) and keeps its log and timings in preallocated
arrays.
"""

from __future__ import annotations

import gc
import math
import time
from dataclasses import dataclass, field

import numpy as np

from cmd_env.errors import ParameterError
from cmd_env.hardware import protocol as proto
from cmd_env.hardware.estimator import EstimatorConfig, StateEstimator
from cmd_env.hardware.protocol import Mode, ProtocolError
from cmd_env.hardware.rt import wait_until
from cmd_env.hardware.safety import SafetyConfig, SafetyLayer

LOG_FORMAT = "cmd-bench-log/1"


#: largest plausible readings: a sensor packet beyond them is dropped as corrupt (it would
#: otherwise overflow the estimate) -- |gyro| [rad/s], |accel| [m/s^2], |encoder rate| [rad/s],
#: |encoder angle| [rad]
PLAUSIBLE = dict(gyro=1e3, accel=1e3, enc_rate=1e4, enc_angle=1e9)


_PLAUSIBLE_ITEMS = tuple(PLAUSIBLE.items())


def plausible(pkt) -> bool:
    """Whether every reading of a sensor packet is finite and within :data:`PLAUSIBLE` (NaN
    fails every comparison; a handful of floats: plain Python beats numpy calls here)."""
    for k, lim in _PLAUSIBLE_ITEMS:
        for x in getattr(pkt, k).tolist():
            if not -lim <= x <= lim:
                return False
    return True


class ReferenceSchedule:
    """Piecewise-constant reference: ``[(t_start, (r0, r1, r2)), ...]`` (t from the first RUN tick)."""

    def __init__(self, segments):
        try:
            segs = sorted((float(t), tuple(float(x) for x in r)) for t, r in segments)
        except (TypeError, ValueError):
            raise ParameterError("reference", segments, "a list of [t_start, [r0, r1, r2]]") from None
        if not segs or any(len(r) != 3 or not all(math.isfinite(x) for x in r) for _, r in segs):
            raise ParameterError("reference", segments, "a non-empty list of [t_start, [r0, r1, r2]] (finite)")
        if segs[0][0] > 0:
            segs.insert(0, (0.0, (0.0, 0.0, 0.0)))
        self.segments = segs

    @classmethod
    def constant(cls, ref):
        return cls([(0.0, ref)])

    def __call__(self, t: float):
        r = self.segments[0][1]
        for t0, ref in self.segments:
            if t >= t0:
                r = ref
            else:
                break
        return r


@dataclass
class AdapterConfig:
    rate_hz: float = 200.0
    duration: float = 10.0
    """seconds of RUN (after the safe start)"""
    spin_s: float = 0.0002
    """busy-wait this long before each deadline (0: sleep only)"""
    max_safe_start: float = 5.0
    """give up if the estimate is not valid after this many seconds (no robot?)"""
    safety: SafetyConfig = field(default_factory=SafetyConfig)
    estimator: EstimatorConfig = field(default_factory=EstimatorConfig)
    estop_at: float | None = None
    """trigger the e-stop at this RUN time [s] (tests, demonstrations)"""
    realtime: int | None = None
    """run the loop under SCHED_FIFO at this priority (1-99) where permitted (:mod:`cmd_env.hardware.rt`)"""
    cpu: int | None = None
    """pin the loop to this CPU (``os.sched_setaffinity``) where permitted; None: any CPU"""

    def __post_init__(self):
        if not 100 <= float(self.rate_hz) <= 1000:
            raise ParameterError("rate_hz", self.rate_hz, "[100, 1000] Hz")
        if not (math.isfinite(self.duration) and self.duration > 0):
            raise ParameterError("duration", self.duration, "> 0 [s]")
        if not 0 <= self.spin_s < 0.5 / self.rate_hz:
            raise ParameterError("spin_s", self.spin_s, f"[0, half a period = {0.5 / self.rate_hz:g}) s")


class Adapter:
    """One run of a bundle against a robot (real or simulated) over ``transport``."""

    def __init__(self, bundle, transport, config: AdapterConfig, reference: ReferenceSchedule | None = None,
                 entry_name: str = "bundle"):
        self.bundle = bundle
        self.transport = transport
        self.cfg = config
        self.dt = 1.0 / float(config.rate_hz)
        self.n_w = bundle.n_w
        ratio = float(bundle.dt) * float(config.rate_hz)
        m = int(round(ratio))
        if m < 1 or abs(ratio - m) > 1e-6:
            raise ParameterError("rate_hz", config.rate_hz,
                                 f"1 / dt of the bundle = {1.0 / bundle.dt:g} Hz or an integer multiple of it "
                                 f"(its entry was exported for dt = {bundle.dt:g} s; re-export for another rate)")
        self.policy_every = m
        """loop ticks per entry period (module docstring, "Entry period")"""
        tau_max = bundle.params.tau_max
        if config.safety.tau_max > tau_max:
            raise ParameterError("safety.tau_max", config.safety.tau_max, f"<= params.tau_max = {tau_max}")
        self.safety = SafetyLayer(config.safety, self.n_w, self.dt)
        self.estimator = StateEstimator(bundle.params, config.estimator)
        self.reference = reference or ReferenceSchedule.constant((0.0, 0.0, 0.0))
        self.entry_name = entry_name
        self._rows = np.empty((0, 12 + self.n_w))
        self._n_rows = 0
        self.stats = dict(ticks=0, run_ticks=0, bad_packets=0, stale_packets=0, sensor_packets=0, missed_ticks=0,
                          entry_errors=0, truth_packets=0, entry_calls=0)
        self.lateness: list[float] = []
        self.compute: list[float] = []
        self.missed_deadlines = 0
        self.backend = None
        self._estop = False
        self.commands: list[tuple[float, int, np.ndarray]] = []  # (wall time sent, mode, tau)
        self.keep_commands = False
        self._zeros = np.zeros(self.n_w)
        self._truth = None
        self.last_sensor_wall = None

    def warm_up(self) -> None:
        """Run the entry once on a copy at rest (compiles numba kernels, loads lazily imported
        modules) so the first real tick is not slow."""
        import copy

        try:
            b = copy.deepcopy(self.bundle)
        except TypeError:  # an onnxruntime session cannot be copied; that runtime is stateless
            b = self.bundle
        p, v = np.zeros(4), np.zeros(4)
        try:
            b.reset()
            b.torque(b.predict(b.observe(p, v, self.reference(0.0)))[0])
        except Exception:  # noqa: BLE001 - a failing entry is reported by the run itself
            pass

    def estop(self) -> None:
        """Request the e-stop (safe from a signal handler or another thread)."""
        self._estop = True

    # ------------------------------------------------------------------ one tick
    def _read(self):
        new_sensor = None
        last = self._last_seq
        for data in self.transport.recv_all():
            try:
                pkt = proto.decode(data)
            except ProtocolError:
                self.stats["bad_packets"] += 1
                continue
            if isinstance(pkt, proto.SensorPacket):
                if pkt.n_w != self.n_w or not plausible(pkt):
                    self.stats["bad_packets"] += 1
                    continue
                if last is not None and not proto.seq_newer(pkt.seq, last):
                    self.stats["stale_packets"] += 1
                    continue
                if new_sensor is not None:
                    self.stats["stale_packets"] += 1  # superseded within the tick: skip, keep the newest
                new_sensor = pkt
                last = pkt.seq
            elif isinstance(pkt, proto.TruthPacket):
                if proto.finite(pkt.p, pkt.v) and (self._truth is None or proto.seq_newer(pkt.seq, self._truth.seq)):
                    self._truth = pkt
                    self.backend = pkt.backend
                    self.stats["truth_packets"] += 1
            else:
                self.stats["bad_packets"] += 1
        self._last_seq = last
        return new_sensor

    def begin(self) -> None:
        """Reset the per-run state (called by :meth:`run`; call it before driving :meth:`tick`
        by hand)."""
        self._last_seq = None
        self._truth = None
        self._missed = 0
        self.run_k = None  # tick index of the first RUN tick
        self._prev = None  # tau of the previous RUN-phase tick, logged at the next tick
        self._reset_done = False
        self._hold = 0  # ticks left on the held entry torque
        self._tau_held = self._zeros
        self._start = time.perf_counter()

    @property
    def rows(self) -> np.ndarray:
        """The log rows so far, ``(n, 12 + n_w)`` (module docstring, "Log")."""
        return self._rows[: self._n_rows]

    def tick(self, k: int, t_tick: float | None = None):
        """Tick ``k`` (module docstring, steps 1-5); returns ``(tau, mode)`` as sent."""
        est, safety, bundle = self.estimator, self.safety, self.bundle
        dt = self.dt
        if t_tick is None:
            t_tick = time.perf_counter()
        pkt = self._read()
        if pkt is not None:
            self.last_sensor_wall = t_tick
            est.update(pkt)
            self.stats["sensor_packets"] += 1
            self._missed = 0
        else:
            self._missed += 1
            self.stats["missed_ticks"] += 1
        run_k = self.run_k
        t_run = (k - run_k) * dt if run_k is not None else 0.0
        ref = self.reference(t_run)
        if self._estop or (self.cfg.estop_at is not None and run_k is not None and t_run >= self.cfg.estop_at):
            safety.estop()
        tau_d = self._zeros
        if est.valid and safety.latched is None and not safety.estopped:
            if self._hold > 0:  # between two entry ticks: the entry's torque is held
                self._hold -= 1
                tau_d = self._tau_held
            else:
                try:
                    if not self._reset_done:
                        bundle.reset()
                        self._reset_done = True
                    obs = bundle.observe(est.p, est.v, ref)
                    action, _ = bundle.predict(obs, episode_start=None, deterministic=True)
                    tau_d = self._tau_held = bundle.torque(action)
                    self._hold = self.policy_every - 1
                    self.stats["entry_calls"] += 1
                except Exception as e:  # noqa: BLE001 - any entry failure turns the motors off
                    self.stats["entry_errors"] += 1
                    safety.fault(f"entry raised {type(e).__name__}: {e}")
                    tau_d = self._zeros
        tau, mode = safety.apply(tau_d, est.valid, float(est.p[3]), self._missed)
        ack = self._last_seq or 0
        self.transport.send(proto.encode_command(k, int((t_tick - self._start) * 1e6), mode, tau, ack))
        if self.keep_commands:
            self.commands.append((time.perf_counter(), int(mode), tau.copy()))
        if run_k is None and mode == Mode.RUN:
            self.run_k = run_k = k
        if run_k is not None:
            if self._prev is not None:  # the row of the period that ends now: ref(t) as the env reports it
                self._log_row(t_run, ref, self._prev)
            self._prev = tau
            self.stats["run_ticks"] += 1
        self.stats["ticks"] = k + 1
        return tau, mode

    def run(self, progress=None) -> dict:
        """The real-time loop: ticks at ``rate_hz`` until ``duration`` seconds of RUN have passed
        (or the safe start timed out, or an e-stop came before RUN); returns :meth:`summary`."""
        cfg = self.cfg
        dt = self.dt
        from cmd_env.hardware.rt import pinned, realtime

        self.warm_up()
        with pinned(cfg.cpu) as where, realtime(cfg.realtime) as status:
            self.scheduler = status if cfg.cpu is None else f"{status}, {where}"
            n = int(round(cfg.duration / dt)) + int(round(cfg.max_safe_start / dt)) + 8
            self._reserve(n)
            gc_was_on = gc.isenabled()
            gc.collect()
            gc.freeze()  # objects allocated so far are never scanned again
            gc.disable()  # no collection pause inside the loop
            try:
                return self._loop(progress)
            finally:
                if gc_was_on:
                    gc.enable()
                gc.unfreeze()

    def _loop(self, progress):
        cfg = self.cfg
        dt = self.dt
        self.begin()
        start = self._start
        spin = cfg.spin_s
        n_run = int(round(cfg.duration / dt))
        k = 0
        try:
            while True:
                deadline = start + k * dt
                t_tick = wait_until(deadline, spin)
                self.lateness.append(t_tick - deadline)
                self.tick(k, t_tick)
                t_sent = time.perf_counter()
                self.compute.append(t_sent - t_tick)
                if t_sent > deadline + dt:
                    self.missed_deadlines += 1
                k += 1
                if progress is not None and k % int(cfg.rate_hz) == 0:
                    progress(k * dt, self)
                if self.run_k is None and k * dt > cfg.max_safe_start:
                    self.stats["gave_up"] = "no valid estimate after max_safe_start (no sensor packets?)"
                    break
                if self.run_k is not None and k - self.run_k >= n_run:
                    break
                if self.safety.estopped and self.run_k is None:
                    break
        finally:
            for _ in range(3):  # leave the robot idle (or e-stopped)
                self.transport.send(proto.encode_command(k, int((time.perf_counter() - start) * 1e6),
                                                         Mode.ESTOP if self.safety.estopped else Mode.IDLE,
                                                         self._zeros, 0))
        return self.summary()

    def _reserve(self, n: int) -> None:
        if self._rows.shape[0] < n:
            new = np.empty((n, 12 + self.n_w))
            new[: self._n_rows] = self._rows[: self._n_rows]
            self._rows = new

    def _log_row(self, t_end, ref, tau):
        if self._truth is not None:
            p, v = self._truth.p, self._truth.v
        else:
            p, v = self.estimator.p, self.estimator.v
        i = self._n_rows
        if i >= self._rows.shape[0]:
            self._reserve(max(64, 2 * i))
        r = self._rows[i]
        r[0] = t_end
        r[1:5] = p
        r[5:9] = v
        r[9:12] = ref
        r[12:] = tau
        self._n_rows = i + 1

    # ------------------------------------------------------------------ results
    def summary(self) -> dict:
        lat = np.asarray(self.lateness) * 1e3
        comp = np.asarray(self.compute) * 1e6
        timing = {}
        if lat.size:
            timing = dict(lateness_ms_p50=float(np.percentile(lat, 50)), lateness_ms_p99=float(np.percentile(lat, 99)),
                          lateness_ms_max=float(lat.max()), compute_us_p50=float(np.percentile(comp, 50)),
                          compute_us_p99=float(np.percentile(comp, 99)), missed_deadlines=self.missed_deadlines)
        rows = self.rows
        out = dict(self.stats, scheduler=getattr(self, "scheduler", None), safety=dict(self.safety.stats), latched=self.safety.latched,
                   estopped=self.safety.estopped, timing=timing, rows=len(rows), policy_every=self.policy_every,
                   state_source="truth" if self._truth is not None else "estimate", backend=self.backend)
        if len(rows):
            out["max_abs_theta_p"] = float(np.max(np.abs(rows[:, 4])))
            out["max_abs_tau"] = float(np.max(np.abs(rows[:, 12:])))
        return out

    def log_text(self) -> str:
        b = self.bundle
        meta = [("format", LOG_FORMAT), ("task", b.task), ("dt", repr(self.dt)), ("n_w", str(self.n_w))]
        if self.policy_every != 1:
            meta.append(("entry_dt", repr(float(b.dt))))
        if b.meta.get("env_id"):
            meta.append(("env_id", b.meta["env_id"]))
        meta.append(("entry", self.entry_name))
        if self.backend:
            meta.append(("backend", self.backend))
        meta.append(("state", "truth" if self._truth is not None else "estimate"))
        meta.append(("source", "cmd-bench hw run"))
        lines = [f"# {k}: {v}" for k, v in meta]
        cols = ["t", "x", "y", "phi", "theta_p", "v_x", "v_y", "phi_dot", "theta_p_dot", "ref_0", "ref_1", "ref_2"]
        cols += [f"tau_{i}" for i in range(self.n_w)]
        lines.append(",".join(cols))
        for r in self.rows:
            lines.append(",".join(format(float(x), ".10g") for x in r))
        return "\n".join(lines) + "\n"

    def write_log(self, path) -> None:
        from cmd_env.provenance import write_atomic

        write_atomic(path, self.log_text())
