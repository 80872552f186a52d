"""``UdpRig``: a rig reached over UDP with the packet protocol of ``packets.py``.

``start`` opens a session (``HELLO``, repeated until the first ``SENSORS`` packet, or
``ConnectionError`` after ``connect_timeout_s``), checks the rig's sample time, then
listens to ``phase_samples`` sensor packets to learn when they arrive in our clock: the
loop's deadlines are put ``phase_margin_s`` after the typical arrival, so each cycle
finds the sample of this period and its command reaches the rig before the next tick.

``read`` drains the socket without blocking (waiting at most ``fresh_wait_s`` for the
sample of this period if it is not there yet) and returns the newest valid sample;
older, duplicate, foreign and invalid datagrams are dropped and counted in
``rejected``. If nothing new arrived, the previous sample is returned with
``fresh=False`` and its age grows, so the controller's watchdog sees it.

Sensor timestamps come from the rig's clock, mapped into ours with the offset
``min(arrival - rig send time)`` over the last one to two ``OFFSET_WINDOW`` packets
(the least-delayed packets bound the offset; the window follows a slow drift between
the two clocks). A packet that waited in the socket buffer therefore shows its true
age, and rig and host clocks need not agree.
"""

from __future__ import annotations

import ipaddress
import math
import random
import select
import socket
import time
from collections import Counter

import numpy as np

from flexlink.runtime import packets as pk
from flexlink.runtime.addresses import check_loopback
from flexlink.runtime.rig import RigSample, SensorReading

OFFSET_WINDOW = 1000


class UdpRig:
    """The controller's side of the UDP rig protocol (see the module docstring)."""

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
    ) -> None:
        self.address = (check_loopback(host, allow_remote), int(port))
        self.bind_host = "127.0.0.1" if ipaddress.IPv4Address(host).is_loopback else "0.0.0.0"
        self.sample_time_s = float(sample_time_s)
        self.connect_timeout_s = connect_timeout_s
        self.phase_samples = phase_samples
        self.phase_margin_s = phase_margin_s
        self.fresh_wait_s = fresh_wait_s
        self.session = random.getrandbits(32) or 1
        self.sock: socket.socket | None = None
        self.rejected: Counter = Counter()
        self.send_errors = 0
        self._cmd_seq = 0
        self._last: pk.SensorPacket | None = None
        self._offset_s = math.inf
        self._offset_block = (math.inf, math.inf, 0)
        self._last_read_seq = -1
        self._aim_rad = 0.0
        self._phase_s = 0.0

    def describe(self) -> str:
        return f"udp://{self.address[0]}:{self.address[1]}"

    # -- datagrams ---------------------------------------------------------------------
    def _send(self, packet: pk.Packet) -> None:
        if self.sock is None:  # closed: nothing goes out any more
            return
        try:
            self.sock.sendto(pk.encode(packet), self.address)
        except OSError:
            self.send_errors += 1

    def _drain(self) -> bool:
        """Take every pending datagram; ``True`` if a newer valid sample arrived."""
        assert self.sock is not None
        newer = False
        while True:
            try:
                data, addr = self.sock.recvfrom(pk.MAX_DATAGRAM)
            except (BlockingIOError, InterruptedError):
                return newer
            except OSError:
                self.rejected["socket_error"] += 1
                return newer
            arrival = time.monotonic()
            if addr != self.address:
                self.rejected["source"] += 1
                continue
            try:
                packet = pk.decode(data)
            except pk.PacketError as exc:
                self.rejected[exc.reason] += 1
                continue
            if not isinstance(packet, pk.SensorPacket):
                self.rejected["kind"] += 1
            elif packet.session != self.session:
                self.rejected["session"] += 1
            elif self._last is not None and packet.seq <= self._last.seq:
                self.rejected["stale"] += 1
            else:
                self._last = packet
                self._track_offset(arrival - packet.send_time_s)
                newer = True

    def _track_offset(self, delay_s: float) -> None:
        """Running minimum of ``arrival - send time`` over the current and the previous window."""
        previous, current, n = self._offset_block
        current = min(current, delay_s)
        n += 1
        if n >= OFFSET_WINDOW:
            previous, current, n = current, math.inf, 0
        self._offset_block = (previous, current, n)
        self._offset_s = min(previous, current)

    def _wait_readable(self, timeout_s: float) -> bool:
        assert self.sock is not None
        try:
            ready, _, _ = select.select([self.sock], [], [], max(0.0, timeout_s))
        except InterruptedError:
            return False
        return bool(ready)

    # -- Rig -----------------------------------------------------------------------------
    def start(self, now_s: float) -> float:
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind((self.bind_host, 0))
        self.sock.setblocking(False)
        hello = pk.Hello(self.session, self.sample_time_s)
        give_up = time.monotonic() + self.connect_timeout_s
        next_hello = 0.0
        while self._last is None:
            now = time.monotonic()
            if now > give_up:
                self.close()
                raise ConnectionError(
                    f"no answer from the rig at {self.describe()} within {self.connect_timeout_s} s "
                    "(is `flexlink emulate` running on that port?)"
                )
            if now >= next_hello:
                self._send(hello)
                next_hello = now + 0.1
            if self._wait_readable(min(0.05, give_up - now)):
                self._drain()
        if not math.isclose(self._last.sample_time_s, self.sample_time_s, rel_tol=1e-9):
            self.close()
            raise ValueError(
                f"the rig samples every {self._last.sample_time_s} s but the controller every {self.sample_time_s} s: "
                "use a controller designed for the rig's sample time"
            )
        self._phase_s = self._learn_phase()
        # first deadline: the next expected arrival (plus margin) at least one sample ahead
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
            if self._wait_readable(give_up - time.monotonic()) and self._drain():
                offsets.append(self._last.send_time_s - self._last.seq * ts)
            self._send_command(0.0, 0.0, True)  # keep the drive's watchdog fed while we listen
        if not offsets:
            self.close()
            raise ConnectionError(f"the rig at {self.describe()} stopped sending after the first sample")
        # send time minus seq * Ts: the rig's tick grid plus its processing (late ticks in the tail)
        return float(np.percentile(offsets, 90)) + self._offset_s + self.phase_margin_s

    def read(self, now_s: float) -> RigSample:
        self._drain()
        last = self._last
        assert last is not None
        if last.seq <= self._last_read_seq and self.fresh_wait_s > 0:
            wait_until = time.monotonic() + self.fresh_wait_s
            while time.monotonic() < wait_until:
                if self._wait_readable(wait_until - time.monotonic()) and self._drain():
                    break
            last = self._last
        fresh = last.seq > self._last_read_seq
        lost = max(0, last.seq - self._last_read_seq - 1) if self._last_read_seq >= 0 else 0
        self._last_read_seq = max(self._last_read_seq, last.seq)
        shift = self._offset_s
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
            drive_tripped=bool(flags & pk.SensorFlag.DRIVE_TRIPPED),
        )

    def _send_command(self, V_m: float, V_p: float, brake: bool, estop: bool = False) -> None:
        self._cmd_seq += 1
        ack = self._last.seq if self._last is not None else 0
        self._send(pk.CommandPacket(self.session, self._cmd_seq, ack, V_m, V_p, self._aim_rad, brake, estop))

    def write(self, V_m: float, V_p: float, brake: bool) -> None:
        if not (math.isfinite(V_m) and math.isfinite(V_p)):
            V_m, V_p, brake = 0.0, 0.0, True  # never put a non-finite value on the wire
        self._send_command(float(V_m), float(V_p), bool(brake))

    def aim_vibrometer(self, theta_rad: float) -> None:
        self._aim_rad = float(theta_rad)

    def emergency_stop(self) -> None:
        if self.sock is None:
            return
        for _ in range(3):  # UDP may drop one; the rig latches the first it gets
            self._send_command(0.0, 0.0, True, estop=True)

    def close(self) -> None:
        if self.sock is None:
            return
        self._send(pk.Bye(self.session))  # if it is lost, the drive's hold timeout brakes
        self.sock.close()
        self.sock = None
