"""Hardware-path benchmark: exported-policy inference and the adapter's loop period jitter.

    python benchmarks/bench_hardware.py                 # inference + 10 s jitter run
    python benchmarks/bench_hardware.py --seconds 60    # the 60 s jitter run of the issue
    python benchmarks/bench_hardware.py --skip-loop     # inference only

1. **Inference** of a 64x64 tanh MLP actor (an untrained SB3 PPO ``MlpPolicy`` on
   ``cmd_env/BodyVelocity-v0``: 11 observations -> 4 actions), one observation per call:
   baseline ``SB3 predict`` (torch), then the bundle's numpy runtime -- its float64 path (batches;
   what a single observation ran before) and its float32 single-observation pass, without and
   with VecNormalize statistics folded in -- and onnxruntime (1 thread).
   The rows are interleaved in rounds; median and p99 per call [us]; ratio = baseline median /
   row median. Target: <= 20 us median.
2. **Loop period jitter** at 500 Hz: the adapter running the exported backstepping controller
   (dt = 2 ms) against ``cmd-bench hw sim-robot`` (analytic, 500 Hz, a subprocess) over loopback
   UDP, for ``--seconds`` of RUN; baseline row: a bare fixed-rate loop (same sleep + spin, no
   work) in this process for the same time. Lateness of each tick start after its deadline
   (p50/p99/max [ms]) and missed deadlines (a command sent after the next tick's deadline).
   Target: p99 <= 0.5 ms, 0 missed. Both loops run under SCHED_FIFO (``--realtime``, default
   priority 10) where permitted, the adapter (and the bare loop) pinned to the last CPU and the
   robot to the first (``--no-pin``: not pinned); the table says which scheduler ran. The
   adapter's loop runs with the garbage collector off (:mod:`cmd_env.hardware.adapter`); the
   bare loop is the plain timer.

Timings depend on the machine and its load: nothing here is written to a tracked file
(``--json FILE`` saves the numbers where you choose).
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

os.environ.setdefault("OMP_NUM_THREADS", "1")
ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))


def _stats(t):
    t = np.asarray(t) * 1e6
    return float(np.median(t)), float(np.percentile(t, 99))


def bench_inference(n_calls: int, rounds: int):
    import gymnasium as gym
    import torch
    from stable_baselines3 import PPO

    import cmd_env.envs  # noqa: F401 - registers the env IDs
    from agents.export import export_sb3
    from cmd_env.hardware.runtime import load_bundle

    torch.set_num_threads(1)
    env = gym.make("cmd_env/BodyVelocity-v0")
    model = PPO("MlpPolicy", env, policy_kwargs=dict(net_arch=[64, 64]), seed=0, device="cpu")
    tmp = tempfile.mkdtemp(prefix="bench_hw_")
    path = export_sb3(model, "cmd_env/BodyVelocity-v0", Path(tmp) / "mlp")
    from stable_baselines3.common.vec_env import DummyVecEnv, VecNormalize

    vn = VecNormalize(DummyVecEnv([lambda: gym.make("cmd_env/BodyVelocity-v0")]))
    rng = np.random.default_rng(1)
    vn.obs_rms.mean = rng.normal(0, 0.3, 11)
    vn.obs_rms.var = rng.uniform(0.01, 2.0, 11)
    path_n = export_sb3(model, "cmd_env/BodyVelocity-v0", Path(tmp) / "mlp_norm", vecnormalize=vn)
    b = load_bundle(path, "numpy")

    def f64(o):  # the float64 path (what the runtime ran for one observation before the float32 pass)
        return b.forward(o).astype(np.float32)

    rows = {"SB3 predict (baseline)": lambda o: model.predict(o, deterministic=True),
            "numpy runtime, float64 path": f64,
            "numpy runtime": b.predict,
            "numpy runtime + VecNormalize": load_bundle(path_n, "numpy").predict,
            "onnxruntime": load_bundle(path, "onnx").predict}
    rng = np.random.default_rng(0)
    obs = (rng.normal(0, 0.2, (n_calls, 11))).astype(np.float32)
    times = {k: [] for k in rows}
    for f in rows.values():  # warm-up
        for o in obs[:200]:
            f(o)
    for _ in range(rounds):
        for name, f in rows.items():
            ts = times[name]
            for o in obs:
                t0 = time.perf_counter()
                f(o)
                ts.append(time.perf_counter() - t0)
    return {k: _stats(v) for k, v in times.items()}


def bare_loop(rate_hz: float, seconds: float, spin: float, prio, cpu=None):
    from cmd_env.hardware.rt import pinned, realtime, wait_until

    dt = 1.0 / rate_hz
    n = int(seconds * rate_hz)
    late = np.empty(n)
    missed = 0
    with pinned(cpu) as where, realtime(prio) as status:
        status = status if cpu is None else f"{status}, {where}"
        start = time.perf_counter()
        for k in range(n):
            deadline = start + k * dt
            t = wait_until(deadline, spin)
            late[k] = t - deadline
            if time.perf_counter() > deadline + dt:
                missed += 1
    return late, missed, status


def adapter_loop(seconds: float, prio, cpus=(None, None)):
    from agents.export import export_controller
    from cmd_env.hardware.adapter import Adapter, AdapterConfig, ReferenceSchedule
    from cmd_env.hardware.runtime import load_bundle
    from cmd_env.hardware.transport import UdpTransport

    tmp = Path(tempfile.mkdtemp(prefix="bench_hw_"))
    path = export_controller("backstepping", "BodyVelocity", tmp / "bs500", 0.002)
    cmd = [sys.executable, "-m", "cmd_env.cli", "hw", "sim-robot", "--port", "0", "--rate", "500", "--quiet",
           "--silence-exit", "0.5", "--duration", str(seconds + 60), "--summary", str(tmp / "sim.json")]
    if prio is not None:
        cmd += ["--realtime", str(prio)]
    if cpus[1] is not None:
        cmd += ["--cpu", str(cpus[1])]
    sim = subprocess.Popen(cmd, cwd=ROOT, stdout=subprocess.PIPE, text=True)
    try:
        line = sim.stdout.readline()
        host, port = line.strip().rsplit(" ", 1)[1].rsplit(":", 1)
        b = load_bundle(path)
        tr = UdpTransport(("127.0.0.1", 0), remote=(host, int(port)))
        ad = Adapter(b, tr, AdapterConfig(rate_hz=500, duration=seconds, realtime=prio, cpu=cpus[0]),
                     ReferenceSchedule([(0.0, (0.0, 0.0, 0.0)), (1.0, (0.0, 0.3, 0.0)), (5.0, (0.2, 0.3, 0.5)),
                                        (9.0, (0.0, 0.0, 0.0))]))

        def prog(t, a):
            if int(t) % 10 == 0:
                print(f"  adapter t = {t:5.1f} s", flush=True)

        s = ad.run(prog)
        tr.close()
        sim.communicate(timeout=60)
        simsum = json.loads((tmp / "sim.json").read_text())
    finally:
        if sim.poll() is None:
            sim.kill()
    run = ad.run_k or 0
    late = np.asarray(ad.lateness[run:])
    return late, s, simsum


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--calls", type=int, default=2000)
    ap.add_argument("--rounds", type=int, default=5)
    ap.add_argument("--seconds", type=float, default=10.0, help="RUN time of the 500 Hz jitter run [s]")
    ap.add_argument("--realtime", type=int, default=10, help="SCHED_FIFO priority (-1: normal scheduler)")
    ap.add_argument("--no-pin", action="store_true",
                    help="do not pin the adapter (last CPU) and the robot (CPU 0) to different CPUs")
    ap.add_argument("--skip-loop", action="store_true")
    ap.add_argument("--json")
    a = ap.parse_args(argv)
    prio = None if a.realtime < 0 else a.realtime
    out = {"load_start": os.getloadavg()}
    print(f"machine: {os.cpu_count()} CPUs, load average at start {os.getloadavg()[0]:.1f}", flush=True)
    ncpu = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else 1
    cpus = (None, None) if a.no_pin or ncpu < 2 else (max(os.sched_getaffinity(0)), min(os.sched_getaffinity(0)))
    print(f"1. inference, one observation per call, {a.calls} calls x {a.rounds} rounds, 64x64 tanh MLP", flush=True)
    inf = bench_inference(a.calls, a.rounds)
    base = inf["SB3 predict (baseline)"][0]
    print(f"{'row':30} {'median us':>10} {'p99 us':>10} {'speed-up':>9}")
    for k, (med, p99) in inf.items():
        print(f"{k:30} {med:10.2f} {p99:10.2f} {base / med:8.1f}x")
    out["inference"] = inf
    if not a.skip_loop:
        print(f"\n2. loop period jitter at 500 Hz over {a.seconds:g} s (lateness of the tick start)", flush=True)
        late_b, missed_b, status_b = bare_loop(500.0, a.seconds, 0.0002, prio, cpus[0])
        late_a, s, simsum = adapter_loop(a.seconds, prio, cpus)
        timing = s["timing"]
        print(f"{'row':34} {'p50 ms':>8} {'p99 ms':>8} {'max ms':>8} {'missed':>7}  scheduler")
        for name, late, missed, status in (("bare timer loop (baseline)", late_b, missed_b, status_b),
                                           ("adapter + backstepping vs sim", late_a, timing["missed_deadlines"],
                                            s.get("scheduler"))):
            ms = late * 1e3
            print(f"{name:34} {np.percentile(ms, 50):8.3f} {np.percentile(ms, 99):8.3f} {ms.max():8.3f} "
                  f"{missed:7d}  {status}")
        print(f"adapter compute per tick: p50 {timing['compute_us_p50']:.0f} us, p99 {timing['compute_us_p99']:.0f} us; "
              f"sensor packets {s['sensor_packets']}, missed ticks {s['missed_ticks']}, watchdog zeroings "
              f"{s['safety']['watchdog']}; robot overruns {simsum['overruns']}, fell while running "
              f"{simsum['fell_while_running']}, max |theta_p| {simsum['max_abs_theta_p_running']:.3f} rad")
        out["loop"] = dict(bare=dict(p50_ms=float(np.percentile(late_b, 50) * 1e3),
                                     p99_ms=float(np.percentile(late_b, 99) * 1e3), max_ms=float(late_b.max() * 1e3),
                                     missed=missed_b),
                           adapter=dict(p50_ms=float(np.percentile(late_a, 50) * 1e3),
                                        p99_ms=float(np.percentile(late_a, 99) * 1e3),
                                        max_ms=float(late_a.max() * 1e3), missed=timing["missed_deadlines"]),
                           summary=s, robot=simsum)
    print(f"\nmachine: {os.cpu_count()} CPUs, load average {os.getloadavg()[0]:.1f} (timings vary with load)")
    if a.json:
        Path(a.json).write_text(json.dumps(out, indent=2, default=float) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
