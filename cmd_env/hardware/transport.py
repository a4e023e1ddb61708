"""Transports for the wire protocol: UDP datagrams (loopback or a LAN) and, optionally, a serial
line (pyserial) with SLIP framing.

Both are non-blocking: ``send(bytes)`` and ``recv_all() -> list[bytes]`` (every packet that has
arrived since the last call, oldest first). A transport never raises on a lost or malformed
packet; decoding is the caller's (:func:`cmd_env.hardware.protocol.decode`).
"""

from __future__ import annotations

import select
import socket
import time

from cmd_env.errors import MissingDependencyError, ParameterError
from cmd_env.hardware.protocol import SlipDecoder, slip_encode

MAX_DATAGRAM = 2048


def parse_address(text: str, name: str = "address") -> tuple[str, int]:
    """``"host:port"`` -> ``(host, port)``; ParameterError naming ``name`` otherwise."""
    if isinstance(text, tuple):
        host, port = text
    else:
        host, sep, port = str(text).rpartition(":")
        if not sep:
            raise ParameterError(name, text, "HOST:PORT, e.g. 127.0.0.1:9870")
    try:
        port = int(port)
    except ValueError:
        raise ParameterError(name, text, "HOST:PORT with an integer port") from None
    if not 0 <= port <= 65535:
        raise ParameterError(name, text, "a port in [0, 65535]")
    return str(host or "127.0.0.1"), port


class UdpTransport:
    """A UDP socket bound to ``local`` that sends to ``remote``.

    ``remote=None``: send to whoever sent the first datagram; ``follow_sender=True``: always
    to the sender of the latest one (the robot side answers the adapter). ``local`` port 0 picks a free port (:attr:`address` tells which).
    """

    def __init__(self, local=("127.0.0.1", 0), remote=None, follow_sender: bool = False):
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 1 << 20)
        self.sock.bind(parse_address(local, "local address"))
        self.sock.setblocking(False)
        self.remote = None if remote is None else parse_address(remote, "remote address")
        self.follow = bool(follow_sender)
        self.sent = self.received = 0

    @property
    def address(self) -> tuple[str, int]:
        return self.sock.getsockname()

    def send(self, data: bytes) -> bool:
        if self.remote is None:
            return False
        try:
            self.sock.sendto(data, self.remote)
        except OSError:  # e.g. ECONNREFUSED from an earlier ICMP: the peer is not up yet
            return False
        self.sent += 1
        return True

    def recv_all(self) -> list[bytes]:
        out = []
        while True:
            try:
                data, addr = self.sock.recvfrom(MAX_DATAGRAM)
            except (BlockingIOError, InterruptedError):
                break
            except OSError:  # ICMP port unreachable reported on a later recv
                continue
            out.append(data)
            self.received += 1
            if self.remote is None or self.follow:
                self.remote = addr
        return out

    def wait(self, timeout: float) -> None:
        """Block until a datagram is readable or ``timeout`` [s] has passed."""
        if timeout > 0:
            select.select([self.sock], [], [], timeout)

    def close(self) -> None:
        self.sock.close()


class SerialTransport:
    """A serial line (pyserial ``serial_for_url``: a device path, or ``loop://`` for a
    loopback test) carrying SLIP-framed packets."""

    def __init__(self, url: str, baudrate: int = 921600):
        try:
            import serial
        except ImportError:
            raise MissingDependencyError("pyserial", extra="serial", purpose="the serial transport") from None
        self.port = serial.serial_for_url(url, baudrate=baudrate, timeout=0)
        self._dec = SlipDecoder()
        self.sent = self.received = 0

    def send(self, data: bytes) -> bool:
        self.port.write(slip_encode(data))
        self.sent += 1
        return True

    def recv_all(self) -> list[bytes]:
        n = self.port.in_waiting
        if not n:
            return []
        frames = self._dec.feed(self.port.read(n))
        self.received += len(frames)
        return frames

    def wait(self, timeout: float) -> None:
        if timeout > 0:
            time.sleep(min(timeout, 0.0005))

    def close(self) -> None:
        self.port.close()
