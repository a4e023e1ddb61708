"""Shared fixtures of the hardware tests: exported bundles, a robot-side socket, sensor packets."""

import math
from pathlib import Path

import numpy as np
import pytest

from cmd_env.hardware import protocol as proto


@pytest.fixture(scope="session")
def bs_bundle_200(tmp_path_factory):
    """The paper's backstepping body-velocity controller exported at 200 Hz."""
    from agents.export import export_controller

    return export_controller("backstepping", "BodyVelocity", tmp_path_factory.mktemp("bs200"), 0.005)


@pytest.fixture(scope="session")
def bs_bundle_500(tmp_path_factory):
    from agents.export import export_controller

    return export_controller("backstepping", "BodyVelocity", tmp_path_factory.mktemp("bs500"), 0.002)


def rest_packet(seq, dt, theta=0.0, n_w=4, g=9.81):
    """The exact sensor packet of a robot at rest leaning by ``theta`` (IMU at the CoM)."""
    return proto.encode_sensor(seq, int(round(seq * dt * 1e6)), [0.0, 0.0, 0.0],
                               [0.0, g * math.sin(theta), g * math.cos(theta)], np.zeros(n_w), np.zeros(n_w))


@pytest.fixture(scope="session")
def rest():
    """:func:`rest_packet` (a fixture: test modules cannot import conftest in importlib mode)."""
    return rest_packet


class Link:
    """An adapter on a real loopback UDP socket pair, driven tick by tick."""

    def __init__(self, bundle_path, reference=(0.0, 0.3, 0.0), **cfg):
        from cmd_env.hardware.adapter import Adapter, AdapterConfig, ReferenceSchedule
        from cmd_env.hardware.runtime import load_bundle
        from cmd_env.hardware.safety import SafetyConfig
        from cmd_env.hardware.transport import UdpTransport

        self.robot = UdpTransport(("127.0.0.1", 0))
        tr = UdpTransport(("127.0.0.1", 0), remote=self.robot.address)
        b = load_bundle(bundle_path)
        safety = cfg.pop("safety", SafetyConfig(tau_max=b.params.tau_max))
        rate = cfg.pop("rate_hz", 1 / b.dt)
        self.adapter = Adapter(b, tr, AdapterConfig(rate_hz=rate, safety=safety, **cfg),
                               ReferenceSchedule.constant(reference))
        self.adapter.begin()
        self.dt = 1.0 / rate
        self.k = 0
        self.tau_max = safety.tau_max

    def tick(self, packets=()):
        for p in packets:
            self.robot.sock.sendto(p, self.adapter.transport.address)
        if packets:
            self.adapter.transport.wait(0.05)
        self.adapter.tick(self.k)
        self.k += 1
        self.robot.wait(0.05)
        cmds = [proto.decode(d) for d in self.robot.recv_all()]
        assert len(cmds) == 1, "one command per tick"
        c = cmds[0]
        assert isinstance(c, proto.CommandPacket) and c.tau.shape == (4,)
        assert np.all(np.isfinite(c.tau)) and np.all(np.abs(c.tau) <= self.tau_max)
        return c

    def warm(self, theta=0.0):
        """Valid sensor packets until the adapter runs; returns the first RUN command."""
        for _ in range(200):
            c = self.tick([rest_packet(self.k, self.dt, theta)])
            if c.mode == proto.Mode.RUN:
                return c
        raise AssertionError("the adapter never left the safe start")

    def close(self):
        self.robot.close()
        self.adapter.transport.close()


@pytest.fixture
def link(bs_bundle_200):
    links = []

    def make(bundle=None, **kw):
        ln = Link(bundle or bs_bundle_200, **kw)
        links.append(ln)
        return ln

    yield make
    for ln in links:
        ln.close()


class SimRobotProcess:
    """``cmd-bench hw sim-robot`` in a subprocess on a free loopback port (a real UDP endpoint)."""

    def __init__(self, tmp_path, *flags):
        import os
        import subprocess
        import sys

        self.summary_path = tmp_path / f"sim-{os.getpid()}-{id(self)}.json"
        cmd = [sys.executable, "-m", "cmd_env.cli", "hw", "sim-robot", "--port", "0", "--quiet",
               "--silence-exit", "0.5", "--duration", "120", "--summary", str(self.summary_path),
               "--realtime", str(RT_PRIORITY), *flags]
        self.proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                                     env=dict(os.environ, OMP_NUM_THREADS="1"))
        line = self.proc.stdout.readline()
        if "listening on" not in line:
            self.proc.kill()
            raise AssertionError(f"sim-robot did not start: {line!r} {self.proc.stderr.read()}")
        host, port = line.strip().rsplit(" ", 1)[1].rsplit(":", 1)
        self.address = (host, int(port))

    def finish(self, timeout=60):
        import json

        out, err = self.proc.communicate(timeout=timeout)
        assert self.proc.returncode == 0, err
        return json.loads(self.summary_path.read_text())

    def kill(self):
        if self.proc.poll() is None:
            self.proc.kill()
            self.proc.communicate()


@pytest.fixture
def sim_robot(tmp_path):
    procs = []

    def start(*flags):
        p = SimRobotProcess(tmp_path, *flags)
        procs.append(p)
        return p

    yield start
    for p in procs:
        p.kill()


#: SCHED_FIFO priority of the real-time loops in the end-to-end tests (where permitted; otherwise
#: they run under the normal scheduler -- the summaries' "scheduler" entry says which)
RT_PRIORITY = 10


def run_adapter(bundle_path, address, duration, schedule, runtime="numpy", keep_commands=False, hook=None, **cfg):
    """Run the real-time adapter in this process against ``address``; returns (adapter, summary)."""
    from cmd_env.hardware.adapter import Adapter, AdapterConfig, ReferenceSchedule
    from cmd_env.hardware.runtime import load_bundle
    from cmd_env.hardware.safety import SafetyConfig
    from cmd_env.hardware.transport import UdpTransport

    b = load_bundle(bundle_path, runtime)
    safety = cfg.pop("safety", SafetyConfig(tau_max=b.params.tau_max))
    tr = UdpTransport(("127.0.0.1", 0), remote=address)
    cfg.setdefault("realtime", RT_PRIORITY)
    rate = cfg.pop("rate_hz", round(1 / b.dt))
    ad = Adapter(b, tr, AdapterConfig(rate_hz=rate, duration=duration, safety=safety, **cfg),
                 ReferenceSchedule(schedule))
    ad.keep_commands = keep_commands
    try:
        summary = ad.run(progress=hook)
    finally:
        tr.close()
    return ad, summary


def log_array(adapter):
    """The adapter's log as (metadata dict, header list, rows array), parsed from its CSV text."""
    import io

    text = adapter.log_text()
    meta, body = {}, []
    for line in text.splitlines():
        if line.startswith("# "):
            k, _, v = line[2:].partition(": ")
            meta[k] = v
        else:
            body.append(line)
    header = body[0].split(",")
    rows = np.loadtxt(io.StringIO("\n".join(body[1:])), delimiter=",", ndmin=2)
    return meta, header, rows


def segment_mean(rows, t0, t1, cols):
    m = (rows[:, 0] > t0) & (rows[:, 0] <= t1)
    assert m.sum() > 0
    return rows[m][:, cols].mean(axis=0)


@pytest.fixture(scope="session")
def hw():
    """The helpers of this conftest (test modules cannot import it in importlib mode)."""
    import types

    return types.SimpleNamespace(run_adapter=run_adapter, log_array=log_array, segment_mean=segment_mean,
                                 rest_packet=rest_packet)


@pytest.fixture(scope="session")
def bc_bundles(tmp_path_factory):
    """A 64x64 MLP **behaviour-cloned from the LQR baseline** (not RL-trained; agents.export.
    distill_controller), exported as a PPO policy at 200 Hz and at 500 Hz."""
    import torch

    from agents.export import distill_controller, export_sb3

    torch.set_num_threads(1)
    model, rms = distill_controller(dt=0.005, n_samples=40000, steps=2500)
    assert rms < 5e-3
    out = {}
    for hz, dt in ((200, 0.005), (500, 0.002)):
        out[hz] = export_sb3(model, "cmd_env/BodyVelocity-v0", tmp_path_factory.mktemp(f"bc{hz}"),
                             env_kwargs={"dt": dt, "params": "paper"})
    return out


#: the RL policy checked in for the hardware path (results/agents/hw-ppo-Balance-seed0/README.md)
RL_BUNDLE = Path(__file__).resolve().parents[2] / "results" / "agents" / "hw-ppo-Balance-seed0"


@pytest.fixture(scope="session")
def rl_bundle():
    """The checked-in PPO Balance bundle (trained with ``cmd-bench train --algo ppo``, 10 ms)."""
    if not (RL_BUNDLE / "metadata.json").is_file():
        pytest.fail(f"{RL_BUNDLE} is missing (see its README.md for how it is made)")
    return RL_BUNDLE
