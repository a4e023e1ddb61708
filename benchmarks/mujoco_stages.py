"""Where a physics step of the CMD roller model spends its time, and which settings change that.

Two studies for ``benchmarks/bench_mujoco.py`` (``--stages``, ``--variants``); timings are
printed (and written with ``--out``), never checked in.

* :func:`stage_table` -- MuJoCo's own per-stage timers (``data.timer[mjtTimer.mjTIMER_*]``) over
  the env's physics steps (``MujocoCMD.advance``, compiled period, the envs' options), plus the
  model's sizes and the per-step contact / constraint / solver counts. MuJoCo times its stages
  only when a time callback is installed (``mjcb_time``); this one is a numba ``cfunc`` around
  ``clock_gettime(CLOCK_MONOTONIC)`` (native: no Python call per timer, ~0.1 us each), removed
  afterwards.
* :func:`variant_table` -- for each candidate setting: is the trajectory bit-identical to the
  defaults' (every ``qpos``/``qvel`` after each of ``--variant-periods`` random-torque control
  periods from a moving start, contacts coming and going), and the time per control period
  relative to the defaults, as the median of per-period ratios of back-to-back timed periods of
  the same state (both models follow the same trajectory when bit-identical, so each pair
  costs the same work), timed as this thread's CPU time (``time.thread_time``: the time slices
  that other processes take on a shared machine do not count), and as the ratio of the two
  10th percentiles. The candidates are what
  issue #10 asked to try; the verdicts are in docs/mujoco.md "Speed".
"""

from __future__ import annotations

import ctypes
import time

import numpy as np

import mujoco

# the workload: a rolling start, random torques (0.3 N m rms: the robot drives, the rollers hand
# over, contacts come and go, and it falls over after ~50 periods, so the chassis touches too)
START_V = np.array([0.6, 0.8, 1.0, 0.0])
TAU_RMS = 0.3


def _native_timer():
    """A ``mjcb_time`` callback in native code (microseconds, monotonic clock)."""
    import numba

    libc = ctypes.CDLL(None)
    clock = libc.clock_gettime
    clock.argtypes = [ctypes.c_int, ctypes.c_void_p]
    clock.restype = ctypes.c_int

    @numba.cfunc(numba.types.float64())
    def now():
        ts = np.empty(2, np.int64)
        clock(1, ts.ctypes.data)  # CLOCK_MONOTONIC
        return ts[0] * 1e6 + ts[1] * 1e-3

    return now


def _restart(sim):
    sim.reset()
    sim.set_state(np.zeros(4), START_V)


def stage_table(params, options: dict, periods: int = 200, n_sub: int = 10) -> list[str]:
    """Markdown lines: the per-stage time of one physics step and the model's counts."""
    from cmd_env.mujoco import MujocoCMD

    T = mujoco.mjtTimer
    sim = MujocoCMD(params, **options)
    # mj_fwdPosition whole, so that its stage timers run (the envs' compiled period splits it and
    # builds the constraints once: MujocoCMD.split_position; the same trajectory)
    split = sim.split_position
    sim.split_position = False
    m, d = sim.model, sim.data
    rng = np.random.default_rng(0)
    # counts per physics step (one physics step per call: the same physics, sampled every step)
    _restart(sim)
    ncon, nefc, nit = [], [], []
    for _ in range(periods):
        sim.data.ctrl[sim.index.actuators] = TAU_RMS * rng.standard_normal(params.n_w)
        for _ in range(n_sub):
            sim.advance(1)
            ncon.append(d.ncon)
            nefc.append(d.nefc)
            nit.append(int(np.sum(d.solver_niter[: max(1, d.nisland)])))
    cb = _native_timer()
    mujoco.set_mjcb_time(cb.ctypes)
    try:
        rng = np.random.default_rng(0)
        _restart(sim)
        for k in range(T.mjNTIMER):
            d.timer[k].duration = 0
            d.timer[k].number = 0
        wall = 0.0
        for _ in range(periods):
            sim.data.ctrl[sim.index.actuators] = TAU_RMS * rng.standard_normal(params.n_w)
            t0 = time.perf_counter()
            sim.advance(n_sub)
            wall += time.perf_counter() - t0
    finally:
        mujoco.set_mjcb_time(None)
    steps = periods * n_sub

    def us(t):
        return d.timer[int(t)].duration / steps

    pos, fwd, adv = us(T.mjTIMER_POSITION), us(T.mjTIMER_FORWARD), us(T.mjTIMER_ADVANCE)
    vel, act, con = us(T.mjTIMER_VELOCITY), us(T.mjTIMER_ACTUATION), us(T.mjTIMER_CONSTRAINT)
    total = pos + fwd + adv
    pos_parts = [("kinematics (`mj_kinematics`, `mj_comPos`, ...)", T.mjTIMER_POS_KINEMATICS),
                 ("inertia (`mj_crb`, `mj_factorM`)", T.mjTIMER_POS_INERTIA),
                 ("collision (`mj_collision`)", T.mjTIMER_POS_COLLISION),
                 ("  of which broad phase", T.mjTIMER_COL_BROAD),
                 ("  of which narrow phase", T.mjTIMER_COL_NARROW),
                 ("make constraints (`mj_makeConstraint`)", T.mjTIMER_POS_MAKE),
                 ("project constraints (`mj_projectConstraint`)", T.mjTIMER_POS_PROJECT)]
    rows = [("**position stage** (`mj_fwdPosition`)", pos)]
    rows += [("&nbsp;&nbsp;" + name, us(t)) for name, t in pos_parts]
    rest_pos = pos - sum(us(t) for _, t in pos_parts if "of which" not in _)
    rows += [("&nbsp;&nbsp;rest (tendons, transmission, islands)", rest_pos),
             ("**velocity stage** (`mj_fwdVelocity`: passive, bias forces)", vel),
             ("**actuation** (`mj_fwdActuation`)", act),
             ("**acceleration + sensors** (`mj_fwdAcceleration`, `mj_sensorVel/Acc`)", fwd - vel - act - con),
             ("**constraint solver** (`mj_fwdConstraint`, Newton)", con),
             ("**integrator** (`mj_Euler`: implicit joint damping, factor `M + h D`)", adv)]
    out = [f"Per physics step of the envs' model ({params.name} preset, {sim.index.n_rollers} rollers, options "
           f"{options or 'defaults'}; {steps} physics steps of `MujocoCMD.advance` from a rolling start with "
           f"{TAU_RMS} N m rms random torques; MuJoCo's stage timers, native clock callback; `mj_fwdPosition` "
           f"whole, as its timers need{' -- the envs split it and build the constraints once (split_position)' if split else ''}):",
           "",
           "| stage | us per physics step | share |",
           "|---|---|---|"]
    out += [f"| {name} | {t:.2f} | {100 * t / total:.0f} % |" for name, t in rows]
    out += [f"| **sum of MuJoCo's stages** | {total:.2f} | 100 % |",
            f"| wall time per physics step (`advance`, incl. checks, sensors, the roller pre-step, timer calls) | "
            f"{1e6 * wall / steps:.2f} | {100 * 1e6 * wall / steps / total:.0f} % |",
            "",
            f"Model: nbody {m.nbody}, njnt {m.njnt}, nq {m.nq}, nv {m.nv}, ngeom {m.ngeom}, npair {m.npair}, "
            f"nsensor {m.nsensor}, ntree {m.ntree}; per physics step: ncon {np.mean(ncon):.2f} "
            f"(min {min(ncon)}, max {max(ncon)}), nefc {np.mean(nefc):.1f} (max {max(nefc)}), Newton iterations "
            f"{np.mean(nit):.2f} (max {max(nit)} of {m.opt.iterations})"]
    return out


def _variants():
    """``name -> (MujocoCMD options, model modifier or None, what it is)``."""
    D = mujoco.mjtDisableBit

    def disable(bit):
        return lambda m: setattr(m.opt, "disableflags", m.opt.disableflags | int(bit))

    def setopt(name, value):
        return lambda m: setattr(m.opt, name, value)

    return {
        "island discovery off (mjDSBL_ISLAND)": ({}, disable(D.mjDSBL_ISLAND)),
        "sensors off (mjDSBL_SENSOR)": ({}, disable(D.mjDSBL_SENSOR)),
        "island off + sensors off": ({}, lambda m: (disable(D.mjDSBL_ISLAND)(m), disable(D.mjDSBL_SENSOR)(m))),
        "jacobian dense": ({"jacobian": "dense"}, None),
        "jacobian auto": ({"jacobian": "auto"}, None),
        "integrator implicitfast": ({"integrator": "implicitfast"}, None),
        "midphase off (mjDSBL_MIDPHASE)": ({}, disable(D.mjDSBL_MIDPHASE)),
        "parent filter off (mjDSBL_FILTERPARENT)": ({}, disable(D.mjDSBL_FILTERPARENT)),
        "no visual geoms/camera (visual=False)": ({"visual": False}, None),
        "solver iterations cap 20": ({"solver_iterations": 20}, None),
        "line-search iterations cap 20": ({}, setopt("ls_iterations", 20)),
        "noslip_iterations 0 -> 2": ({"noslip_iterations": 2}, None),
        "tolerance 1e-8 -> 1e-6": ({}, setopt("tolerance", 1e-6)),
        "ls_tolerance 0.01 -> 0.1": ({}, setopt("ls_tolerance", 0.1)),
        "warm start off (mjDSBL_WARMSTART)": ({}, disable(D.mjDSBL_WARMSTART)),
        "pyramidal cone": ({"cone": "pyramidal"}, None),
        "PGS solver": ({}, setopt("solver", int(mujoco.mjtSolver.mjSOL_PGS))),
        "pair filter off (pair_filter=False)": ({"pair_filter": False}, None),
        "no pairs: contype/conaffinity bits (contact_pairs=False)": ({"contact_pairs": False}, None),
    }


def _trajectory(sim, periods, n_sub, seed):
    rng = np.random.default_rng(seed)
    _restart(sim)
    out = np.empty((periods, sim.model.nq + sim.model.nv))
    for k in range(periods):
        sim.step(TAU_RMS * rng.standard_normal(sim.n_w), n_sub)
        out[k, : sim.model.nq] = sim.data.qpos
        out[k, sim.model.nq:] = sim.data.qvel
    return out


def variant_table(params, options: dict, periods: int = 150, timed: int = 600, n_sub: int = 10,
                  names=None, progress=print) -> list[str]:
    """Markdown lines: each variant's bit-identity with the defaults and its time ratio."""
    from cmd_env.mujoco import MujocoCMD

    table = _variants()
    names = list(table) if names is None else names

    def make(name):
        opts, mod = table[name] if name else ({}, None)
        sim = MujocoCMD(params, **{**options, **opts})
        if mod is not None:
            mod(sim.model)
        return sim

    base = make(None)
    ref = _trajectory(base, periods, n_sub, 1)
    out = [f"Candidate settings against the envs' defaults ({options or 'defaults'}): bit-identity over {periods} "
           f"random-torque 10 ms periods from a rolling start (every qpos/qvel after each period), time per period "
           f"as the median of {timed} paired back-to-back period ratios (< 1: faster), load average "
           f"{__import__('os').getloadavg()[0]:.1f}:",
           "",
           "| variant | bit-identical | max abs state difference | first differing period | time ratio, median (IQR) | ratio of 10th percentiles |",
           "|---|---|---|---|---|---|"]
    for name in names:
        progress(f"variant: {name}")
        sim = make(name)
        tr = _trajectory(sim, periods, n_sub, 1)
        diff = np.abs(tr - ref).max(axis=1)
        first = int(np.argmax(diff > 0)) if np.any(diff > 0) else None
        rng = np.random.default_rng(2)
        _restart(base)
        _restart(sim)
        tb, tv = np.empty(timed), np.empty(timed)
        for k in range(timed):
            if k % 100 == 0:
                _restart(base)
                _restart(sim)
            tau = TAU_RMS * rng.standard_normal(params.n_w)
            order = (base, sim) if k % 2 == 0 else (sim, base)  # alternate who goes first
            for s in order:  # CPU time of this thread: the time slices other processes take do not count
                t0 = time.thread_time()
                s.step(tau, n_sub)
                dt = time.thread_time() - t0
                (tb if s is base else tv)[k] = dt
        r = tv / tb
        lo, hi = np.percentile(r, [25, 75])
        p10 = np.percentile(tv, 10) / np.percentile(tb, 10)
        out.append(f"| {name} | {'yes' if first is None else 'no'} | {diff.max():.3g} | "
                   f"{'-' if first is None else first} | {np.median(r):.3f} ({lo:.2f}-{hi:.2f}) | {p10:.3f} |")
    return out
