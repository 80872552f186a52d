"""``UdpRig``: a rig reached over UDP with the authenticated protocol of ``packets.py``.

``start`` opens a session: ``HELLO`` with a fresh random nonce (repeated every 0.1 s)
until the rig's ``WELCOME``, then ``ARM`` until a ``SENSORS`` packet shows the drive
armed (``ConnectionError`` after ``connect_timeout_s``, naming the reason: no rig, a
session already live, or a latched e-stop or rig fault that needs the reset at the
rig). It checks the rig's sample time, then listens to ``phase_samples`` sensor
packets to learn when they arrive in our clock: the loop's deadlines are put
``phase_margin_s`` after the typical arrival, so each cycle finds the sample of this
period and its command reaches the rig before the next tick.

``read`` drains the socket without blocking (waiting at most ``fresh_wait_s`` for the
sample of this period if it is not there yet) and returns the newest valid sample;
older, duplicate, foreign, forged and invalid datagrams are dropped and counted in
``rejected``. If nothing new arrived, the previous sample is returned with
``fresh=False`` and its age grows, so the controller's watchdog sees it.

Sensor timestamps come from the rig's clock, mapped into ours with
``clock_offset.ClockOffset`` (windowed minimum of ``arrival - send time`` with outlier
rejection and step resync). Applied-voltage readback: every SENSORS packet echoes the
voltages the drive applied for the command it names; a mismatch with what was sent
is counted in ``readback_mismatches``.
"""

from __future__ import annotations

import ipaddress
import math
import secrets
import select
import socket
import time
from collections import Counter

import numpy as np

from flexlink.runtime import packets as pk
from flexlink.runtime.addresses import check_loopback
from flexlink.runtime.clock_offset import ClockOffset
from flexlink.runtime.rig import RigSample, SensorReading

OFFSET_WINDOW = 1000
SENT_RING = 256
MAX_BATCH = 256
I64_MAX = (1 << 63) - 1


class UdpSession:
    """The controller's end of one authenticated session: framing, counters, rejection."""

    def __init__(self, host: str, port: int, key: bytes, allow_remote: bool = False) -> None:
        self.address = (check_loopback(host, allow_remote), int(port))
        self.bind_host = "127.0.0.1" if ipaddress.IPv4Address(self.address[0]).is_loopback else "0.0.0.0"
        self.key = bytes(key)
        self.session = secrets.randbits(63) or 1
        self.nonce_c = secrets.token_bytes(pk.NONCE_SIZE)
        self.nonce_r: bytes | None = None
        self.welcome: pk.Welcome | None = None
        self.sock: socket.socket | None = None
        self.rejected: Counter = Counter()
        self.send_errors = 0
        self.seq = 0
        self.last_rig_seq = -1

    def open(self) -> None:
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind((self.bind_host, 0))
        self.sock.setblocking(False)

    def send(self, packet: pk.Packet) -> None:
        if self.sock is None:  # closed: nothing goes out any more
            return
        try:
            self.sock.sendto(pk.encode(packet, self.key, self.nonce_c, self.nonce_r or pk.ZERO_NONCE), self.address)
        except OSError:
            self.send_errors += 1

    def next_seq(self) -> int:
        self.seq += 1
        return self.seq

    def hello(self, sample_time_s: float, mode: pk.LoopMode, decimation: int) -> None:
        self.send(pk.Hello(self.session, sample_time_s, self.nonce_c, mode, decimation))

    def drain(self) -> list[tuple[float, pk.SensorPacket]]:
        """Every new valid SENSORS packet pending, with its arrival time; the rest counted."""
        assert self.sock is not None
        out = []
        for _ in range(MAX_BATCH):  # bounded: a flood must not keep the loop from its deadline
            try:
                data, addr = self.sock.recvfrom(pk.MAX_DATAGRAM)
            except (BlockingIOError, InterruptedError):
                return out
            except OSError:
                self.rejected["socket_error"] += 1
                return out
            arrival = time.monotonic()
            packet = self.handle(data, addr)
            if packet is not None:
                out.append((arrival, packet))
        return out

    def handle(self, data: bytes, addr: tuple[str, int]) -> pk.SensorPacket | None:
        """One datagram: the new SENSORS packet it holds, else ``None`` (a WELCOME is taken, the rest counted)."""
        if addr != self.address:
            self.rejected["source"] += 1
            return None
        if pk.peek_kind(data) == pk.Kind.WELCOME and self.nonce_r is None:
            try:
                w = pk.decode(data, self.key, self.nonce_c)
            except pk.PacketError as exc:
                self.rejected[exc.reason] += 1
                return None
            if w.session == self.session:
                self.welcome, self.nonce_r = w, w.nonce
            else:
                self.rejected["session"] += 1
            return None
        if self.nonce_r is None:
            self.rejected["no_session"] += 1
            return None
        try:
            packet = pk.decode(data, self.key, self.nonce_c, self.nonce_r)
        except pk.PacketError as exc:
            self.rejected[exc.reason] += 1
            return None
        if not isinstance(packet, pk.SensorPacket):
            self.rejected["kind"] += 1
        elif packet.session != self.session:
            self.rejected["session"] += 1
        elif packet.seq <= self.last_rig_seq:
            self.rejected["stale"] += 1
        else:
            self.last_rig_seq = packet.seq
            return packet
        return None

    def wait_readable(self, timeout_s: float) -> bool:
        assert self.sock is not None
        try:
            ready, _, _ = select.select([self.sock], [], [], max(0.0, timeout_s))
        except InterruptedError:
            return False
        return bool(ready)

    def connect(self, sample_time_s: float, mode: pk.LoopMode, decimation: int, timeout_s: float) -> pk.SensorPacket:
        """HELLO until WELCOME, then ARM until a SENSORS packet shows the drive armed."""
        give_up = time.monotonic() + timeout_s
        next_send = 0.0
        last: pk.SensorPacket | None = None
        while last is None or not last.flags & pk.SensorFlag.ARMED:
            now = time.monotonic()
            if now > give_up:
                raise ConnectionError(self._why_not(last, timeout_s))
            if now >= next_send:
                if self.nonce_r is None:
                    self.hello(sample_time_s, mode, decimation)
                else:  # refused by the rig while a fault is latched that needs the reset at the rig
                    self.send(pk.Arm(self.session, self.next_seq(), True))
                next_send = now + 0.1
            if self.wait_readable(min(0.05, give_up - now)):
                got = self.drain()
                if got:
                    last = got[-1][1]
        return last

    def _why_not(self, last: pk.SensorPacket | None, timeout_s: float) -> str:
        where = f"udp://{self.address[0]}:{self.address[1]}"
        if self.nonce_r is None:
            extra = ""
            if self.rejected.get("auth"):
                extra = " (its packets fail authentication: do both sides use the same --key file?)"
            return (
                f"no session with the rig at {where} within {timeout_s} s{extra}: is `flexlink emulate` running "
                "on that port with the same key, and is no other session live?"
            )
        faults = last.rig_fault if last is not None else self.welcome.rig_fault
        names = ", ".join(f.name.lower() for f in pk.RigFault if faults & f) or "none"
        return (
            f"the rig at {where} refused to arm (latched: {names}): clear it at the rig "
            "(the reset button; for `flexlink emulate`: kill -USR2 its pid), then run again"
        )

    def close(self) -> None:
        if self.sock is None:
            return
        if self.nonce_r is not None:
            self.send(pk.Bye(self.session, self.next_seq()))  # if it is lost, the rig's timeouts brake
        self.sock.close()
        self.sock = None


class UdpRig:
    """The controller's side of the UDP rig protocol, host-side loop (see the module docstring)."""

    def __init__(
        self,
        host: str,
        port: int,
        sample_time_s: float = 1e-3,
        connect_timeout_s: float = 2.0,
        phase_samples: int = 50,
        phase_margin_s: float = 1.5e-4,
        fresh_wait_s: float = 2e-4,
        allow_remote: bool = False,
        key: bytes | None = None,
    ) -> None:
        if key is None:
            from flexlink.runtime.keys import default_key_path, load_key

            key = load_key(default_key_path())
        self.link = UdpSession(host, port, key, allow_remote)
        self.address = self.link.address
        self.sample_time_s = float(sample_time_s)
        self.connect_timeout_s = connect_timeout_s
        self.phase_samples = phase_samples
        self.phase_margin_s = phase_margin_s
        self.fresh_wait_s = fresh_wait_s
        self.clock = ClockOffset(OFFSET_WINDOW)
        self.readback_mismatches = 0
        self._last: pk.SensorPacket | None = None
        self._last_read_seq = -1
        self._aim_rad = 0.0
        self._phase_s = 0.0
        self._sent: dict[int, tuple[float, float, bool]] = {}

    @property
    def rejected(self) -> Counter:
        return self.link.rejected

    @property
    def rig_rejected(self) -> int:
        """Datagrams the rig rejected so far (its counter, as last reported)."""
        return self._last.rejected if self._last is not None else 0

    @property
    def session(self) -> int:
        return self.link.session

    def describe(self) -> str:
        return f"udp://{self.address[0]}:{self.address[1]}"

    def _drain(self) -> bool:
        """Take every pending datagram; ``True`` if a newer valid sample arrived."""
        got = self.link.drain()
        for arrival, packet in got:
            self.clock.update(arrival - packet.send_time_s)
            self._readback(packet)
        if got:
            self._last = got[-1][1]
        return bool(got)

    def _readback(self, p: pk.SensorPacket) -> None:
        sent = self._sent.get(p.command_seq)
        if sent is None or not p.flags & pk.SensorFlag.ARMED:
            return
        V_m, V_p, brake = sent
        if p.V_m_applied != V_m or p.V_p_applied != V_p or bool(p.flags & pk.SensorFlag.BRAKE_ENGAGED) != brake:
            self.readback_mismatches += 1

    # -- Rig -----------------------------------------------------------------------------
    def start(self, now_s: float) -> float:
        self.link.open()
        try:
            self._last = self.link.connect(self.sample_time_s, pk.LoopMode.HOST, 1, self.connect_timeout_s)
        except ConnectionError:
            self.close()
            raise
        if not math.isclose(self.link.welcome.sample_time_s, self.sample_time_s, rel_tol=1e-9):
            self.close()
            raise ValueError(
                f"the rig samples every {self.link.welcome.sample_time_s} s but the controller every "
                f"{self.sample_time_s} s: use a controller designed for the rig's sample time"
            )
        self._phase_s = self._learn_phase()
        ts = self.sample_time_s
        now = time.monotonic()
        n = math.ceil((now + ts - self._phase_s) / ts)
        return self._phase_s + n * ts

    def _learn_phase(self) -> float:
        """Typical arrival time of the rig's samples, as an offset on our ``k Ts`` grid."""
        ts = self.sample_time_s
        offsets = []
        give_up = time.monotonic() + self.phase_samples * ts * 4 + 0.1
        while len(offsets) < self.phase_samples and time.monotonic() < give_up:
            if self.link.wait_readable(give_up - time.monotonic()) and self._drain():
                offsets.append(self._last.send_time_s - self._last.seq * ts)
            self._send_command(0.0, 0.0, True)  # keep the drive's watchdog fed while we listen
        if not offsets:
            self.close()
            raise ConnectionError(f"the rig at {self.describe()} stopped sending after the first sample")
        # send time minus seq * Ts: the rig's tick grid plus its processing (late ticks in the tail)
        return float(np.percentile(offsets, 90)) + self.clock.offset_s + self.phase_margin_s

    def read(self, now_s: float) -> RigSample:
        self._drain()
        last = self._last
        assert last is not None
        if last.seq <= self._last_read_seq and self.fresh_wait_s > 0:
            wait_until = time.monotonic() + self.fresh_wait_s
            while time.monotonic() < wait_until:
                if self.link.wait_readable(wait_until - time.monotonic()) and self._drain():
                    break
            last = self._last
        fresh = last.seq > self._last_read_seq
        lost = min(I64_MAX, max(0, last.seq - self._last_read_seq - 1)) if self._last_read_seq >= 0 else 0
        self._last_read_seq = max(self._last_read_seq, last.seq)
        shift = self.clock.offset_s
        flags = last.flags
        return RigSample(
            seq=last.seq,
            theta_m=SensorReading(last.theta_m, last.theta_m_time_s + shift, bool(flags & pk.SensorFlag.THETA_M_VALID)),
            gamma_coup=SensorReading(
                last.gamma_coup, last.gamma_coup_time_s + shift, bool(flags & pk.SensorFlag.GAMMA_COUP_VALID)
            ),
            v_tip=SensorReading(last.v_tip, last.v_tip_time_s + shift, bool(flags & pk.SensorFlag.V_TIP_VALID)),
            fresh=fresh,
            lost=lost,
            estop=bool(flags & pk.SensorFlag.ESTOP),
            drive_tripped=bool(flags & pk.SensorFlag.DRIVE_TRIPPED) or not flags & pk.SensorFlag.ARMED,
        )

    def _send_command(self, V_m: float, V_p: float, brake: bool, estop: bool = False) -> None:
        seq = self.link.next_seq()
        ack = self._last.seq if self._last is not None else 0
        self._sent[seq] = (V_m, V_p, brake)
        self._sent.pop(seq - SENT_RING, None)
        self.link.send(pk.CommandPacket(self.link.session, seq, ack, V_m, V_p, self._aim_rad, brake, estop))

    def write(self, V_m: float, V_p: float, brake: bool) -> None:
        if not (math.isfinite(V_m) and math.isfinite(V_p)):
            V_m, V_p, brake = 0.0, 0.0, True  # never put a non-finite value on the wire
        self._send_command(float(V_m), float(V_p), bool(brake))

    def aim_vibrometer(self, theta_rad: float) -> None:
        self._aim_rad = float(theta_rad)

    def emergency_stop(self) -> None:
        if self.link.sock is None:
            return
        for _ in range(3):  # UDP may drop one; the rig latches the first it gets
            self._send_command(0.0, 0.0, True, estop=True)

    def close(self) -> None:
        self.link.close()
