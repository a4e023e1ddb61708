"""The wire protocol between the adapter (controller side) and the robot (or its simulation).

Version 1, little-endian, one packet per datagram (UDP) or per SLIP frame (serial). Every packet
is ``header | payload | crc32``::

    header  <2sBBIq   magic b"CB", version (1), type, sequence number (uint32, wraps),
                      timestamp (int64, microseconds of the sender's monotonic clock)
    crc32   <I        zlib.crc32 of header + payload

Packet types and payloads (float64 throughout, SI units):

* ``SENSOR`` (1), robot -> adapter: ``<B n_w`` then ``gyro[3]`` [rad/s] and ``accel[3]``
  [m/s^2] of the IMU in the pendulum frame (x along the axle; accel is the specific force, +g
  up at rest), ``enc_angle[n_w]`` [rad] and ``enc_rate[n_w]`` [rad/s]: the wheel angles and
  rates *relative to the body* (``theta_i - theta_p``, what a motor encoder measures; the
  convention of :class:`cmd_env.mujoco.sensors.CMDSensors`).
* ``COMMAND`` (2), adapter -> robot: ``<BBI mode n_w ack`` then ``tau[n_w]`` [N m]; ``mode``
  one of :class:`Mode` (RUN applies ``tau``; IDLE and ESTOP apply zero torque, ESTOP latches
  on the robot until it is restarted); ``ack`` the sequence number of the newest sensor packet
  the command was computed from (for latency measurements).
* ``TRUTH`` (3), simulated robot -> adapter, optional: ``<B backend`` then ``p[4]``, ``v[4]``
  (the true state, for logging and scoring only; a real robot does not send it) and ``t`` [s]
  (simulation time).

:func:`decode` raises :class:`ProtocolError` (a ``ValueError``) naming what is wrong: short
packet, bad magic, unsupported version, unknown type, CRC mismatch, wrong length for the
declared ``n_w``, non-finite values are *not* rejected here (the safety layer handles them).
"""

from __future__ import annotations

import enum
import math
import struct
import zlib
from dataclasses import dataclass

import numpy as np

from cmd_env.errors import CMDError

MAGIC = b"CB"
VERSION = 1
HEADER = struct.Struct("<2sBBIq")
CRC = struct.Struct("<I")
MAX_WHEELS = 16
_SENSOR_HEAD = struct.Struct("<B")
_COMMAND_HEAD = struct.Struct("<BBI")
_TRUTH_HEAD = struct.Struct("<B")
SEQ_MOD = 1 << 32

BACKENDS = ("analytic", "mujoco", "hardware")


class ProtocolError(CMDError, ValueError):
    """A packet that cannot be decoded (the message says why)."""


class PacketType(enum.IntEnum):
    SENSOR = 1
    COMMAND = 2
    TRUTH = 3


class Mode(enum.IntEnum):
    """Command modes: RUN applies the torques; IDLE and ESTOP apply zero (ESTOP latches)."""

    IDLE = 0
    RUN = 1
    ESTOP = 2


@dataclass(frozen=True)
class SensorPacket:
    seq: int
    stamp_us: int
    gyro: np.ndarray
    accel: np.ndarray
    enc_angle: np.ndarray
    enc_rate: np.ndarray

    @property
    def n_w(self) -> int:
        return int(self.enc_angle.shape[0])


@dataclass(frozen=True)
class CommandPacket:
    seq: int
    stamp_us: int
    mode: Mode
    tau: np.ndarray
    ack: int = 0


@dataclass(frozen=True)
class TruthPacket:
    seq: int
    stamp_us: int
    backend: str
    p: np.ndarray
    v: np.ndarray
    t: float


def _pack(ptype: PacketType, seq: int, stamp_us: int, payload: bytes) -> bytes:
    head = HEADER.pack(MAGIC, VERSION, int(ptype), int(seq) % SEQ_MOD, int(stamp_us))
    body = head + payload
    return body + CRC.pack(zlib.crc32(body))


def _floats(values, n: int, name: str) -> bytes:
    a = np.asarray(values, dtype="<f8").reshape(-1)
    if a.shape != (n,):
        raise ProtocolError(f"{name} must have {n} entries; got {a.shape[0]}")
    return a.tobytes()


def _check_nw(n_w) -> int:
    if not (isinstance(n_w, (int, np.integer)) and 1 <= n_w <= MAX_WHEELS):
        raise ProtocolError(f"n_w must be an integer in [1, {MAX_WHEELS}]; got {n_w!r}")
    return int(n_w)


def encode_sensor(seq, stamp_us, gyro, accel, enc_angle, enc_rate) -> bytes:
    n_w = _check_nw(len(enc_angle))
    payload = (_SENSOR_HEAD.pack(n_w) + _floats(gyro, 3, "gyro") + _floats(accel, 3, "accel")
               + _floats(enc_angle, n_w, "enc_angle") + _floats(enc_rate, n_w, "enc_rate"))
    return _pack(PacketType.SENSOR, seq, stamp_us, payload)


def encode_command(seq, stamp_us, mode, tau, ack: int = 0) -> bytes:
    n_w = _check_nw(len(tau))
    try:
        m = Mode(int(mode))
    except ValueError:
        raise ProtocolError(f"mode must be one of {[x.name for x in Mode]}; got {mode!r}") from None
    payload = _COMMAND_HEAD.pack(int(m), n_w, int(ack) % SEQ_MOD) + _floats(tau, n_w, "tau")
    return _pack(PacketType.COMMAND, seq, stamp_us, payload)


def encode_truth(seq, stamp_us, backend: str, p, v, t: float) -> bytes:
    if backend not in BACKENDS:
        raise ProtocolError(f"backend must be one of {BACKENDS}; got {backend!r}")
    payload = _TRUTH_HEAD.pack(BACKENDS.index(backend)) + _floats(p, 4, "p") + _floats(v, 4, "v") \
        + _floats([t], 1, "t")
    return _pack(PacketType.TRUTH, seq, stamp_us, payload)


def _doubles(buf, off, n):
    return struct.unpack_from(f"<{n}d", buf, off)


def decode(data: bytes):
    """A :class:`SensorPacket`, :class:`CommandPacket` or :class:`TruthPacket` from ``data``;
    :class:`ProtocolError` for anything malformed."""
    if not isinstance(data, (bytes, bytearray, memoryview)):
        raise ProtocolError(f"a packet is bytes; got {type(data).__name__}")
    data = bytes(data)
    n = len(data)
    if n < HEADER.size + CRC.size:
        raise ProtocolError(f"packet too short: {n} bytes < {HEADER.size + CRC.size} (header + CRC)")
    magic, version, ptype, seq, stamp = HEADER.unpack_from(data, 0)
    if magic != MAGIC:
        raise ProtocolError(f"bad magic {magic!r} (expected {MAGIC!r})")
    if version != VERSION:
        raise ProtocolError(f"unsupported protocol version {version} (this side speaks {VERSION})")
    (crc,) = CRC.unpack_from(data, n - CRC.size)
    if zlib.crc32(data[: n - CRC.size]) != crc:
        raise ProtocolError("CRC mismatch (corrupted packet)")
    body = data[HEADER.size : n - CRC.size]
    try:
        ptype = PacketType(ptype)
    except ValueError:
        raise ProtocolError(f"unknown packet type {ptype}") from None
    if ptype is PacketType.SENSOR:
        if len(body) < 1:
            raise ProtocolError("sensor packet without payload")
        n_w = body[0]
        want = 1 + 8 * (6 + 2 * n_w)
        if not 1 <= n_w <= MAX_WHEELS or len(body) != want:
            raise ProtocolError(f"sensor payload of {len(body)} bytes does not match n_w = {n_w} "
                                f"(expected {want} bytes, 1 <= n_w <= {MAX_WHEELS})")
        x = np.array(_doubles(body, 1, 6 + 2 * n_w))
        return SensorPacket(seq, stamp, x[0:3], x[3:6], x[6 : 6 + n_w], x[6 + n_w :])
    if ptype is PacketType.COMMAND:
        if len(body) < _COMMAND_HEAD.size:
            raise ProtocolError("command packet too short")
        mode, n_w, ack = _COMMAND_HEAD.unpack_from(body, 0)
        want = _COMMAND_HEAD.size + 8 * n_w
        if not 1 <= n_w <= MAX_WHEELS or len(body) != want:
            raise ProtocolError(f"command payload of {len(body)} bytes does not match n_w = {n_w}")
        try:
            mode = Mode(mode)
        except ValueError:
            raise ProtocolError(f"unknown command mode {mode}") from None
        tau = np.array(_doubles(body, _COMMAND_HEAD.size, n_w))
        return CommandPacket(seq, stamp, mode, tau, ack)
    want = _TRUTH_HEAD.size + 8 * 9
    if len(body) != want:
        raise ProtocolError(f"truth payload of {len(body)} bytes (expected {want})")
    b = body[0]
    if b >= len(BACKENDS):
        raise ProtocolError(f"unknown backend code {b}")
    x = np.array(_doubles(body, 1, 9))
    return TruthPacket(seq, stamp, BACKENDS[b], x[0:4], x[4:8], float(x[8]))


def seq_newer(a: int, b: int) -> bool:
    """Whether sequence number ``a`` is newer than ``b`` (uint32 serial-number arithmetic)."""
    d = (int(a) - int(b)) % SEQ_MOD
    return 0 < d < SEQ_MOD // 2


# ----------------------------------------------------------------------------- SLIP (serial)
END, ESC, ESC_END, ESC_ESC = 0xC0, 0xDB, 0xDC, 0xDD


def slip_encode(packet: bytes) -> bytes:
    """RFC 1055 SLIP framing of one packet (for byte streams: serial lines)."""
    out = bytearray([END])
    for b in packet:
        if b == END:
            out += bytes([ESC, ESC_END])
        elif b == ESC:
            out += bytes([ESC, ESC_ESC])
        else:
            out.append(b)
    out.append(END)
    return bytes(out)


class SlipDecoder:
    """Incremental SLIP decoder: ``feed(bytes) -> list of frames`` (a bad escape drops the frame)."""

    def __init__(self, max_frame: int = 4096):
        self._buf = bytearray()
        self._esc = False
        self._bad = False
        self.max_frame = max_frame

    def feed(self, data: bytes) -> list[bytes]:
        frames = []
        for b in data:
            if b == END:
                if self._buf and not self._bad:
                    frames.append(bytes(self._buf))
                self._buf.clear()
                self._esc = self._bad = False
            elif self._esc:
                self._esc = False
                if b == ESC_END:
                    self._buf.append(END)
                elif b == ESC_ESC:
                    self._buf.append(ESC)
                else:
                    self._bad = True
            elif b == ESC:
                self._esc = True
            else:
                self._buf.append(b)
            if len(self._buf) > self.max_frame:
                self._buf.clear()
                self._bad = True
        return frames


def finite(*arrays) -> bool:
    """Whether every entry of the arrays is finite."""
    return all(bool(np.isfinite(a).all()) for a in arrays)
