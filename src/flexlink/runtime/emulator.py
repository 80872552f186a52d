"""The HIL plant emulator: a simulated rig behind the UDP protocol, as its own process.

Run it with ``flexlink emulate --port P`` or ``python -m flexlink.runtime.emulator
--port P``; it binds 127.0.0.1 only. It behaves like a rig's drive electronics:

- The plant (``RigPlant``) runs on the emulator's own clock, one sample per tick at
  ``T0 + j Ts`` whether commands come or not; a late tick advances every missed
  sample, so physical time is kept. After each tick it sends the ``SENSORS`` packet of
  that sample to the client of the current session.
- A ``HELLO`` opens a session (and clears a latched timeout brake or e-stop). Each
  valid ``COMMAND`` of the session is held: the tick that follows applies it over the
  sample that just ended (a command that misses a tick counts from the next one).
- The last command is held while packets stop, for ``hold_timeout_s``; then the drive
  trips: motor off, brake on, PEA off, latched until the next ``HELLO``. ``BYE`` and an
  e-stop command (or SIGUSR1, the rig's e-stop button) do the same at once.
- Every datagram that is not a valid version-1 packet of the session (garbage, bad
  checksum, unknown version or kind, wrong size, non-finite values, stale sequence
  number, other session) is dropped and counted by reason; nothing a client sends can
  stop the emulator.

SIGTERM or SIGINT stops it cleanly; it then prints its own counters.
"""

from __future__ import annotations

import gc
import math
import select
import signal
import socket
import sys
import time
from collections import Counter
from dataclasses import dataclass, field

import numpy as np

from flexlink.model.plant import FlexibleLinkPlant
from flexlink.runtime import packets as pk
from flexlink.runtime.addresses import check_loopback
from flexlink.runtime.plant import RigPlant
from flexlink.sim.simulator import SensorModel

SAFE_COMMAND = (0.0, 0.0, True)
TICK_HISTORY = 1 << 20


@dataclass
class EmulatorReport:
    ticks: int = 0
    late_ticks: int = 0
    """Ticks that found the emulator more than one sample late (it advanced the missed samples)."""
    sessions: int = 0
    commands: int = 0
    trips: int = 0
    rejected: Counter = field(default_factory=Counter)
    final_outputs: tuple[float, float, float, float] = (math.nan,) * 4
    tick_lateness_s: np.ndarray = field(default_factory=lambda: np.zeros(0))
    """Lateness of the last ticks (at most ``TICK_HISTORY``), for the timing report."""

    def format(self) -> str:
        theta_m, _, theta_t, v_tip = self.final_outputs
        rejected = ", ".join(f"{k} {v}" for k, v in sorted(self.rejected.items())) or "none"
        lat = self.tick_lateness_s * 1e6
        timing = (
            f"tick lateness median {np.median(lat):.1f} us, p99 {np.percentile(lat, 99):.1f} us, max {lat.max():.1f} us"
            if lat.size
            else "no ticks"
        )
        return (
            f"emulator: {timing}\n"
            f"emulator: {self.ticks} ticks ({self.late_ticks} late), {self.sessions} sessions, "
            f"{self.commands} commands, {self.trips} drive trips\n"
            f"emulator: rejected datagrams: {rejected}\n"
            f"emulator: final theta_m {theta_m:.5f} rad, theta_t {theta_t:.5f} rad, v_tip {v_tip:.2e} m/s"
        )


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
    ) -> None:
        if not (math.isfinite(hold_timeout_s) and hold_timeout_s > 0):
            raise ValueError(f"hold_timeout_s must be a positive number of seconds, got {hold_timeout_s!r}")
        self.rig_plant = RigPlant(plant, sample_time_s, sensors, x0)
        self.sample_time_s = self.rig_plant.sample_time_s
        self.hold_timeout_s = float(hold_timeout_s)
        self.spin_s = float(spin_s)
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind((check_loopback(host), int(port)))
        self.sock.setblocking(False)
        self.report = EmulatorReport()
        self.stopping = False
        self._client: tuple[str, int] | None = None
        self._session: int | None = None
        self._last_cmd_seq = 0
        self._last_cmd_time = -math.inf
        self._held = SAFE_COMMAND
        self._tripped = True
        self._estop = False

    @property
    def address(self) -> tuple[str, int]:
        return self.sock.getsockname()

    def close(self) -> None:
        self.sock.close()

    # -- datagrams -------------------------------------------------------------------
    def _receive_all(self) -> None:
        while True:
            try:
                data, addr = self.sock.recvfrom(pk.MAX_DATAGRAM)
            except (BlockingIOError, InterruptedError):
                return
            except OSError:
                self.report.rejected["socket_error"] += 1
                return
            self._handle(data, addr, time.monotonic())

    def _handle(self, data: bytes, addr: tuple[str, int], now: float) -> None:
        try:
            packet = pk.decode(data)
        except pk.PacketError as exc:
            self.report.rejected[exc.reason] += 1
            return
        if isinstance(packet, pk.Hello):
            self._client, self._session = addr, packet.session
            self._last_cmd_seq, self._last_cmd_time = 0, now
            self._held, self._tripped, self._estop = SAFE_COMMAND, False, False
            self.report.sessions += 1
            return
        if packet.session != self._session or addr != self._client:
            self.report.rejected["session"] += 1
            return
        if isinstance(packet, pk.Bye):
            self._trip()
            self._client = self._session = None
            return
        if not isinstance(packet, pk.CommandPacket):
            self.report.rejected["kind"] += 1
            return
        if packet.seq <= self._last_cmd_seq:
            self.report.rejected["stale"] += 1
            return
        self._last_cmd_seq, self._last_cmd_time = packet.seq, now
        self.report.commands += 1
        if packet.estop:
            self._estop = True
        if not (self._tripped or self._estop):
            self._held = (packet.V_m, packet.V_p, packet.brake)
            self.rig_plant.aim_rad = packet.aim_rad

    def _trip(self) -> None:
        if not self._tripped:
            self.report.trips += 1
        self._tripped = True
        self._held = SAFE_COMMAND

    # -- the drive and the plant ---------------------------------------------------------
    def _applied(self, now: float) -> tuple[float, float, bool]:
        if self._estop:
            return SAFE_COMMAND
        if not self._tripped and now - self._last_cmd_time > self.hold_timeout_s:
            self._trip()
        return SAFE_COMMAND if self._tripped else self._held

    def _send_sensors(self, t0: float) -> None:
        if self._client is None:
            return
        rp = self.rig_plant
        m = rp.measure()
        t_k = t0 + rp.k * self.sample_time_s
        V_m, V_p, brake = SAFE_COMMAND if (self._tripped or self._estop) else self._held
        flags = (
            (pk.SensorFlag.THETA_M_VALID if math.isfinite(m.theta_m) else 0)
            | (pk.SensorFlag.GAMMA_COUP_VALID if math.isfinite(m.gamma_coup) else 0)
            | (pk.SensorFlag.V_TIP_VALID if m.v_tip_valid else 0)
            | (pk.SensorFlag.BRAKE_ENGAGED if brake else 0)
            | (pk.SensorFlag.DRIVE_TRIPPED if self._tripped else 0)
            | (pk.SensorFlag.ESTOP if self._estop else 0)
        )
        packet = pk.SensorPacket(
            session=self._session or 0,
            seq=rp.k,
            sample_time_s=self.sample_time_s,
            send_time_s=time.monotonic(),
            theta_m=m.theta_m,
            theta_m_time_s=t_k,
            gamma_coup=m.gamma_coup,
            gamma_coup_time_s=t_k,
            v_tip=m.v_tip,
            v_tip_time_s=t_k,
            V_m_applied=V_m,
            V_p_applied=V_p,
            command_seq=self._last_cmd_seq,
            rejected=sum(self.report.rejected.values()),
            flags=pk.SensorFlag(flags),
        )
        try:
            self.sock.sendto(pk.encode(packet), self._client)
        except OSError:
            self.report.rejected["send_error"] += 1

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
        t0 = time.monotonic() + ts
        end = math.inf if duration_s is None else t0 + duration_s
        j = 0
        history = np.zeros(TICK_HISTORY)
        while not self.stopping:
            tick = t0 + j * ts
            if tick > end:
                break
            self._wait_for_tick(tick)
            now = time.monotonic()
            history[self.report.ticks % TICK_HISTORY] = now - tick
            target = math.floor((now - t0) / ts + 1e-6)
            if target > j + 1:
                self.report.late_ticks += 1
            while rp.k < target:
                rp.advance(*self._applied(now))
            self._send_sensors(t0)
            self.report.ticks += 1
            j = target + 1
        self.report.final_outputs = rp.outputs()
        self.report.tick_lateness_s = history[: min(self.report.ticks, TICK_HISTORY)].copy()
        return self.report

    def install_signal_handlers(self) -> None:
        """SIGTERM/SIGINT stop ``serve``; SIGUSR1 presses the rig's e-stop button."""

        def stop(signum: int, frame: object) -> None:
            self.stopping = True

        def button(signum: int, frame: object) -> None:
            self._estop = True

        signal.signal(signal.SIGTERM, stop)
        signal.signal(signal.SIGINT, stop)
        signal.signal(signal.SIGUSR1, button)


def main(argv: list[str] | None = None) -> int:
    """``python -m flexlink.runtime.emulator --port P [...]`` (same options as ``flexlink emulate``)."""
    import argparse

    from flexlink.runtime.commands import add_emulate_arguments, run_emulate, run_parsed

    parser = argparse.ArgumentParser(prog="python -m flexlink.runtime.emulator", description=__doc__.split("\n")[0])
    add_emulate_arguments(parser)
    return run_parsed(parser, run_emulate, argv)


if __name__ == "__main__":
    sys.exit(main())
