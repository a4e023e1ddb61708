"""``cmd-bench hw``: the simulated robot endpoint and the adapter.

    cmd-bench hw sim-robot --backend analytic --port 9870 [--rate 500] [--loss 0.1 --jitter 0.005]
    cmd-bench hw run --bundle runs/bundles/bs --robot 127.0.0.1:9870 --rate 200 --duration 10 --log runs/hw/run.csv

Settings come from a YAML file (``--config``, default ``configs/hardware/default.yaml``:
sections ``adapter``, ``safety``, ``estimator``, ``reference``, ``sim_robot``), then the
command-line flags. Both print a progress line per second and a JSON summary at the end
(``--summary FILE`` also writes it).
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import signal
import sys
from pathlib import Path

from cmd_env.errors import ParameterError



def _loop_args(ap) -> None:
    """The flags every fixed-rate loop (sim-robot, adapter) takes."""
    ap.add_argument("--summary")
    ap.add_argument("--realtime", type=int, metavar="PRIO", help="SCHED_FIFO priority (1-99) where permitted")
    ap.add_argument("--cpu", type=int, help="pin the loop to this CPU where permitted")
    ap.add_argument("--quiet", action="store_true")

def _default_config() -> Path:
    from cmd_env import configs_dir

    return Path(configs_dir()) / "hardware" / "default.yaml"


def load_config(path=None) -> dict:
    """The YAML settings as a dict of sections (unknown sections raise ParameterError)."""
    import yaml

    p = Path(path) if path else _default_config()
    if not p.is_file():
        if path:
            raise ParameterError("--config", str(path), "an existing YAML file")
        return {}
    doc = yaml.safe_load(p.read_text(encoding="utf-8")) or {}
    allowed = {"adapter", "safety", "estimator", "reference", "sim_robot"}
    for k in doc:
        if k not in allowed:
            raise ParameterError(f"{p.name}: {k}", doc[k], f"a section among {sorted(allowed)}")
    return doc


def build(cls, data: dict | None, section: str, **over):
    names = {f.name for f in dataclasses.fields(cls)}
    d = dict(data or {})
    d.update({k: v for k, v in over.items() if v is not None})
    for k in d:
        if k not in names:
            import difflib

            m = difflib.get_close_matches(k, names, n=1)
            raise ParameterError(f"{section}.{k}", d[k], f"a key of {section} ({', '.join(sorted(names))})",
                                 f"did you mean {m[0]!r}?" if m else "")
    for k, v in list(d.items()):
        if isinstance(v, list):
            d[k] = tuple(v)
    return cls(**d)


def _print_summary(summary, path):
    text = json.dumps(summary, indent=2, default=float)
    print(text)
    if path:
        from cmd_env.provenance import write_atomic

        write_atomic(path, text + "\n")


def sim_robot(argv) -> int:
    from cmd_env.hardware.simrobot import SimRobot, SimRobotConfig
    from cmd_env.hardware.transport import UdpTransport

    ap = argparse.ArgumentParser(prog="cmd-bench hw sim-robot", description="the simulated robot on a UDP port")
    ap.add_argument("--config")
    ap.add_argument("--backend", choices=["analytic", "mujoco"])
    ap.add_argument("--host", default="127.0.0.1")
    ap.add_argument("--port", type=int, default=9870)
    ap.add_argument("--rate", type=float, dest="rate_hz")
    ap.add_argument("--latency", type=float)
    ap.add_argument("--jitter", type=float)
    ap.add_argument("--loss", type=float)
    ap.add_argument("--gyro-noise", type=float)
    ap.add_argument("--accel-noise", type=float)
    ap.add_argument("--encoder-rate-noise", type=float)
    ap.add_argument("--gyro-bias", type=float, nargs=3)
    ap.add_argument("--accel-bias", type=float, nargs=3)
    ap.add_argument("--preset", choices=["paper", "prototype"])
    ap.add_argument("--bundle", help="take the robot's params from this bundle (else --preset)")
    ap.add_argument("--seed", type=int)
    ap.add_argument("--duration", type=float, default=120.0, help="exit after this many seconds")
    ap.add_argument("--silence-exit", type=float, default=1.0,
                    help="exit this many seconds after the last command (once commands came)")
    _loop_args(ap)
    a = ap.parse_args(argv)
    doc = load_config(a.config)
    over = {k: getattr(a, k) for k in ("backend", "rate_hz", "latency", "jitter", "loss", "gyro_noise", "accel_noise",
                                       "encoder_rate_noise", "gyro_bias", "accel_bias", "preset", "seed")}
    cfg = build(SimRobotConfig, doc.get("sim_robot"), "sim_robot", **over)
    params = None
    if a.bundle:
        from cmd_env.hardware.runtime import params_from_metadata, read_metadata

        params = params_from_metadata(read_metadata(a.bundle))
    robot = SimRobot(cfg, params)
    tr = UdpTransport((a.host, a.port), follow_sender=True)
    print(f"sim-robot ({cfg.backend}, {cfg.rate_hz:g} Hz) listening on {tr.address[0]}:{tr.address[1]}", flush=True)

    def prog(t, st):
        if not a.quiet:
            print(f"sim-robot t={t:6.1f}s sent={st['sensor_sent']} cmds={st['commands_received']} "
                  f"max|theta_p|={st['max_abs_theta_p']:.3f} fallen={st['fallen']}", flush=True)

    try:
        summary = robot.run(tr, a.duration, a.silence_exit, prog, realtime=a.realtime, cpu=a.cpu)
    finally:
        tr.close()
    _print_summary(summary, a.summary)
    return 0


def run(argv) -> int:
    from cmd_env.hardware.adapter import Adapter, AdapterConfig, ReferenceSchedule
    from cmd_env.hardware.estimator import EstimatorConfig
    from cmd_env.hardware.runtime import load_bundle
    from cmd_env.hardware.safety import SafetyConfig
    from cmd_env.hardware.transport import SerialTransport, UdpTransport

    ap = argparse.ArgumentParser(prog="cmd-bench hw run", description="run a bundle against a robot")
    ap.add_argument("--bundle", required=True)
    ap.add_argument("--runtime", default="numpy", choices=["numpy", "onnx"])
    ap.add_argument("--config")
    ap.add_argument("--robot", default="127.0.0.1:9870", help="HOST:PORT of the robot (UDP)")
    ap.add_argument("--serial", help="a serial device or pyserial URL instead of UDP")
    ap.add_argument("--rate", type=float, dest="rate_hz")
    ap.add_argument("--duration", type=float)
    ap.add_argument("--reference", type=float, nargs=3, help="a constant reference (else the config's schedule)")
    ap.add_argument("--estop-at", type=float)
    ap.add_argument("--log", help="write the run log (CSV, cmd-bench-log/1) here")
    _loop_args(ap)
    a = ap.parse_args(argv)
    doc = load_config(a.config)
    bundle = load_bundle(a.bundle, a.runtime)
    ad = dict(doc.get("adapter") or {})
    if "rate_hz" not in ad and a.rate_hz is None:
        ad["rate_hz"] = 1.0 / bundle.dt
    cfg = build(AdapterConfig, ad, "adapter", rate_hz=a.rate_hz, duration=a.duration, estop_at=a.estop_at,
                realtime=a.realtime, cpu=a.cpu,
                safety=build(SafetyConfig, dict({"tau_max": bundle.params.tau_max}, **(doc.get("safety") or {})), "safety"),
                estimator=build(EstimatorConfig, doc.get("estimator"), "estimator"))
    if a.reference is not None:
        sched = ReferenceSchedule.constant(a.reference)
    else:
        refs = doc.get("reference") or {}
        if not isinstance(refs, dict) or bundle.task not in refs:
            sched = ReferenceSchedule.constant((0.0, 0.0, 0.0))
        else:
            sched = ReferenceSchedule(refs[bundle.task])
    if a.serial:
        tr = SerialTransport(a.serial)
    else:
        from cmd_env.hardware.transport import parse_address

        host, _ = parse_address(a.robot, "--robot")
        tr = UdpTransport(("127.0.0.1" if host.startswith("127.") or host == "localhost" else "0.0.0.0", 0), a.robot)
    adapter = Adapter(bundle, tr, cfg, sched, entry_name=f"bundle:{Path(a.bundle).name}")
    signal.signal(signal.SIGUSR1, lambda *_: adapter.estop())

    def prog(t, ad_):
        if not a.quiet:
            e = ad_.estimator
            print(f"hw run t={t:6.1f}s valid={e.valid} theta_p={e.p[3]:+.3f} v=({e.v[0]:+.2f},{e.v[1]:+.2f},"
                  f"{e.v[2]:+.2f}) latched={ad_.safety.latched} bad={ad_.stats['bad_packets']}", flush=True)

    try:
        summary = adapter.run(prog)
    except KeyboardInterrupt:
        summary = adapter.summary()
        summary["interrupted"] = True
    finally:
        if a.log:
            adapter.write_log(a.log)
        tr.close()
    _print_summary(summary, a.summary)
    return 0 if not summary.get("gave_up") else 1


def main(argv=None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    cmds = {"sim-robot": sim_robot, "run": run}
    if not argv or argv[0] in ("-h", "--help") or argv[0] not in cmds:
        if argv and argv[0] not in ("-h", "--help"):
            print(f"cmd-bench hw: unknown subcommand {argv[0]!r}; one of {sorted(cmds)}", file=sys.stderr)
            return 2
        print(__doc__)
        return 0 if argv else 2
    return cmds[argv[0]](argv[1:])
