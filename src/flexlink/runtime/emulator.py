"""The HIL plant emulator: a simulated rig behind the UDP protocol, as its own process.

Run it with ``flexlink emulate --port P`` or ``python -m flexlink.runtime.emulator
--port P``; it binds 127.0.0.1 only. It behaves like a rig's front end and drive:

- The plant (``RigPlant``) runs on the emulator's own clock, one sample per tick at
  ``T0 + j Ts`` whether commands come or not; a late tick advances every missed
  sample, so physical time is kept. Each missed sample gets the command that had
  arrived by the tick that ends it, never a later one.
- **Sessions.** Every datagram is authenticated (``packets``: HMAC tag with the
  shared key over both nonces). A valid ``HELLO`` opens a session only when none is
  live and its nonce was never seen before; the rig answers ``WELCOME`` with its own
  nonce. The session is pinned to the HELLO's address and ends by ``BYE`` or after
  ``session_timeout_s`` without a valid packet from its owner. Forged, replayed,
  reordered and foreign datagrams are dropped and counted by reason.
- **Drive** (``drive.Drive``): disarmed until the session owner sends ``ARM``;
  commands outside the rig's bounds, non-finite or older than ``hold_timeout_s`` (by
  the send time of the sample they acknowledge) are refused; the held command expires
  after ``hold_timeout_s`` (watchdog trip). The e-stop (command flag or SIGUSR1, the
  rig's button) latches until SIGUSR2 (the reset at the rig) and a new ``ARM``.
- **Loop modes.** ``HOST``: the host sends a ``COMMAND`` per sample. ``RIG``: the
  controller and its safety supervisor run here every sample (``rig_loop.RigLoop``),
  the host streams ``SETPOINT`` packets (which also keep the session alive) and gets
  a ``SENSORS`` packet every ``decimation`` samples and at every stage change (each
  carries the stages visited and the worst reaction since the previous one).

SIGTERM or SIGINT stops it cleanly; it then prints its own counters.
"""

from __future__ import annotations

import gc
import math
import secrets
import select
import signal
import socket
import sys
import time
from collections import deque
from dataclasses import dataclass

import numpy as np

from flexlink.model.plant import FlexibleLinkPlant
from flexlink.runtime import packets as pk
from flexlink.runtime.addresses import check_loopback
from flexlink.runtime.drive import SAFE, Drive
from flexlink.runtime.emulator_report import TICK_HISTORY, EmulatorReport
from flexlink.runtime.plant import RigPlant
from flexlink.runtime.rig_loop import RigLoop, RigLoopFactory
from flexlink.sim.simulator import SensorModel

NONCE_MEMORY = 4096
MAX_BATCH = 256
"""Datagrams handled per call between tick checks (the kernel drops what a flood sends beyond)."""


@dataclass
class Session:
    session: int
    nonce_c: bytes
    nonce_r: bytes
    address: tuple[str, int]
    mode: pk.LoopMode
    decimation: int
    last_rx_s: float
    last_seq: int = 0
    move: int = 0


class Emulator:
    """The plant emulator server (see the module docstring)."""

    def __init__(
        self,
        plant: FlexibleLinkPlant,
        sample_time_s: float = 1e-3,
        port: int = 0,
        host: str = "127.0.0.1",
        sensors: SensorModel | None = None,
        hold_timeout_s: float = 0.05,
        spin_s: float = 1.5e-4,
        x0: np.ndarray | None = None,
        key: bytes = b"",
        session_timeout_s: float = 1.0,
        rig_loop: RigLoopFactory | None = None,
    ) -> None:
        if not (math.isfinite(session_timeout_s) and session_timeout_s > 0):
            raise ValueError(f"session_timeout_s must be a positive number of seconds, got {session_timeout_s!r}")
        if len(key) < 16:
            raise ValueError("the emulator needs the shared key (flexlink.runtime.keys)")
        self.rig_plant = RigPlant(plant, sample_time_s, sensors, x0)
        self.sample_time_s = self.rig_plant.sample_time_s
        self.drive = Drive(plant.motor.V_m_max, plant.V_p_max, hold_timeout_s)
        self.hold_timeout_s = self.drive.hold_timeout_s
        self.session_timeout_s = float(session_timeout_s)
        self.spin_s = float(spin_s)
        self.key = bytes(key)
        self.rig_loop_factory = rig_loop
        self.loop: RigLoop | None = None
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind((check_loopback(host), int(port)))
        self.sock.setblocking(False)
        self.report = EmulatorReport()
        self.stopping = False
        self.session: Session | None = None
        self._nonces: deque[bytes] = deque(maxlen=NONCE_MEMORY)
        self._nonce_set: set[bytes] = set()
        self._pending: deque[tuple[float, pk.CommandPacket, float]] = deque()
        self._t0 = 0.0
        self._last_cmd_seq = 0
        self._stage = self._fault = self._reaction = 0
        self._theta0 = 0.0  # motor angle when the rig-side loop was armed [rad]
        self._stages_seen = 0  # stages of the rig-side loop since the last telemetry packet (bit mask)
        self._telemetry_k = -1
        self._button_pressed = False
        self._button_reset = False

    @property
    def address(self) -> tuple[str, int]:
        return self.sock.getsockname()

    def close(self) -> None:
        self.sock.close()

    # -- datagrams -------------------------------------------------------------------
    def _receive_all(self) -> None:
        for _ in range(MAX_BATCH):  # bounded: a flood must not starve the plant's ticks
            try:
                data, addr = self.sock.recvfrom(pk.MAX_DATAGRAM)
            except (BlockingIOError, InterruptedError):
                return
            except OSError:
                self.report.rejected["socket_error"] += 1
                return
            self._handle(data, addr, time.monotonic())

    def _reject(self, reason: str) -> None:
        self.report.rejected[reason] += 1

    def _handle(self, data: bytes, addr: tuple[str, int], now: float) -> None:
        s = self.session
        if pk.peek_kind(data) == pk.Kind.HELLO:
            self._hello(data, addr, now)
            return
        if s is None:
            self._reject("no_session")
            return
        if addr != s.address:
            self._reject("source")
            return
        try:
            packet = pk.decode(data, self.key, s.nonce_c, s.nonce_r)
        except pk.PacketError as exc:
            self._reject(exc.reason)
            return
        if packet.session != s.session or isinstance(packet, pk.SensorPacket | pk.Welcome):
            self._reject("session" if packet.session != s.session else "kind")
            return
        if packet.seq <= s.last_seq:
            self._reject("stale")  # replayed or reordered
            return
        s.last_seq, s.last_rx_s = packet.seq, now
        if isinstance(packet, pk.Bye):
            self._end_session()
        elif isinstance(packet, pk.Arm):
            if not packet.arm:
                self.drive.disarm()
            elif self.drive.arm(now) and self.loop is not None:
                self.loop.reset()
                # the controller starts at rest at the angle the motor is at: it works relative to it
                theta_m = self.rig_plant.measure().theta_m
                self._theta0 = theta_m if math.isfinite(theta_m) else 0.0
        elif isinstance(packet, pk.SetPoint):
            if s.mode != pk.LoopMode.RIG:
                self._reject("mode")
            elif packet.move != s.move and self.loop is not None:
                s.move = packet.move
                self.loop.set_reference(packet.reference_rad - self._theta0)
                self.rig_plant.aim_rad = packet.reference_rad
        elif isinstance(packet, pk.CommandPacket):
            self._command(packet, now)

    def _hello(self, data: bytes, addr: tuple[str, int], now: float) -> None:
        try:
            hello = pk.decode(data, self.key)
        except pk.PacketError as exc:
            self._reject(exc.reason)
            return
        s = self.session
        if s is not None and hello.nonce == s.nonce_c and addr == s.address:
            self._welcome(s)  # the owner repeats its HELLO: our WELCOME was lost
            return
        if s is not None:
            self._reject("busy")
            return
        if hello.nonce in self._nonce_set:
            self._reject("replay")
            return
        if hello.mode == pk.LoopMode.RIG and self.rig_loop_factory is None:
            self._reject("mode")
            return
        if len(self._nonces) == self._nonces.maxlen:
            self._nonce_set.discard(self._nonces[0])
        self._nonces.append(hello.nonce)
        self._nonce_set.add(hello.nonce)
        s = Session(hello.session, hello.nonce, secrets.token_bytes(pk.NONCE_SIZE), addr, hello.mode,
                    hello.decimation, now)  # fmt: skip
        self.session = s
        self.drive.disarm()
        self._pending.clear()
        self._last_cmd_seq = 0
        if s.mode == pk.LoopMode.RIG:
            self.loop = self.rig_loop_factory()
        self.report.sessions += 1
        self._welcome(s)

    def _welcome(self, s: Session) -> None:
        name = self.loop.name if self.loop is not None and s.mode == pk.LoopMode.RIG else ""
        welcome = pk.Welcome(s.session, self.sample_time_s, s.nonce_r, int(self.drive.faults), name)
        self._sendto(pk.encode(welcome, self.key, s.nonce_c, s.nonce_r), s.address)

    def _command(self, packet: pk.CommandPacket, now: float) -> None:
        if packet.estop:  # the owner's e-stop works in either loop mode
            self.drive.latch(pk.RigFault.ESTOP)
            return
        if self.session.mode != pk.LoopMode.HOST:
            self._reject("mode")
            return
        reason, data_time = self.drive.check(packet.V_m, packet.V_p, packet.sensor_ack, now)
        if reason:
            self._reject(reason)
            return
        self.report.commands += 1
        self._pending.append((now, packet, data_time))

    def _end_session(self) -> None:
        self.drive.disarm()
        self.session = None
        self.loop = None
        self._pending.clear()

    def _check_session(self, now: float) -> None:
        s = self.session
        if s is not None and now - s.last_rx_s > self.session_timeout_s:
            self.drive.latch(pk.RigFault.WATCHDOG)
            self._end_session()
        if self._button_pressed:
            self._button_pressed = False
            self.drive.latch(pk.RigFault.ESTOP)
        if self._button_reset:
            self._button_reset = False
            self.drive.reset_at_rig()

    def _sendto(self, data: bytes, addr: tuple[str, int]) -> None:
        try:
            self.sock.sendto(data, addr)
        except OSError:
            self.report.rejected["send_error"] += 1

    # -- the drive and the plant ---------------------------------------------------------
    def _advance_one(self, tick_s: float) -> tuple[float, float, bool]:
        """Advance the plant over its current sample; ``tick_s`` is the tick that ends it."""
        rp, drive = self.rig_plant, self.drive
        while self._pending and self._pending[0][0] <= tick_s:
            _, cmd, data_time = self._pending.popleft()
            drive.hold(cmd.V_m, cmd.V_p, cmd.brake, data_time)
            self._last_cmd_seq = cmd.seq
            rp.aim_rad = cmd.aim_rad
        if self.loop is not None and drive.armed:
            m = rp.measure()
            t_k = self._t0 + rp.k * self.sample_time_s
            out = self.loop.step(m._replace(theta_m=m.theta_m - self._theta0), t_k)
            self._stage, self._fault = out.stage, out.fault
            self._reaction = max(self._reaction, out.reaction)  # the worst since the last telemetry packet
            self._stages_seen |= 1 << out.stage
            if out.fault and out.stage == self.loop.fault_stage:
                drive.latch(pk.RigFault.LOOP_FAULT)
            applied = (out.V_m, out.V_p, out.brake) if drive.armed else SAFE
        elif self.loop is not None:
            applied = SAFE
        else:
            applied = drive.applied(tick_s)
        rp.advance(*applied)
        return applied

    def _send_sensors(self, applied: tuple[float, float, bool], stage_changed: bool) -> None:
        s = self.session
        if s is None:
            return
        rp = self.rig_plant
        if s.mode == pk.LoopMode.RIG:
            due = rp.k // s.decimation > self._telemetry_k // s.decimation
            if not (due or stage_changed) or rp.k == self._telemetry_k:
                return
            self._telemetry_k = rp.k
        m = rp.measure()
        t_k = self._t0 + rp.k * self.sample_time_s
        V_m, V_p, brake = applied
        drive = self.drive
        flags = (
            (pk.SensorFlag.THETA_M_VALID if math.isfinite(m.theta_m) else 0)
            | (pk.SensorFlag.GAMMA_COUP_VALID if math.isfinite(m.gamma_coup) else 0)
            | (pk.SensorFlag.V_TIP_VALID if m.v_tip_valid else 0)
            | (pk.SensorFlag.BRAKE_ENGAGED if brake else 0)
            | (pk.SensorFlag.DRIVE_TRIPPED if drive.faults & pk.RigFault.WATCHDOG else 0)
            | (pk.SensorFlag.ESTOP if drive.faults & pk.RigFault.ESTOP else 0)
            | (pk.SensorFlag.ARMED if drive.armed else 0)
        )
        send_time = time.monotonic()
        packet = pk.SensorPacket(
            s.session, rp.k, self.sample_time_s, send_time, m.theta_m, t_k, m.gamma_coup, t_k, m.v_tip, t_k,
            V_m, V_p, math.nan, self._last_cmd_seq if s.mode == pk.LoopMode.HOST else s.last_seq,
            sum(self.report.rejected.values()), int(drive.faults), self._stage, self._stages_seen, self._reaction,
            self._fault, pk.SensorFlag(flags),
        )  # fmt: skip
        self._stages_seen = self._reaction = 0
        drive.sent(rp.k, send_time)
        self._sendto(pk.encode(packet, self.key, s.nonce_c, s.nonce_r), s.address)

    def _wait_for_tick(self, tick_s: float) -> None:
        """Handle datagrams until ``tick_s``: select while there is time, then poll and spin."""
        now = time.monotonic
        while not self.stopping:
            rest = tick_s - now() - self.spin_s
            if rest <= 0:
                break
            try:
                ready, _, _ = select.select([self.sock], [], [], rest)
            except InterruptedError:
                continue
            if ready:
                self._receive_all()
        while now() < tick_s:
            self._receive_all()

    def serve(self, duration_s: float | None = None) -> EmulatorReport:
        """Run until ``stopping`` is set (signal) or for ``duration_s``; return the counters."""
        ts = self.sample_time_s
        rp = self.rig_plant
        gc.collect()
        gc.freeze()  # full collections then skip everything allocated so far (milliseconds otherwise)
        t0 = self._t0 = time.monotonic() + ts
        end = math.inf if duration_s is None else t0 + duration_s
        j = 0
        history = np.zeros(TICK_HISTORY)
        applied = SAFE
        while not self.stopping:
            tick = t0 + j * ts
            if tick > end:
                break
            self._wait_for_tick(tick)
            now = time.monotonic()
            self._check_session(now)
            history[self.report.ticks % TICK_HISTORY] = now - tick
            target = math.floor((now - t0) / ts + 1e-6)
            if target > j + 1:
                self.report.late_ticks += 1
            stage_before = self._stage
            while rp.k < target:
                applied = self._advance_one(t0 + (rp.k + 1) * ts)
            self._send_sensors(applied, self._stage != stage_before)
            self.report.ticks += 1
            j = target + 1
        self.report.trips = self.drive.trips
        self.report.final_outputs = rp.outputs()
        self.report.tick_lateness_s = history[: min(self.report.ticks, TICK_HISTORY)].copy()
        return self.report

    def press_estop(self) -> None:
        """The rig's e-stop button (safe to call from a signal handler)."""
        self._button_pressed = True

    def reset_at_rig(self) -> None:
        """The rig's reset button: clears a latched e-stop or rig fault; an ARM must follow."""
        self._button_reset = True

    def install_signal_handlers(self) -> None:
        """SIGTERM/SIGINT stop ``serve``; SIGUSR1 presses the e-stop, SIGUSR2 is the reset at the rig."""

        def stop(signum: int, frame: object) -> None:
            self.stopping = True

        signal.signal(signal.SIGTERM, stop)
        signal.signal(signal.SIGINT, stop)
        signal.signal(signal.SIGUSR1, lambda signum, frame: self.press_estop())
        signal.signal(signal.SIGUSR2, lambda signum, frame: self.reset_at_rig())


def main(argv: list[str] | None = None) -> int:
    """``python -m flexlink.runtime.emulator --port P [...]`` (same options as ``flexlink emulate``)."""
    import argparse

    from flexlink.runtime.commands import add_emulate_arguments, run_emulate, run_parsed

    parser = argparse.ArgumentParser(prog="python -m flexlink.runtime.emulator", description=__doc__.split("\n")[0])
    add_emulate_arguments(parser)
    return run_parsed(parser, run_emulate, argv)


if __name__ == "__main__":
    sys.exit(main())
