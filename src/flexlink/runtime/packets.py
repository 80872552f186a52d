"""The flexlink rig protocol, version 1: fixed-size little-endian UDP datagrams.

Every datagram is ``header | payload | crc32``::

    header  <4sBBHII  16 bytes  magic b"FLXL", version (1), kind, flags, session, seq
    payload           per kind, fixed size (below)
    crc32   <I         4 bytes  zlib.crc32 (IEEE 802.3) of header + payload

Kinds (``Kind``) and payloads:

- ``HELLO`` (controller -> rig, 28 bytes): ``<d`` the controller's sample time [s].
  Opens a session (the session id is chosen by the controller) and clears the drive's
  latched timeout brake and e-stop.
- ``COMMAND`` (controller -> rig, 48 bytes): ``<Iddd`` sensor_ack (rig seq the command
  was computed from), V_m [V], V_p [V], vibrometer aim [rad]. Flags: bit 0 brake,
  bit 1 e-stop. ``seq`` counts commands of the session from 1 and must increase.
- ``SENSORS`` (rig -> controller, 108 bytes): ``<ddddddddddII`` sample time [s], send
  time [s, rig clock], theta_m [rad], its sample time, Gamma_coup [N m], its sample
  time, v_tip [m/s], its sample time, applied V_m [V], applied V_p [V], seq of the last
  applied command, count of rejected datagrams. Flags: see ``SensorFlag``. ``seq`` is
  the rig's sample number.
- ``BYE`` (controller -> rig, 20 bytes): closes the session; the drive brakes at once.

``decode`` rejects anything else with a ``PacketError`` whose ``reason`` names the
check that failed (short, magic, version, kind, length, crc, non_finite); it never
raises anything else, whatever the bytes.
"""

from __future__ import annotations

import math
import struct
import zlib
from dataclasses import dataclass
from enum import IntEnum, IntFlag

MAGIC = b"FLXL"
VERSION = 1
HEADER = struct.Struct("<4sBBHII")
CRC = struct.Struct("<I")
MAX_DATAGRAM = 512
"""Receive buffer size: larger than any valid datagram, so oversize ones are seen and rejected."""


class Kind(IntEnum):
    HELLO = 1
    COMMAND = 2
    SENSORS = 3
    BYE = 4


class CommandFlag(IntFlag):
    BRAKE = 1
    ESTOP = 2


class SensorFlag(IntFlag):
    THETA_M_VALID = 1
    GAMMA_COUP_VALID = 2
    V_TIP_VALID = 4
    BRAKE_ENGAGED = 8
    DRIVE_TRIPPED = 16
    """The drive's own watchdog braked (no valid command within its hold timeout)."""
    ESTOP = 32
    """E-stop latched at the rig (by an e-stop command or the rig's button)."""


PAYLOAD = {
    Kind.HELLO: struct.Struct("<d"),
    Kind.COMMAND: struct.Struct("<Iddd"),
    Kind.SENSORS: struct.Struct("<ddddddddddII"),
    Kind.BYE: struct.Struct("<"),
}
SIZE = {kind: HEADER.size + p.size + CRC.size for kind, p in PAYLOAD.items()}
U32 = 0xFFFFFFFF


class PacketError(ValueError):
    """A datagram that is not a valid version-1 packet; ``reason`` says which check failed."""

    def __init__(self, reason: str, detail: str) -> None:
        super().__init__(f"invalid packet ({reason}): {detail}")
        self.reason = reason


@dataclass(frozen=True, slots=True)
class Hello:
    session: int
    sample_time_s: float
    seq: int = 0


@dataclass(frozen=True, slots=True)
class Bye:
    session: int
    seq: int = 0


@dataclass(frozen=True, slots=True)
class CommandPacket:
    session: int
    seq: int
    sensor_ack: int
    V_m: float
    V_p: float
    aim_rad: float
    brake: bool
    estop: bool = False


@dataclass(frozen=True, slots=True)
class SensorPacket:
    session: int
    seq: int
    sample_time_s: float
    send_time_s: float
    theta_m: float
    theta_m_time_s: float
    gamma_coup: float
    gamma_coup_time_s: float
    v_tip: float
    v_tip_time_s: float
    V_m_applied: float
    V_p_applied: float
    command_seq: int
    rejected: int
    flags: SensorFlag


Packet = Hello | Bye | CommandPacket | SensorPacket


def _frame(kind: Kind, flags: int, session: int, seq: int, payload: bytes) -> bytes:
    body = HEADER.pack(MAGIC, VERSION, kind, flags, session & U32, seq & U32) + payload
    return body + CRC.pack(zlib.crc32(body))


def encode(packet: Packet) -> bytes:
    """The datagram of ``packet`` (counters wrap at 2^32)."""
    if isinstance(packet, CommandPacket):
        flags = (CommandFlag.BRAKE if packet.brake else 0) | (CommandFlag.ESTOP if packet.estop else 0)
        payload = PAYLOAD[Kind.COMMAND].pack(packet.sensor_ack & U32, packet.V_m, packet.V_p, packet.aim_rad)
        return _frame(Kind.COMMAND, flags, packet.session, packet.seq, payload)
    if isinstance(packet, SensorPacket):
        payload = PAYLOAD[Kind.SENSORS].pack(
            packet.sample_time_s,
            packet.send_time_s,
            packet.theta_m,
            packet.theta_m_time_s,
            packet.gamma_coup,
            packet.gamma_coup_time_s,
            packet.v_tip,
            packet.v_tip_time_s,
            packet.V_m_applied,
            packet.V_p_applied,
            packet.command_seq & U32,
            min(packet.rejected, U32),
        )
        return _frame(Kind.SENSORS, int(packet.flags), packet.session, packet.seq, payload)
    if isinstance(packet, Hello):
        return _frame(Kind.HELLO, 0, packet.session, packet.seq, PAYLOAD[Kind.HELLO].pack(packet.sample_time_s))
    if isinstance(packet, Bye):
        return _frame(Kind.BYE, 0, packet.session, packet.seq, b"")
    raise TypeError(f"cannot encode {type(packet).__name__}")


def decode(data: bytes) -> Packet:
    """The packet in ``data``; ``PacketError`` for anything that is not a valid v1 packet."""
    if len(data) < HEADER.size + CRC.size:
        raise PacketError("short", f"{len(data)} bytes")
    magic, version, kind_code, flags, session, seq = HEADER.unpack_from(data)
    if magic != MAGIC:
        raise PacketError("magic", f"{magic!r}")
    if version != VERSION:
        raise PacketError("version", f"version {version}, this side speaks {VERSION}")
    try:
        kind = Kind(kind_code)
    except ValueError:
        raise PacketError("kind", f"kind {kind_code}") from None
    if len(data) != SIZE[kind]:
        raise PacketError("length", f"{kind.name} must be {SIZE[kind]} bytes, got {len(data)}")
    (crc,) = CRC.unpack_from(data, len(data) - CRC.size)
    if crc != zlib.crc32(data[: -CRC.size]):
        raise PacketError("crc", "checksum mismatch")
    values = PAYLOAD[kind].unpack_from(data, HEADER.size)
    if kind == Kind.COMMAND:
        ack, V_m, V_p, aim = values
        if not (math.isfinite(V_m) and math.isfinite(V_p) and math.isfinite(aim)):
            raise PacketError("non_finite", "command with a non-finite value")
        return CommandPacket(
            session, seq, ack, V_m, V_p, aim, bool(flags & CommandFlag.BRAKE), bool(flags & CommandFlag.ESTOP)
        )
    if kind == Kind.SENSORS:
        return SensorPacket(session, seq, *values, flags=SensorFlag(flags & 0x3F))
    if kind == Kind.HELLO:
        (sample_time_s,) = values
        if not (math.isfinite(sample_time_s) and sample_time_s > 0):
            raise PacketError("non_finite", "hello with an invalid sample time")
        return Hello(session, sample_time_s, seq)
    return Bye(session, seq)
