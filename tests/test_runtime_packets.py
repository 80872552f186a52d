"""The UDP packet format (docs/runtime.md): layout, checksum and rejection of anything else."""

import binascii
import math
import random
import struct

import pytest

from flexlink.runtime import packets as pk


def _datagram(version, kind, flags, session, seq, payload, crc=None):
    """A datagram built from the documented layout, independently of packets.encode."""
    body = b"FLXL" + struct.pack("<BBHII", version, kind, flags, session, seq) + payload
    return body + struct.pack("<I", binascii.crc32(body) if crc is None else crc)


def test_command_layout_matches_the_documented_bytes():
    cmd = pk.CommandPacket(session=0xDEADBEEF, seq=7, sensor_ack=41, V_m=1.25, V_p=-30.5, aim_rad=0.5, brake=True)
    expected = _datagram(1, 2, 0b01, 0xDEADBEEF, 7, struct.pack("<Iddd", 41, 1.25, -30.5, 0.5))
    assert pk.encode(cmd) == expected
    assert len(expected) == 48
    assert pk.decode(expected) == cmd


def test_sensor_layout_matches_the_documented_bytes():
    values = (1e-3, 12.5, 0.1, 12.499, -0.02, 12.4995, 3e-3, 12.4999, 1.5, -20.0)
    payload = struct.pack("<10dII", *values, 99, 3)
    data = _datagram(1, 3, 0b101101, 5, 1234, payload)
    p = pk.decode(data)
    assert isinstance(p, pk.SensorPacket) and len(data) == 108
    assert (p.session, p.seq, p.command_seq, p.rejected) == (5, 1234, 99, 3)
    assert (p.theta_m, p.gamma_coup, p.v_tip, p.V_m_applied) == (0.1, -0.02, 3e-3, 1.5)
    assert p.flags & pk.SensorFlag.THETA_M_VALID and p.flags & pk.SensorFlag.V_TIP_VALID
    assert not p.flags & pk.SensorFlag.GAMMA_COUP_VALID
    assert p.flags & pk.SensorFlag.BRAKE_ENGAGED and p.flags & pk.SensorFlag.ESTOP
    assert pk.encode(p) == data


@pytest.mark.parametrize(
    "packet",
    [
        pk.Hello(session=1, sample_time_s=1e-3),
        pk.Bye(session=2),
        pk.CommandPacket(3, 4, 5, 0.0, 0.0, -1.0, brake=False, estop=True),
    ],
)
def test_round_trip(packet):
    assert pk.decode(pk.encode(packet)) == packet


VALID = pk.encode(pk.CommandPacket(9, 10, 11, 2.0, 3.0, 0.5, brake=False))


@pytest.mark.parametrize(
    ("data", "reason"),
    [
        (b"", "short"),
        (b"hello world", "short"),
        (b"XXXX" + VALID[4:], "magic"),
        (_datagram(2, 2, 0, 9, 10, struct.pack("<Iddd", 11, 2.0, 3.0, 0.5)), "version"),
        (_datagram(0, 2, 0, 9, 10, struct.pack("<Iddd", 11, 2.0, 3.0, 0.5)), "version"),
        (_datagram(1, 9, 0, 9, 10, b""), "kind"),
        (VALID[:-1], "length"),
        (VALID + b"\0", "length"),
        (VALID[:-4] + struct.pack("<I", binascii.crc32(VALID[:-4]) ^ 1), "crc"),
        (_datagram(1, 2, 0, 9, 10, struct.pack("<Iddd", 11, math.nan, 3.0, 0.5)), "non_finite"),
        (_datagram(1, 2, 0, 9, 10, struct.pack("<Iddd", 11, 1.0, math.inf, 0.5)), "non_finite"),
        (_datagram(1, 1, 0, 9, 0, struct.pack("<d", -1e-3)), "non_finite"),
    ],
)
def test_invalid_datagrams_are_rejected_with_their_reason(data, reason):
    with pytest.raises(pk.PacketError) as info:
        pk.decode(data)
    assert info.value.reason == reason


def test_every_single_bit_flip_is_rejected():
    for i in range(len(VALID) * 8):
        corrupted = bytearray(VALID)
        corrupted[i // 8] ^= 1 << (i % 8)
        with pytest.raises(pk.PacketError):
            pk.decode(bytes(corrupted))


def test_random_garbage_never_raises_anything_but_packet_error():
    rng = random.Random(6)
    for _ in range(3000):
        n = rng.choice([0, 1, 19, 20, 28, 48, 108, rng.randrange(0, 600)])
        data = bytes(rng.randrange(256) for _ in range(n))
        if rng.random() < 0.5 and n >= 6:  # plausible header, garbage behind it
            data = b"FLXL" + bytes([1, rng.choice([1, 2, 3, 4])]) + data[6:]
        try:
            pk.decode(data)
        except pk.PacketError:
            pass
