"""The authenticated UDP packet format (docs/runtime.md): layout, tag, and rejection of anything else.

Expected datagrams are built from the documented layout with ``struct`` and the standard
library's ``hmac``, independently of ``packets.encode``."""

import hashlib
import hmac
import math
import struct

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from flexlink.runtime import packets as pk

KEY = bytes(range(32))
NC = b"c" * 16
NR = b"r" * 16


def _datagram(kind, flags, session, seq, payload, nc=NC, nr=NR, key=KEY, version=2):
    body = b"FLXL" + struct.pack("<BBHQQ", version, kind, flags, session, seq) + payload
    return body + hmac.new(key, nc + nr + body, hashlib.sha256).digest()[:16]


def test_command_layout_matches_the_documented_bytes():
    cmd = pk.CommandPacket(session=0xDEADBEEF, seq=7, sensor_ack=41, V_m=1.25, V_p=-30.5, aim_rad=0.5, brake=True)
    expected = _datagram(2, 0b01, 0xDEADBEEF, 7, struct.pack("<Qddd", 41, 1.25, -30.5, 0.5))
    assert pk.encode(cmd, KEY, NC, NR) == expected
    assert len(expected) == 72
    assert pk.decode(expected, KEY, NC, NR) == cmd


def test_sensor_layout_matches_the_documented_bytes():
    values = (1e-3, 12.5, 0.1, 12.499, -0.02, 12.4995, 3e-3, 12.4999, 1.5, -20.0, 0.75)
    payload = struct.pack("<11dQQIBBBH", *values, 99, 3, 0b101, 2, 0b110, 1, 9)
    data = _datagram(3, 0b1101101, 5, 2**40, payload)
    p = pk.decode(data, KEY, NC, NR)
    assert isinstance(p, pk.SensorPacket) and len(data) == 153
    assert (p.session, p.seq, p.command_seq, p.rejected, p.rig_fault) == (5, 2**40, 99, 3, 0b101)
    assert (p.stage, p.stages_seen, p.reaction, p.fault, p.current_A) == (2, 0b110, 1, 9, 0.75)
    assert p.flags & pk.SensorFlag.ARMED and p.flags & pk.SensorFlag.ESTOP
    assert not p.flags & pk.SensorFlag.GAMMA_COUP_VALID
    assert pk.encode(p, KEY, NC, NR) == data


def test_hello_is_tagged_with_its_own_nonce_and_welcome_with_both():
    hello = pk.Hello(11, 1e-3, NC, pk.LoopMode.RIG, 10)
    data = _datagram(1, 0, 11, 0, struct.pack("<16sdII", NC, 1e-3, 1, 10), NC, bytes(16))
    assert pk.encode(hello, KEY) == data and pk.decode(data, KEY) == hello
    welcome = pk.Welcome(11, 1e-3, NR, 1, "paper")
    data = _datagram(5, 0, 11, 0, struct.pack("<16sdI32s", NR, 1e-3, 1, b"paper"), NC, NR)
    assert pk.encode(welcome, KEY, NC) == data and pk.decode(data, KEY, NC) == welcome


@pytest.mark.parametrize(
    "packet",
    [
        pk.Bye(session=2, seq=9),
        pk.Arm(session=2, seq=3, arm=False),
        pk.SetPoint(session=2, seq=4, reference_rad=-0.3, move=3),
        pk.CommandPacket(3, 2**64 - 1, 5, 0.0, 0.0, -1.0, brake=False, estop=True),
    ],
)
def test_round_trip(packet):
    assert pk.decode(pk.encode(packet, KEY, NC, NR), KEY, NC, NR) == packet


VALID = _datagram(2, 0, 9, 10, struct.pack("<Qddd", 11, 2.0, 3.0, 0.5))


@pytest.mark.parametrize(
    ("data", "reason"),
    [
        (b"", "short"),
        (b"hello world", "short"),
        (b"XXXX" + VALID[4:], "magic"),
        (_datagram(2, 0, 9, 10, struct.pack("<Qddd", 11, 2.0, 3.0, 0.5), version=1), "version"),
        (_datagram(9, 0, 9, 10, b""), "kind"),
        (VALID[:-1], "length"),
        (VALID + b"\0", "length"),
        (VALID[:-1] + bytes([VALID[-1] ^ 1]), "auth"),
        (_datagram(2, 0, 9, 10, struct.pack("<Qddd", 11, 2.0, 3.0, 0.5), key=bytes(32)), "auth"),  # stranger
        (_datagram(2, 0, 9, 10, struct.pack("<Qddd", 11, 2.0, 3.0, 0.5), nr=b"x" * 16), "auth"),  # old session
        (_datagram(2, 0, 9, 10, struct.pack("<Qddd", 11, math.nan, 3.0, 0.5)), "non_finite"),
        (_datagram(2, 0, 9, 10, struct.pack("<Qddd", 11, 1.0, math.inf, 0.5)), "non_finite"),
        (_datagram(1, 0, 9, 0, struct.pack("<16sdII", NC, -1e-3, 0, 1), NC, bytes(16)), "non_finite"),
        (_datagram(1, 0, 9, 0, struct.pack("<16sdII", NC, 1e-3, 7, 1), NC, bytes(16)), "value"),
    ],
)
def test_invalid_datagrams_are_rejected_with_their_reason(data, reason):
    with pytest.raises(pk.PacketError) as info:
        pk.decode(data, KEY, NC, NR)
    assert info.value.reason == reason


def test_every_single_bit_flip_is_rejected():
    for i in range(len(VALID) * 8):
        corrupted = bytearray(VALID)
        corrupted[i // 8] ^= 1 << (i % 8)
        with pytest.raises(pk.PacketError):
            pk.decode(bytes(corrupted), KEY, NC, NR)


def _fuzz_datagrams(n, seed):
    """Random datagrams: raw bytes, valid framing with random payloads (correctly tagged, so the
    value checks are reached), and single-byte corruptions of valid packets."""
    rng = np.random.default_rng(seed)
    kinds = list(pk.Kind)
    for i in range(n):
        mode = i % 3
        if mode == 0:
            yield rng.bytes(int(rng.choice([0, 1, 39, 40, 72, 153, int(rng.integers(0, 600))])))
        else:
            kind = kinds[int(rng.integers(len(kinds)))]
            payload = rng.bytes(pk.PAYLOAD[kind].size)
            nc = payload[:16] if kind == pk.Kind.HELLO else NC
            nr = bytes(16) if kind == pk.Kind.HELLO else (payload[:16] if kind == pk.Kind.WELCOME else NR)
            header = struct.unpack("<HQQ", rng.bytes(18))
            data = _datagram(int(kind), *header, payload, nc, nr)
            if mode == 2:
                b = bytearray(data)
                b[int(rng.integers(len(b)))] ^= int(rng.integers(1, 256))
                data = bytes(b)
            yield data


def test_1e5_random_datagrams_never_raise_anything_but_packet_error():
    accepted = 0
    for data in _fuzz_datagrams(100_000, 6):
        try:
            p = pk.decode(data, KEY, NC, NR)
        except pk.PacketError:
            continue
        accepted += 1
        if isinstance(p, pk.CommandPacket):
            assert math.isfinite(p.V_m) and math.isfinite(p.V_p) and math.isfinite(p.aim_rad)
    assert 10_000 < accepted < 70_000  # the tagged random payloads get through to the value checks


@settings(max_examples=300, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(st.binary(max_size=300))
def test_decode_of_any_bytes_raises_only_packet_error(data):
    try:
        pk.decode(data, KEY, NC, NR)
    except pk.PacketError:
        pass


@settings(max_examples=300, deadline=None)
@given(
    st.integers(0, 2**64 - 1),
    st.integers(0, 2**64 - 1),
    st.floats(allow_nan=False, allow_infinity=False),
    st.floats(allow_nan=False, allow_infinity=False),
    st.booleans(),
)
def test_any_finite_command_round_trips(session, seq, V_m, V_p, brake):
    cmd = pk.CommandPacket(session, seq, seq, V_m, V_p, 0.0, brake)
    assert pk.decode(pk.encode(cmd, KEY, NC, NR), KEY, NC, NR) == cmd
