"""The adapter tick by tick over real loopback sockets: safe start, watchdog, tilt latch,
e-stop, and fuzzed or malformed packets (hypothesis)."""

import struct
import zlib

import numpy as np
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from cmd_env.hardware import protocol as proto
from cmd_env.hardware.protocol import Mode



def test_safe_start_until_the_warmup_has_passed(link, rest):
    ln = link()
    modes = []
    for _ in range(60):
        modes.append(ln.tick([rest(ln.k, ln.dt)]).mode)
    first_run = modes.index(Mode.RUN)
    # warm-up 0.2 s of sensor time at 5 ms: packets 0..40 -> the estimate is valid at the 41st
    assert first_run == 40 and all(m == Mode.IDLE for m in modes[:first_run])
    assert all(m == Mode.RUN for m in modes[first_run:])


def test_watchdog_zeroes_torque_at_the_second_tick_without_a_packet(link, rest):
    ln = link()
    ln.warm(theta=0.02)  # a lean: the controller demands torque
    for _ in range(3):
        c = ln.tick([rest(ln.k, ln.dt, 0.02)])
        assert c.mode == Mode.RUN and np.abs(c.tau).max() > 1e-3
    first = ln.tick([])  # one period without a packet: the estimate is held, torque continues
    assert first.mode == Mode.RUN and np.abs(first.tau).max() > 1e-3
    second = ln.tick([])  # two periods: zero torque
    assert second.mode == Mode.IDLE and not second.tau.any()
    assert ln.adapter.safety.stats["watchdog"] == 1
    back = ln.tick([rest(ln.k, ln.dt, 0.02)])
    assert back.mode == Mode.RUN  # packets again: runs again (rate-limited from zero)


def test_tilt_cutoff_latches_the_motors_off(link, rest):
    from cmd_env.hardware.safety import SafetyConfig

    ln = link(safety=SafetyConfig(tilt_cutoff=0.3))
    ln.warm()
    lean = 0.0
    while ln.adapter.safety.latched is None:
        lean += 0.05  # the robot tips over (the accelerometer sees it; the filter follows)
        c = ln.tick([rest(ln.k, ln.dt, min(lean, 1.2))])
        assert ln.k < 400
    assert c.mode == Mode.IDLE and not c.tau.any() and "tilt" in ln.adapter.safety.latched
    for _ in range(100):  # stood up again: stays off
        c = ln.tick([rest(ln.k, ln.dt, 0.0)])
        assert c.mode == Mode.IDLE and not c.tau.any()
    assert ln.adapter.estimator.p[3] < 0.3  # the estimate did come back below the cut-off


def test_estop_latches(link, rest):
    ln = link()
    ln.warm()
    ln.adapter.estop()
    for _ in range(5):
        c = ln.tick([rest(ln.k, ln.dt)])
        assert c.mode == Mode.ESTOP and not c.tau.any()


def test_stale_and_reordered_packets_are_dropped(link, rest):
    ln = link()
    ln.warm()
    k = ln.k
    ln.tick([rest(k + 5, ln.dt)])
    ln.tick([rest(k + 3, ln.dt), rest(k + 4, ln.dt)])  # older than seq k + 5
    assert ln.adapter.stats["stale_packets"] >= 2 and ln.adapter._last_seq == k + 5


_floats = st.floats(allow_nan=True, allow_infinity=True, width=64)


def _sensor(draw_floats, seq, stamp):
    vals = list(draw_floats)
    return proto.encode_sensor(seq, stamp, vals[0:3], vals[3:6], vals[6:10], vals[10:14])


@st.composite
def bad_packet(draw):
    kind = draw(st.sampled_from(["bytes", "flip", "floats", "truncate", "wrong_nw", "command", "truth"]))
    good = proto.encode_sensor(draw(st.integers(0, 2**32 - 1)), draw(st.integers(-2**62, 2**62)),
                               [0.0, 0.0, 0.0], [0.0, 0.0, 9.81], np.zeros(4), np.zeros(4))
    if kind == "bytes":
        return draw(st.binary(max_size=200))
    if kind == "flip":
        i = draw(st.integers(0, len(good) * 8 - 1))
        b = bytearray(good)
        b[i // 8] ^= 1 << (i % 8)
        return bytes(b)
    if kind == "floats":  # well-formed, CRC valid, any values (NaN, inf, 1e308, ...)
        return _sensor(draw(st.lists(_floats, min_size=14, max_size=14)), draw(st.integers(0, 2**32 - 1)),
                       draw(st.integers(-2**62, 2**62)))
    if kind == "truncate":
        return good[: draw(st.integers(0, len(good) - 1))]
    if kind == "wrong_nw":
        n = draw(st.integers(1, 16).filter(lambda n: n != 4))
        return proto.encode_sensor(1, 1, [0, 0, 0], [0, 0, 9.81], np.zeros(n), np.zeros(n))
    if kind == "command":
        return proto.encode_command(1, 1, Mode.RUN, draw(st.lists(_floats, min_size=4, max_size=4)))
    body = proto.encode_truth(1, 1, "analytic", [0] * 4, [0] * 4, 0.0)[:-4]
    body = body[:17] + struct.pack("<9d", *draw(st.lists(_floats, min_size=9, max_size=9)))
    return body + struct.pack("<I", zlib.crc32(body))


@settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture,
                                                                 HealthCheck.too_slow])
@given(st.lists(st.lists(bad_packet(), max_size=4), min_size=1, max_size=6), st.booleans())
def test_fuzzed_packets_never_crash_nor_exceed_the_torque_limits(link, rest, bursts, with_valid):
    ln = link()
    ln.warm(theta=0.02)
    for burst in bursts:  # every command is checked in Link.tick: finite, |tau| <= tau_max
        ln.tick(list(burst) + ([rest(ln.k, ln.dt, 0.01)] if with_valid else []))
    assert ln.adapter.stats["ticks"] == ln.k
