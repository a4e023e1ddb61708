"""Shared fixtures of the hardware tests: exported bundles, a robot-side socket, sensor packets."""

import math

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
        self.adapter = Adapter(b, tr, AdapterConfig(rate_hz=1 / b.dt, safety=safety, **cfg),
                               ReferenceSchedule.constant(reference))
        self.adapter.begin()
        self.dt = b.dt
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

    def make(**kw):
        ln = Link(bs_bundle_200, **kw)
        links.append(ln)
        return ln

    yield make
    for ln in links:
        ln.close()
