"""Wire protocol: round trips, corruption detection, framing, transports (real sockets)."""

import struct
import zlib

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from cmd_env.hardware import protocol as proto
from cmd_env.hardware.protocol import Mode, ProtocolError
from cmd_env.hardware.transport import SerialTransport, UdpTransport

GYRO, ACC = [0.1, -0.2, 0.3], [0.01, 0.5, 9.8]
ANG, RATE = [1.0, 2.0, -3.0, 4.5], [10.0, -10.0, 0.5, 0.25]


def test_sensor_roundtrip_and_layout():
    data = proto.encode_sensor(7, 123456, GYRO, ACC, ANG, RATE)
    # header 16 + n_w byte + (6 + 2 n_w) doubles + crc 4
    assert len(data) == 16 + 1 + 8 * (6 + 8) + 4
    magic, ver, typ, seq, stamp = struct.unpack_from("<2sBBIq", data)
    assert (magic, ver, typ, seq, stamp) == (b"CB", 1, 1, 7, 123456)
    assert struct.unpack_from("<I", data, len(data) - 4)[0] == zlib.crc32(data[:-4])
    pkt = proto.decode(data)
    assert isinstance(pkt, proto.SensorPacket) and pkt.n_w == 4
    np.testing.assert_array_equal(pkt.gyro, GYRO)
    np.testing.assert_array_equal(pkt.accel, ACC)
    np.testing.assert_array_equal(pkt.enc_angle, ANG)
    np.testing.assert_array_equal(pkt.enc_rate, RATE)


def test_command_and_truth_roundtrip():
    c = proto.decode(proto.encode_command(2**32 + 5, 99, Mode.ESTOP, [0.5, -1.0, 0.0, 0.25], ack=3))
    assert c.seq == 5 and c.mode is Mode.ESTOP and c.ack == 3  # the sequence number wraps at 2^32
    np.testing.assert_array_equal(c.tau, [0.5, -1.0, 0.0, 0.25])
    t = proto.decode(proto.encode_truth(1, 2, "mujoco", [1, 2, 3, 4], [5, 6, 7, 8], 0.5))
    assert t.backend == "mujoco" and t.t == 0.5
    np.testing.assert_array_equal(np.r_[t.p, t.v], np.arange(1, 9))


def test_every_single_bit_flip_is_rejected():
    data = proto.encode_command(1, 2, Mode.RUN, [0.1, 0.2, 0.3, 0.4])
    for i in range(len(data) * 8):
        bad = bytearray(data)
        bad[i // 8] ^= 1 << (i % 8)
        with pytest.raises(ProtocolError):
            proto.decode(bytes(bad))


@pytest.mark.parametrize("mutate, msg", [
    (lambda d: d[:10], "too short"),
    (lambda d: b"XX" + d[2:], "magic"),
    (lambda d: d[:2] + bytes([2]) + d[3:], "version"),
])
def test_malformed_packets_name_the_problem(mutate, msg):
    data = proto.encode_sensor(1, 2, GYRO, ACC, ANG, RATE)
    with pytest.raises(ProtocolError, match=msg):
        proto.decode(mutate(data))


def test_length_mismatch_with_valid_crc_is_rejected():
    data = proto.encode_sensor(1, 2, GYRO, ACC, ANG, RATE)
    body = bytearray(data[:-4])
    body[16] = 5  # claims 5 wheels, carries 4
    body = bytes(body)
    with pytest.raises(ProtocolError, match="n_w = 5"):
        proto.decode(body + struct.pack("<I", zlib.crc32(body)))


def test_seq_newer_wraps():
    assert proto.seq_newer(1, 0) and not proto.seq_newer(0, 1) and not proto.seq_newer(3, 3)
    assert proto.seq_newer(0, 2**32 - 1)  # 0 follows the largest sequence number


@settings(max_examples=200, deadline=None)
@given(st.lists(st.binary(min_size=0, max_size=60), min_size=1, max_size=5))
def test_slip_roundtrip(packets):
    dec = proto.SlipDecoder()
    stream = b"".join(proto.slip_encode(p) for p in packets)
    frames = []
    for i in range(0, len(stream), 7):  # arbitrary chunking of the byte stream
        frames += dec.feed(stream[i : i + 7])
    assert frames == [p for p in packets if p]  # SLIP drops empty frames


def test_udp_loopback_roundtrip():
    a = UdpTransport(("127.0.0.1", 0))
    b = UdpTransport(("127.0.0.1", 0), remote=a.address)
    try:
        data = proto.encode_sensor(1, 2, GYRO, ACC, ANG, RATE)
        assert b.send(data)
        a.wait(1.0)
        got = a.recv_all()
        assert got == [data]
        assert a.remote == b.address  # a replies to its first sender
    finally:
        a.close()
        b.close()


def test_serial_loopback_roundtrip():
    pytest.importorskip("serial")
    s = SerialTransport("loop://")
    try:
        p1 = proto.encode_command(1, 2, Mode.RUN, [0.1, 0.2, 0.3, 0.4])
        p2 = proto.encode_sensor(3, 4, GYRO, ACC, ANG, RATE)
        s.send(p1)
        s.send(p2)
        assert [proto.decode(f).seq for f in s.recv_all()] == [1, 3]
    finally:
        s.close()
