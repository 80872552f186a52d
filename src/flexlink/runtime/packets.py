"""The flexlink rig protocol, version 2: fixed-size, authenticated little-endian UDP datagrams.

Every datagram is ``header | payload | tag``::

    header  <4sBBHQQ  24 bytes  magic b"FLXL", version (2), kind, flags, session, seq
    payload           per kind, fixed size (below)
    tag     16 bytes  HMAC-SHA256(key, nonce_c | nonce_r | header | payload), first 16 bytes

``key`` is the 32-byte shared key of ``flexlink.runtime.keys`` (never on the wire);
``nonce_c`` is the controller's random 16-byte session nonce (sent in HELLO) and
``nonce_r`` the rig's (sent in WELCOME). A HELLO is tagged with ``nonce_r`` = 16 zero
bytes. Both counters (``session``, ``seq``) are 64-bit: they never wrap.

Kinds (``Kind``) and payloads:

- ``HELLO`` (controller -> rig, 72 bytes): ``<16sdII`` nonce_c, the controller's
  sample time [s], loop mode (``LoopMode``: 0 host-side loop, 1 rig-side loop),
  telemetry decimation (rig-side loop: one SENSORS packet every n samples).
- ``WELCOME`` (rig -> controller, 100 bytes): ``<16sdI32s`` nonce_r, the rig's sample
  time [s], the rig's ``RigFault`` bits, the name of the rig-side controller (UTF-8,
  zero-padded; empty for a host-side loop).
- ``COMMAND`` (controller -> rig, 72 bytes): ``<Qddd`` sensor_ack (rig seq the
  command was computed from), V_m [V], V_p [V], vibrometer aim [rad]. Flags: bit 0
  brake, bit 1 e-stop. ``seq`` counts the controller's packets of the session from 1.
- ``SENSORS`` (rig -> controller, 153 bytes): ``<11dQQIBBBH`` sample time [s], send time
  [s, rig clock], theta_m [rad], its sample time, Gamma_coup [N m], its sample time,
  v_tip [m/s], its sample time, applied V_m [V], applied V_p [V], motor current [A]
  (NaN if the rig has no current sensor), seq of the last applied controller packet,
  count of rejected datagrams, ``RigFault`` bits, and of the rig-side loop (0 for a
  host-side loop): its stage, the stages it visited since the previous SENSORS packet
  (bit ``1 << stage``), the worst reaction since then and its fault code. Flags: ``SensorFlag``. ``seq`` is the rig's
  sample number.
- ``ARM`` (controller -> rig, 40 bytes): empty payload; flag bit 0 set arms, clear
  disarms.
- ``SETPOINT`` (controller -> rig, 56 bytes): ``<dQ`` tip set-point [rad] and move
  number (rig-side loop: a new move number starts a move).
- ``BYE`` (controller -> rig, 40 bytes): closes the session; the drive brakes at once.

``decode`` rejects anything else with a ``PacketError`` whose ``reason`` names the
check that failed (short, magic, version, kind, length, auth, non_finite); it never
raises anything else, whatever the bytes.
"""

from __future__ import annotations

import hashlib
import hmac
import math
import struct
from dataclasses import dataclass
from enum import IntEnum, IntFlag

MAGIC = b"FLXL"
VERSION = 2
HEADER = struct.Struct("<4sBBHQQ")
TAG_SIZE = 16
NONCE_SIZE = 16
ZERO_NONCE = bytes(NONCE_SIZE)
MAX_DATAGRAM = 512
"""Receive buffer size: larger than any valid datagram, so oversize ones are seen and rejected."""
U64 = (1 << 64) - 1
NAME_SIZE = 32


class Kind(IntEnum):
    HELLO = 1
    COMMAND = 2
    SENSORS = 3
    BYE = 4
    WELCOME = 5
    ARM = 6
    SETPOINT = 7


class LoopMode(IntEnum):
    HOST = 0
    """The host closes the loop: it sends a COMMAND per sample."""
    RIG = 1
    """The rig closes the loop: the host sends set-points, ARM and heartbeats."""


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
    ARMED = 64
    """The session owner armed the drive and nothing latched since."""
    CURRENT_VALID = 128
    """The motor current field carries a measurement."""


class RigFault(IntFlag):
    """Latched rig-side fault causes (SENSORS and WELCOME ``rig_fault``)."""

    ESTOP = 1
    WATCHDOG = 2
    """No fresh command within the hold timeout (host-side loop) or no host packet
    within the session timeout (rig-side loop)."""
    OVERCURRENT = 4
    PEA_FAULT = 8
    """The PEA amplifier's readback disagrees with its command (amplifier fault)."""
    BRAKE_FAULT = 16
    """The brake did not engage when commanded."""
    LOOP_FAULT = 32
    """The rig-side loop's safety supervisor latched a fault."""
    REBOOTED = 64
    """The rig restarted: nothing is armed until a new session arms it."""


SENSOR_FLAG_MASK = 0xFF
RIG_FAULT_MASK = 0x7F

PAYLOAD = {
    Kind.HELLO: struct.Struct("<16sdII"),
    Kind.WELCOME: struct.Struct(f"<16sdI{NAME_SIZE}s"),
    Kind.COMMAND: struct.Struct("<Qddd"),
    Kind.SENSORS: struct.Struct("<11dQQIBBBH"),
    Kind.ARM: struct.Struct("<"),
    Kind.SETPOINT: struct.Struct("<dQ"),
    Kind.BYE: struct.Struct("<"),
}
SIZE = {kind: HEADER.size + p.size + TAG_SIZE for kind, p in PAYLOAD.items()}


class PacketError(ValueError):
    """A datagram that is not a valid version-2 packet; ``reason`` says which check failed."""

    def __init__(self, reason: str, detail: str) -> None:
        super().__init__(f"invalid packet ({reason}): {detail}")
        self.reason = reason


@dataclass(frozen=True, slots=True)
class Hello:
    session: int
    sample_time_s: float
    nonce: bytes
    mode: int = LoopMode.HOST
    decimation: int = 1
    seq: int = 0


@dataclass(frozen=True, slots=True)
class Welcome:
    session: int
    sample_time_s: float
    nonce: bytes
    rig_fault: int = 0
    controller_name: str = ""
    seq: int = 0


@dataclass(frozen=True, slots=True)
class Bye:
    session: int
    seq: int


@dataclass(frozen=True, slots=True)
class Arm:
    session: int
    seq: int
    arm: bool = True


@dataclass(frozen=True, slots=True)
class SetPoint:
    session: int
    seq: int
    reference_rad: float
    move: int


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
    current_A: float
    command_seq: int
    rejected: int
    rig_fault: int
    stage: int
    stages_seen: int
    reaction: int
    fault: int
    flags: SensorFlag


Packet = Hello | Welcome | Bye | Arm | SetPoint | CommandPacket | SensorPacket


def tag(key: bytes, nonce_c: bytes, nonce_r: bytes, body: bytes) -> bytes:
    """The 16-byte authentication tag of ``body`` (header and payload) in a session."""
    return hmac.new(key, nonce_c + nonce_r + body, hashlib.sha256).digest()[:TAG_SIZE]


def _u64(x: int) -> int:
    return min(max(int(x), 0), U64)


def _frame(kind: Kind, flags: int, session: int, seq: int, payload: bytes, key: bytes, nc: bytes, nr: bytes) -> bytes:
    body = HEADER.pack(MAGIC, VERSION, kind, flags & 0xFFFF, _u64(session), _u64(seq)) + payload
    return body + tag(key, nc, nr, body)


def encode(packet: Packet, key: bytes, nonce_c: bytes = ZERO_NONCE, nonce_r: bytes = ZERO_NONCE) -> bytes:
    """The datagram of ``packet``, tagged for the session ``(nonce_c, nonce_r)``.

    A HELLO takes its ``nonce_c`` from the packet (and a zero ``nonce_r``), a WELCOME
    its ``nonce_r``. Counters are clamped to 0..2^64-1.
    """
    if isinstance(packet, CommandPacket):
        flags = (CommandFlag.BRAKE if packet.brake else 0) | (CommandFlag.ESTOP if packet.estop else 0)
        payload = PAYLOAD[Kind.COMMAND].pack(_u64(packet.sensor_ack), packet.V_m, packet.V_p, packet.aim_rad)
        return _frame(Kind.COMMAND, flags, packet.session, packet.seq, payload, key, nonce_c, nonce_r)
    if isinstance(packet, SensorPacket):
        p = packet
        payload = PAYLOAD[Kind.SENSORS].pack(
            p.sample_time_s, p.send_time_s, p.theta_m, p.theta_m_time_s, p.gamma_coup, p.gamma_coup_time_s,
            p.v_tip, p.v_tip_time_s, p.V_m_applied, p.V_p_applied, p.current_A, _u64(p.command_seq),
            _u64(p.rejected), p.rig_fault & 0xFFFFFFFF, p.stage & 0xFF, p.stages_seen & 0xFF, p.reaction & 0xFF,
            p.fault & 0xFFFF,
        )  # fmt: skip
        return _frame(Kind.SENSORS, int(p.flags), p.session, p.seq, payload, key, nonce_c, nonce_r)
    if isinstance(packet, Hello):
        payload = PAYLOAD[Kind.HELLO].pack(
            packet.nonce, packet.sample_time_s, int(packet.mode) & 0xFFFFFFFF, packet.decimation & 0xFFFFFFFF
        )
        return _frame(Kind.HELLO, 0, packet.session, packet.seq, payload, key, packet.nonce, ZERO_NONCE)
    if isinstance(packet, Welcome):
        name = packet.controller_name.encode()[:NAME_SIZE]
        payload = PAYLOAD[Kind.WELCOME].pack(packet.nonce, packet.sample_time_s, packet.rig_fault & 0xFFFFFFFF, name)
        return _frame(Kind.WELCOME, 0, packet.session, packet.seq, payload, key, nonce_c, packet.nonce)
    if isinstance(packet, Arm):
        return _frame(Kind.ARM, int(packet.arm), packet.session, packet.seq, b"", key, nonce_c, nonce_r)
    if isinstance(packet, SetPoint):
        payload = PAYLOAD[Kind.SETPOINT].pack(packet.reference_rad, _u64(packet.move))
        return _frame(Kind.SETPOINT, 0, packet.session, packet.seq, payload, key, nonce_c, nonce_r)
    if isinstance(packet, Bye):
        return _frame(Kind.BYE, 0, packet.session, packet.seq, b"", key, nonce_c, nonce_r)
    raise TypeError(f"cannot encode {type(packet).__name__}")


def peek_kind(data: bytes) -> Kind | None:
    """The kind named in a datagram's header if its framing is valid (before authentication)."""
    if len(data) < HEADER.size or data[:4] != MAGIC or data[4] != VERSION:
        return None
    try:
        kind = Kind(data[5])
    except ValueError:
        return None
    return kind if len(data) == SIZE[kind] else None


def _finite(*xs: float) -> bool:
    return all(math.isfinite(x) for x in xs)


def decode(data: bytes, key: bytes, nonce_c: bytes = ZERO_NONCE, nonce_r: bytes = ZERO_NONCE) -> Packet:
    """The packet in ``data`` if it is tagged with ``key`` for the session ``(nonce_c, nonce_r)``.

    A HELLO is checked with its own nonce (and a zero ``nonce_r``), a WELCOME with
    ``nonce_c`` and its own nonce. ``PacketError`` for anything else.
    """
    n = len(data)
    if n < HEADER.size + TAG_SIZE:
        raise PacketError("short", f"{n} bytes")
    magic, version, kind_code, flags, session, seq = HEADER.unpack_from(data)
    if magic != MAGIC:
        raise PacketError("magic", f"{magic!r}")
    if version != VERSION:
        raise PacketError("version", f"version {version}, this side speaks {VERSION}")
    try:
        kind = Kind(kind_code)
    except ValueError:
        raise PacketError("kind", f"kind {kind_code}") from None
    if n != SIZE[kind]:
        raise PacketError("length", f"{kind.name} must be {SIZE[kind]} bytes, got {n}")
    values = PAYLOAD[kind].unpack_from(data, HEADER.size)
    if kind == Kind.HELLO:
        nonce_c, nonce_r = values[0], ZERO_NONCE
    elif kind == Kind.WELCOME:
        nonce_r = values[0]
    body = data[:-TAG_SIZE]
    if not hmac.compare_digest(data[-TAG_SIZE:], tag(key, nonce_c, nonce_r, body)):
        raise PacketError("auth", f"{kind.name} not tagged with the session key")
    if kind == Kind.COMMAND:
        ack, V_m, V_p, aim = values
        if not _finite(V_m, V_p, aim):
            raise PacketError("non_finite", "command with a non-finite value")
        return CommandPacket(
            session, seq, ack, V_m, V_p, aim, bool(flags & CommandFlag.BRAKE), bool(flags & CommandFlag.ESTOP)
        )
    if kind == Kind.SENSORS:
        return SensorPacket(session, seq, *values, flags=SensorFlag(flags & SENSOR_FLAG_MASK))
    if kind == Kind.HELLO:
        nonce, sample_time_s, mode, decimation = values
        if not (_finite(sample_time_s) and sample_time_s > 0):
            raise PacketError("non_finite", "hello with an invalid sample time")
        if mode not in (LoopMode.HOST, LoopMode.RIG) or decimation < 1:
            raise PacketError("value", f"hello with loop mode {mode} and decimation {decimation}")
        return Hello(session, sample_time_s, nonce, LoopMode(mode), decimation, seq)
    if kind == Kind.WELCOME:
        nonce, sample_time_s, rig_fault, name = values
        if not (_finite(sample_time_s) and sample_time_s > 0):
            raise PacketError("non_finite", "welcome with an invalid sample time")
        return Welcome(session, sample_time_s, nonce, rig_fault, name.rstrip(b"\0").decode("utf-8", "replace"), seq)
    if kind == Kind.ARM:
        return Arm(session, seq, bool(flags & 1))
    if kind == Kind.SETPOINT:
        reference, move = values
        if not _finite(reference):
            raise PacketError("non_finite", "set-point not finite")
        return SetPoint(session, seq, reference, move)
    return Bye(session, seq)
