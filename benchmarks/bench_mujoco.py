"""Benchmark: the CMD roller model (single and batched) vs gymnasium's InvertedPendulum-v5.

Everything runs in this one process; timed blocks are interleaved (baseline, model, baseline,
...) so that load from other processes hits all rows alike, and every ratio is the median of
per-round ratios against the named baseline of the same round. Every block starts with one
untimed call (the first call after another row's block pays for cold caches and sleeping pool
threads); the batched rows time ``periods // 4`` batch steps per block, and the batches restart
with the single models. The threaded rows need a free core per thread: the CPU that other
processes used during their blocks (``/proc/stat`` minus this process) and the vCPU steal time
are measured and printed -- on a machine shared with other jobs (their cgroups get their CPU share
whatever our ``nice``), or a VM whose host does not run both vCPUs at once (steal), 2 threads run
no faster than 1 (measured: 0.9-1.0x with one core taken or ~0.7 cores stolen, 1.6-1.8x idle).

Rows (per control period of the CMD envs, 10 ms; InvertedPendulum-v5's env step is 2 mj_steps
of its own 0.02 s timestep... its ``frame_skip`` -- whatever gymnasium does in ``env.step``):

* ``InvertedPendulum-v5 env.step`` -- the baseline (gymnasium, zero action).
* ``InvertedPendulum-v5 mj_step`` -- its bare model, for reference.
* ``CMD MujocoCMD.step (one 10 ms period)`` -- the jointed reference model (``MujocoCMD``'s
  defaults) and the benchmark model the envs step (``BENCHMARK_MODEL``); what the MuJoCo backend
  does per env step:
  ``n_sub = 10 ms / timestep`` physics steps with the per-step ``pre_step`` (massless rollers,
  rolling-friction torque), then ``get_state``. Target: >= 0.15x the baseline env step.
* ``CMD MujocoCMD.step, Python loop`` -- the same with ``compiled_period=False``: the physics
  steps of the period looped in Python (seven MuJoCo binding calls and the compiled pre-step per
  physics step; what ``MujocoCMD`` did before the compiled period loop). Same trajectory.
* ``CMD bare mj_step x n_sub`` -- the same physics without the per-step roller work, looped in
  Python: the ceiling of a Python loop. Its ratio to ``MujocoCMD.step`` is printed too (it is
  load-robust: both rows are MuJoCo-bound and timed back to back).
* ``MujocoBatch N`` -- one 10 ms period of N envs (``--batch``) on ``--threads`` threads,
  reported as env-steps/s relative to the single model's env-steps/s, and the same batch on 1
  thread.
* ``BodyVelocity-MuJoCo-v0 env.step`` -- the single Gymnasium env (task, constraints, reward,
  observation on top of the physics; its backend is ``MujocoBatch(n_envs=1)``, what
  ``make_backend`` gives), the same env on the single-model ``MujocoBackend`` (what
  ``make_backend`` gave before: same trajectory, Python read-out), and ``make_vec(..., num_envs=N)`` -- the batched
  Gymnasium VectorEnv over ``MujocoBatch`` (``--threads`` threads), per env step. The targets:
  single env step >= 0.15x the baseline env step (against the baseline block timed right before
  it); batched env at N = 16 on 2 threads >= 1.8x the single env's steps/s (against the mean of
  the single-env blocks timed right before and right after it: the host's speed changes within
  seconds). The batched-env ratio is also split by round: rounds whose throughput-bound probe
  (below) showed two free cores on both sides of the batched-env blocks (>= ``TWO_CORES``, 1.7x)
  and the others (two hyperthreads of one core, or a core taken: the target assumes 2 cores).

Usage: ``python benchmarks/bench_mujoco.py [--rounds 5] [--periods 100] [--batch 16]
[--threads 2] [--out FILE] [--rounds-out FILE.json]`` (timings: write them to an untracked file;
``--rounds-out``: every round's block times, for the per-round split by the host's state).

Studies instead of the table (``benchmarks/mujoco_stages.py``): ``--stages`` -- MuJoCo's
per-stage timers of a physics step of the envs' model and its counts (nbody, nv, ngeom, ncon,
nefc, Newton iterations); ``--variants [NAMES]`` -- each candidate setting's bit-identity with
the defaults and its paired time ratio (``--variants list`` names them).
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

import mujoco  # noqa: E402


def _busy_ticks():
    """``(busy, steal)`` clock ticks of the whole machine (``/proc/stat``, all CPUs: busy = user,
    nice, system, irq, softirq; steal = time the hypervisor ran something else while a vCPU
    wanted to run), or None where there is no ``/proc/stat``."""
    try:
        with open("/proc/stat") as f:
            t = [int(x) for x in f.readline().split()[1:]]
    except (OSError, ValueError):
        return None
    return sum(t[:7]) - t[3] - t[4], t[7]


#: the throughput-bound probe's 2-thread scaling at or above which a round had two free cores
#: (measured here: 1.8-1.96x when it does, 0.95-1.5x in the host's hyperthread-like minutes)
TWO_CORES = 1.7

_OTHER: dict = {}  # row -> (CPU cores other processes used, vCPU steal in cores) during its timed blocks


def _timed(fn, n: int, row: str | None = None) -> float:
    """Seconds per call of ``fn`` over ``n`` calls, after one untimed call (the first call after
    another row's block pays for caches and idle threads that the steady state does not).
    ``row``: also record in ``_OTHER[row]`` the CPU (in cores) that other processes used meanwhile
    (the machine's busy time from ``/proc/stat`` minus this process's CPU time) and the vCPU steal
    time (a virtual machine whose host does not run both vCPUs at once): a threaded row can only
    scale when both are ~0."""
    fn()
    b0, c0 = _busy_ticks(), time.process_time()
    t0 = time.perf_counter()
    for _ in range(n):
        fn()
    t = time.perf_counter() - t0
    b1, c1 = _busy_ticks(), time.process_time()
    if row is not None and b0 is not None:
        hz = os.sysconf("SC_CLK_TCK")
        _OTHER.setdefault(row, []).append((max(0.0, ((b1[0] - b0[0]) / hz - (c1 - c0)) / t), (b1[1] - b0[1]) / hz / t))
    return t / n


def _cpu_timed(fn, n: int) -> float:
    """CPU seconds of this thread per call of ``fn`` (for code that runs on the calling thread
    alone: the time slices other processes take on a shared machine do not count)."""
    fn()
    t0 = time.thread_time()
    for _ in range(n):
        fn()
    return (time.thread_time() - t0) / n


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--rounds", type=int, default=5)
    ap.add_argument("--periods", type=int, default=100, help="control periods per timed block")
    ap.add_argument("--batch", type=int, default=16)
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--dt", type=float, default=0.01, help="control period [s]")
    ap.add_argument("--python-loop", action="store_true",
                    help="every CMD row with compiled_period=False (the Python period loop: 'before')")
    ap.add_argument("--out", default=None, help="also write the table (markdown) here")
    ap.add_argument("--rounds-out", default=None,
                    help="also write every round's block times [s] here (JSON: row -> one value per round)")
    ap.add_argument("--stages", action="store_true", help="print the per-stage profile of a physics step instead")
    ap.add_argument("--variants", nargs="?", const="all", default=None,
                    help="print the candidate settings' bit-identity and time ratios instead "
                         "(comma-separated names, 'all', or 'list')")
    ap.add_argument("--variant-periods", type=int, default=150, help="periods compared for bit-identity")
    ap.add_argument("--timed-periods", type=int, default=600, help="paired periods timed per variant")
    args = ap.parse_args(argv)
    if args.stages or args.variants:
        return _studies(args)

    import gymnasium

    from cmd_env.model.params import CMDParams
    from cmd_env.mujoco import MujocoCMD, _fast
    from cmd_env.mujoco.batch import MujocoBatch

    env = gymnasium.make("InvertedPendulum-v5")
    env.reset(seed=0)
    a0 = np.zeros(env.action_space.shape)
    ipm, ipd = env.unwrapped.model, env.unwrapped.data

    def ip_env():
        _, _, term, trunc, _ = env.step(a0)
        if term or trunc:
            env.reset(seed=0)

    params = CMDParams.paper()
    mo = {"compiled_period": False} if args.python_loop else {}
    sim = MujocoCMD(params, **mo)
    n_sub = int(round(args.dt / sim.dt))
    tau = np.zeros(params.n_w)
    rng = np.random.default_rng(0)

    def restart(s):
        s.reset()
        s.set_state(np.zeros(4), np.array([0.3, 0.2, 0.5, 0.0]))

    restart(sim)

    def cmd_step():
        sim.step(tau, n_sub)
        sim.get_state()

    # the benchmark model the envs step (BENCHMARK_MODEL: jointless rollers, 24 per wheel, ...);
    # ``sim`` above is the jointed reference model (MujocoCMD's defaults)
    from cmd_env.mujoco.builder import BENCHMARK_MODEL, reference_model

    sim_jl = MujocoCMD(params, **{**BENCHMARK_MODEL, **mo})
    restart(sim_jl)

    def cmd_jl():
        sim_jl.step(tau, n_sub)
        sim_jl.get_state()

    def cmd_jl_bare():
        for _ in range(n_sub):
            mujoco.mj_step(sim_jl.model, sim_jl.data)

    sim_py = MujocoCMD(params, compiled_period=False)
    restart(sim_py)

    def cmd_py():
        sim_py.step(tau, n_sub)
        sim_py.get_state()

    def cmd_bare():
        for _ in range(n_sub):
            mujoco.mj_step(sim.model, sim.data)

    batch = MujocoBatch(params, args.batch, args.dt, n_threads=args.threads, options=mo)
    batch1 = MujocoBatch(params, args.batch, args.dt, n_threads=1, options=mo)
    for b in (batch, batch1):
        b.reset_state(np.arange(args.batch), np.zeros((args.batch, 4)),
                      np.tile([0.3, 0.2, 0.5, 0.0], (args.batch, 1)) + 0.01 * rng.standard_normal((args.batch, 4)))
    TB = np.zeros((args.batch, params.n_w))

    import cmd_env.envs  # noqa: F401  (registers the IDs)

    kw = dict(dt=args.dt, episode_seconds=5.0, **({"mujoco": mo} if mo else {}))
    senv = gymnasium.make("cmd_env/BodyVelocity-MuJoCo-v0", disable_env_checker=True, **kw)
    senv.reset(seed=0)
    from cmd_env.envs.backends import MujocoBackend
    from cmd_env.mujoco.batch import ENV_DEFAULT_OPTIONS

    oenv = gymnasium.make("cmd_env/BodyVelocity-MuJoCo-v0", disable_env_checker=True, **kw)
    oenv.unwrapped.core.backend.close()  # (the same env on the single-model backend)
    oenv.unwrapped.core.backend = MujocoBackend(params, 1, args.dt, 1, {**ENV_DEFAULT_OPTIONS, **mo})
    oenv.reset(seed=0)
    venv = gymnasium.make_vec("cmd_env/BodyVelocity-MuJoCo-v0", num_envs=args.batch,
                              vectorization_mode="vector_entry_point", **kw)
    venv.unwrapped.core.backend.close()  # (the backend's pool: rebuilt with --threads)
    be = venv.unwrapped.core.backend
    be.n_threads = min(args.threads, args.batch)
    be._start_pool()
    venv.reset(seed=0)
    jenv = gymnasium.make("cmd_env/BodyVelocity-MuJoCo-v0", disable_env_checker=True,  # the reference model
                          **{**kw, "mujoco": {**reference_model(), **mo}})
    jenv.reset(seed=0)
    a_s = np.zeros(senv.action_space.shape, dtype=np.float32)
    a_v = np.zeros(venv.action_space.shape, dtype=np.float32)

    def env_step():
        _, _, term, trunc, _ = senv.step(a_s)
        if term or trunc:
            senv.reset()

    def env_jl():
        _, _, term, trunc, _ = jenv.step(a_s)
        if term or trunc:
            jenv.reset()

    def env_old():
        _, _, term, trunc, _ = oenv.step(a_s)
        if term or trunc:
            oenv.reset()


    def nogil_part():  # what the batch's threads run without the GIL: the periods (their physics,
        # ctrl, the read-out, the heading and the warning counts) of all N envs in one compiled
        # call, _fast.period_chunk on the 1-thread batch's envs (the rest of MujocoBatch.step --
        # the torque check, the Python around the call -- holds the GIL)
        b = batch1
        if b._items is None:  # (--python-loop: no compiled period; its per-env periods, an upper estimate)
            for i, s in enumerate(b.sims):
                s.period(TB[i], b.n_sub, i, b._P, b._V, b._D, b._E)
            return
        b._counter.fill(0)
        _fast.period_chunk(b._items, b._counter, TB, b.n_sub, b._P, b._V, b._D, b._E, b._res, b._bad, 0, 1)

    def venv_serial():  # the batched env with its backend stepping on the calling thread
        pool, be._pool = be._pool, None
        try:
            venv.step(a_v)
        finally:
            be._pool = pool

    # how many cores the host gives two threads right now: a GIL-free arithmetic loop (no memory
    # traffic, no MuJoCo) on 1 and on 2 threads, timed in every round beside the batch's rows
    import numba

    @numba.njit(nogil=True)
    def spin(n):
        s = 0.0
        for k in range(n):
            s = s * 0.999999 + (k & 7)
        return s

    @numba.njit(nogil=True)
    def spin_wide(n):  # the same arithmetic in 32 independent chains: bound by the core's
        # floating-point throughput, not its latency (two hyperthreads of one core share that
        # throughput; two cores do not -- the latency-bound loop above scales on either)
        acc = np.zeros(32)
        for k in range(n):
            x = float(k & 7)
            for j in range(32):
                acc[j] = acc[j] * 0.999999 + x
        return acc.sum()

    spin(10)
    spin_wide(10)
    from concurrent.futures import ThreadPoolExecutor

    probe_pool = ThreadPoolExecutor(max(1, args.threads - 1))
    n_spin = 300_000  # (either loop: ~1-3 ms per call)

    def on_one(f):  # the probe's work for every thread, on this thread alone
        def run():
            for _ in range(args.threads):
                f(n_spin)
        return run

    def on_all(f):  # the same work on ``--threads`` threads at once
        def run():
            fs = [probe_pool.submit(f, n_spin) for _ in range(args.threads - 1)]
            f(n_spin)
            for x in fs:
                x.result()
        return run

    spin1, spin_t, spinw1, spinw_t = on_one(spin), on_all(spin), on_one(spin_wide), on_all(spin_wide)

    def py_ref():  # a fixed pure-Python loop: how fast this host runs the interpreter right now
        s = 0
        for k in range(1000):
            s += k * k
        return s

    rows = {k: [] for k in ("ip_env", "ip_mj", "cmd", "cmd_py", "cmd_bare", "batch", "batch1", "env", "venv",
                            "nogil", "venv1", "env_old", "cmd_jl", "cmd_jl_bare", "env_jl", "ip_env_adj", "py_ref",
                            "spin1", "spin_t", "env_after", "spinw1", "spinw_t", "spinw1_after", "spinw_t_after")}
    cpu = {k: [] for k in ("nogil", "batch1", "venv1", "env")}
    n = args.periods
    def restart_batches():
        for b in (batch, batch1):
            b.reset_state(np.arange(args.batch), np.zeros((args.batch, 4)),
                          np.tile([0.3, 0.2, 0.5, 0.0], (args.batch, 1)) + 0.01 * rng.standard_normal((args.batch, 4)))

    # batched rows: blocks of nb steps (each step is N env steps; one untimed step first, see _timed)
    nb = max(2, args.periods // 4)
    for r in range(args.rounds):
        if r % 2 == 0:  # keep the robots near the start (they drift at constant torque)
            restart(sim)
            restart(sim_py)
            restart(sim_jl)
            restart_batches()
        rows["ip_env"].append(_timed(ip_env, 10 * n))
        rows["ip_mj"].append(_timed(lambda: mujoco.mj_step(ipm, ipd), 10 * n))
        rows["cmd"].append(_timed(cmd_step, n))
        rows["cmd_py"].append(_timed(cmd_py, n))
        rows["cmd_bare"].append(_timed(cmd_bare, n))
        rows["cmd_jl"].append(_timed(cmd_jl, n))
        rows["cmd_jl_bare"].append(_timed(cmd_jl_bare, n))
        rows["env_jl"].append(_timed(env_jl, n))
        rows["batch"].append(_timed(lambda: batch.step(TB), nb, "batch") / args.batch)
        rows["batch1"].append(_timed(lambda: batch1.step(TB), nb, "batch1") / args.batch)
        rows["spin_t"].append(_timed(spin_t, 20))
        rows["spin1"].append(_timed(spin1, 20))
        rows["spinw_t"].append(_timed(spinw_t, 20))
        rows["spinw1"].append(_timed(spinw1, 20))
        # the single-env target's baseline block right before the env's (this host's speed changes
        # over seconds, the interpreter's most: py_ref), and the host reference after it
        rows["ip_env_adj"].append(_timed(ip_env, 10 * n))
        rows["env"].append(_timed(env_step, n, "env"))
        # the batched-env target's blocks: the batched env between two single-env blocks (the
        # ratio is taken against their mean: a host speed change across them hits both sides)
        rows["venv"].append(_timed(lambda: venv.step(a_v), nb, "venv") / args.batch)
        rows["env_after"].append(_timed(env_step, n))
        # (the throughput-bound probe again, so that the host's state on both sides of the
        # batched-env blocks is known: the per-round split below)
        rows["spinw_t_after"].append(_timed(spinw_t, 20))
        rows["spinw1_after"].append(_timed(spinw1, 20))
        rows["py_ref"].append(_timed(py_ref, n))
        rows["env_old"].append(_timed(env_old, n))
        rows["nogil"].append(_timed(nogil_part, nb) / args.batch)
        rows["venv1"].append(_timed(venv_serial, nb) / args.batch)
        # the same serial blocks in CPU time (load-robust shares)
        cpu["nogil"].append(_cpu_timed(nogil_part, nb))
        cpu["batch1"].append(_cpu_timed(lambda: batch1.step(TB), nb))
        cpu["venv1"].append(_cpu_timed(venv_serial, nb))
        cpu["env"].append(_cpu_timed(env_step, n))
    per = {k: np.array(v) for k, v in rows.items()}
    base = per["ip_env"]

    def ratio(k):  # rate ratio vs the baseline env step, median of rounds
        return float(np.median(base / per[k]))

    def med(k):
        return float(np.median(per[k]))

    env_adj = float(np.median(per["ip_env_adj"] / per["env"]))  # (the single-env target's ratio)
    # (the batched-env target's ratio: the single env's blocks right before and right after it)
    venv_adj = float(np.median(0.5 * (per["env"] + per["env_after"]) / per["venv"]))

    lines = [
        f"MuJoCo benchmark: paper preset; the envs (and the batch) step the benchmark model (BENCHMARK_MODEL, 24 rollers), the MujocoCMD rows the jointed reference model unless named (timestep {sim.dt:g} s, {n_sub} physics "
        f"steps per {args.dt:g} s period{'; --python-loop: compiled_period=False' if mo else ''}); MuJoCo {mujoco.__version__}, {os.cpu_count()} CPUs visible, "
        f"load average {os.getloadavg()[0]:.1f}; {args.rounds} interleaved rounds, medians",
        "",
        "| row | us per env step | env steps/s | ratio vs InvertedPendulum-v5 env.step |",
        "|---|---|---|---|",
        f"| InvertedPendulum-v5 env.step (baseline) | {med('ip_env') * 1e6:.1f} | {1 / med('ip_env'):.0f} | 1.00 |",
        f"| InvertedPendulum-v5 bare mj_step | {med('ip_mj') * 1e6:.1f} | {1 / med('ip_mj'):.0f} | {ratio('ip_mj'):.2f} |",
        f"| CMD MujocoCMD.step, one {args.dt:g} s period, reference model (jointed, 12 rollers) | {med('cmd') * 1e6:.1f} | {1 / med('cmd'):.0f} | {ratio('cmd'):.3f} |",
        f"| CMD MujocoCMD.step, Python loop (compiled_period=False) | {med('cmd_py') * 1e6:.1f} | {1 / med('cmd_py'):.0f} | {ratio('cmd_py'):.3f} |",
        f"| CMD bare mj_step x {n_sub} (no pre_step) | {med('cmd_bare') * 1e6:.1f} | {1 / med('cmd_bare'):.0f} | {ratio('cmd_bare'):.3f} |",
        f"| CMD MujocoCMD.step, benchmark model (the envs'; nv {sim_jl.model.nv} vs {sim.model.nv}, "
        f"nbody {sim_jl.model.nbody} vs {sim.model.nbody}) | {med('cmd_jl') * 1e6:.1f} | {1 / med('cmd_jl'):.0f} | {ratio('cmd_jl'):.3f} |",
        f"| CMD bare mj_step x {n_sub}, benchmark model | {med('cmd_jl_bare') * 1e6:.1f} | {1 / med('cmd_jl_bare'):.0f} | {ratio('cmd_jl_bare'):.3f} |",
        f"| BodyVelocity-MuJoCo-v0 env.step on the reference model (mujoco=reference_model()) | {med('env_jl') * 1e6:.1f} | {1 / med('env_jl'):.0f} | {ratio('env_jl'):.3f} |",
        f"| MujocoBatch N={args.batch}, {args.threads} threads (per env) | {med('batch') * 1e6:.1f} | {1 / med('batch'):.0f} | {ratio('batch'):.3f} |",
        f"| MujocoBatch N={args.batch}, 1 thread (per env) | {med('batch1') * 1e6:.1f} | {1 / med('batch1'):.0f} | {ratio('batch1'):.3f} |",
        f"| BodyVelocity-MuJoCo-v0 env.step (benchmark model) | {med('env') * 1e6:.1f} | {1 / med('env'):.0f} | "
        f"{ratio('env'):.3f} ({env_adj:.3f} against the baseline block timed right before it) |",
        f"| same env on MujocoBackend (the single-model backend, before) | {med('env_old') * 1e6:.1f} | "
        f"{1 / med('env_old'):.0f} | {ratio('env_old'):.3f} |",
        f"| make_vec BodyVelocity-MuJoCo-v0 N={args.batch}, {args.threads} threads (per env) | {med('venv') * 1e6:.1f} | {1 / med('venv'):.0f} | {ratio('venv'):.3f} |",
        "",
        f"MujocoCMD.step (reference model) vs InvertedPendulum-v5 env.step: {ratio('cmd'):.3f}x; Python loop "
        f"{ratio('cmd_py'):.3f}x; load-robust: bare mj_step x {n_sub} / MujocoCMD.step time "
        f"{float(np.median(per['cmd_bare'] / per['cmd'])):.2f} (Python loop "
        f"{float(np.median(per['cmd_bare'] / per['cmd_py'])):.2f}); "
        f"single env step (benchmark model): {env_adj:.3f}x against the adjacent baseline block, {ratio('env'):.3f}x "
        f"against the round's first (target >= 0.15x) -> {'MET' if env_adj >= 0.15 else 'NOT MET'} "
        f"(host speed: baseline {med('ip_env_adj') * 1e6:.1f} us, pure-Python reference loop {med('py_ref') * 1e6:.1f} us; "
        f"the ratio is higher when the host runs the interpreter slowly: docs/mujoco.md); "
        f"MujocoBatch(n_envs=1) vs MujocoBackend env step: {float(np.median(per['env_old'] / per['env'])):.2f}x faster",
        f"benchmark model vs the reference model, same process: "
        f"MujocoCMD.step {float(np.median(per['cmd'] / per['cmd_jl'])):.2f}x faster, bare mj_step "
        f"{float(np.median(per['cmd_bare'] / per['cmd_jl_bare'])):.2f}x, env step "
        f"{float(np.median(per['env_jl'] / per['env'])):.2f}x; reference-model single env step {ratio('env_jl'):.3f}x",
        f"MujocoBatch N={args.batch} on {args.threads} threads vs the single (benchmark) model: "
        f"{float(np.median(per['cmd_jl'] / per['batch'])):.2f}x env steps/s; "
        f"{args.threads} threads vs 1 thread: {float(np.median(per['batch1'] / per['batch'])):.2f}x "
        f"(the host's {args.threads}-thread scaling of a GIL-free arithmetic loop, same rounds: "
        f"{float(np.median(per['spin1'] / per['spin_t'])):.2f}x latency-bound, "
        f"{float(np.median(per['spinw1'] / per['spinw_t'])):.2f}x throughput-bound)",
        f"batched env N={args.batch} on {args.threads} threads vs the single env: "
        f"{venv_adj:.2f}x env steps/s against the single-env blocks timed right before and right after it "
        f"(target >= 1.8x) -> {'MET' if venv_adj >= 1.8 else 'NOT MET'}; "
        f"{float(np.median(per['env'] / per['venv'])):.2f}x against the block before alone, "
        f"{float(np.median(per['env_after'] / per['venv'])):.2f}x against the block after alone",
    ]
    # the batched-env target by the host's state in its round: the throughput-bound probe's
    # 2-thread scaling right before and right after the round's batched-env blocks -- two free
    # cores give ~1.9x, two hyperthreads of one core (or a core taken by another job) ~1.0-1.4x
    if args.threads == 2:
        rr = 0.5 * (per["env"] + per["env_after"]) / per["venv"]
        probe = np.minimum(per["spinw1"] / per["spinw_t"], per["spinw1_after"] / per["spinw_t_after"])
        two = probe >= TWO_CORES
        parts = []
        for sel, what in ((two, f"two free cores (probe >= {TWO_CORES}x on both sides)"),
                          (~two, f"less than two (probe < {TWO_CORES}x on a side)")):
            if sel.any():
                parts.append(f"{what}: {int(sel.sum())} of {args.rounds} rounds, ratio {np.min(rr[sel]):.2f}-"
                             f"{np.max(rr[sel]):.2f}x (median {np.median(rr[sel]):.2f}x), "
                             f"met in {int(np.sum(rr[sel] >= 1.8))}")
        lines.append("batched env vs the single env by round and the host's state around its blocks: "
                     + "; ".join(parts))
    if _OTHER:
        oth = {k: np.array(v) for k, v in _OTHER.items()}
        lines.append("CPU used by other processes / vCPU steal during the timed blocks (cores of " f"{os.cpu_count()}; "
                     "medians over rounds; /proc/stat minus this process): "
                     + ", ".join(f"{k} {np.median(v[:, 0]):.2f} / {np.median(v[:, 1]):.2f}" for k, v in oth.items())
                     + f" -> the {args.threads}-thread rows can show their scaling only where both are ~0"
                     f" (load average at the end {os.getloadavg()[0]:.1f})")
    # load-robust view of the threads: the GIL-free share f of a serial batched step (the
    # periods of all envs, one compiled call) bounds T threads at 1 / (1 - f + f / T)
    for k, label in (("batch1", "MujocoBatch.step"), ("venv1", "make_vec env.step")):
        f = float(np.median(per["nogil"] / per[k]))
        lines.append(f"GIL-free share of a serial {label} N={args.batch}: {f:.2f} -> Amdahl bound on "
                     f"{args.threads} free cores {1 / (1 - f + f / args.threads):.2f}x its serial rate; "
                     f"serial batched env vs single env: {float(np.median(per['env'] / per['venv1'])):.2f}x"
                     if k == "venv1" else
                     f"GIL-free share of a serial {label} N={args.batch}: {f:.2f} -> Amdahl bound on "
                     f"{args.threads} free cores {1 / (1 - f + f / args.threads):.2f}x")
    c = {k: np.array(v) for k, v in cpu.items()}
    for k, label in (("batch1", "MujocoBatch.step"), ("venv1", "make_vec env.step")):
        f = float(np.median(c["nogil"] / c[k]))
        bound = 1 / (1 - f + f / args.threads)
        lines.append(f"CPU time (load-robust): GIL-free share of a serial {label} N={args.batch}: {f:.2f} -> "
                     f"Amdahl bound on {args.threads} free cores {bound:.2f}x its serial rate"
                     + (f"; serial batched env vs single env {float(np.median(c['env'] * args.batch / c['venv1'])):.2f}x "
                        f"-> bound vs the single env {bound * float(np.median(c['env'] * args.batch / c['venv1'])):.2f}x "
                        "(target >= 1.8x)" if k == "venv1" else ""))
    text = "\n".join(lines)
    print(text)
    batch.close()
    batch1.close()
    probe_pool.shutdown()
    senv.close()
    jenv.close()
    oenv.close()
    venv.close()
    if args.out:
        Path(args.out).parent.mkdir(parents=True, exist_ok=True)
        Path(args.out).write_text(text + "\n")
    if args.rounds_out:
        import json

        Path(args.rounds_out).parent.mkdir(parents=True, exist_ok=True)
        Path(args.rounds_out).write_text(json.dumps({k: v.tolist() for k, v in per.items()}, indent=1) + "\n")
    return 0


def _studies(args) -> int:
    sys.path.insert(0, str(Path(__file__).resolve().parent))
    from mujoco_stages import _variants, stage_table, variant_table

    from cmd_env.model.params import CMDParams
    from cmd_env.mujoco.batch import ENV_DEFAULT_OPTIONS

    if args.variants == "list":
        print("\n".join(_variants()))
        return 0
    params = CMDParams.paper()
    n_sub = int(round(args.dt / 0.001))
    lines = []
    if args.stages:
        lines += stage_table(params, dict(ENV_DEFAULT_OPTIONS), n_sub=n_sub) + [""]
    if args.variants:
        names = None if args.variants == "all" else [v.strip() for v in args.variants.split(",")]
        bad = sorted(set(names or ()) - set(_variants()))
        if bad:
            print(f"error: unknown variant {bad[0]!r} (--variants list names them)", file=sys.stderr)
            return 2
        lines += variant_table(params, dict(ENV_DEFAULT_OPTIONS), args.variant_periods, args.timed_periods,
                               n_sub, names, progress=lambda m: print(m, file=sys.stderr, flush=True))
    text = "\n".join(lines)
    print(text)
    if args.out:
        Path(args.out).parent.mkdir(parents=True, exist_ok=True)
        Path(args.out).write_text(text + "\n")
    if args.rounds_out:
        import json

        Path(args.rounds_out).parent.mkdir(parents=True, exist_ok=True)
        Path(args.rounds_out).write_text(json.dumps({k: v.tolist() for k, v in per.items()}, indent=1) + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
