"""The host's side of the rig-side loop: stream set-points, arm, disarm, log telemetry.

``run_remote`` opens a ``LoopMode.RIG`` session (``udp_rig.UdpSession.connect``: the
rig arms its own controller), then until ``duration_s`` has passed on our clock:

- sends a ``SETPOINT`` packet every ``heartbeat_s`` (the current set-point and its move
  number; the rig starts a move when the number changes). These packets also keep
  the session alive: a host that stalls longer than the rig's session timeout gets
  its move stopped safely by the rig, a shorter stall costs only telemetry;
- receives the rig's telemetry (one SENSORS packet every ``decimation`` samples and
  at every stage change), logs each packet as a row and follows the stages.

A latched fault at the rig (its safety supervisor, e-stop, watchdog) ends the run
after ``fault_hold_s``. Whatever ends the run, the host sends ``ARM`` off and ``BYE``.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import numpy as np

from flexlink.control.safety_policy import FaultCode, Reaction
from flexlink.control.supervisor import Stage
from flexlink.runtime import packets as pk
from flexlink.runtime.status import StatusLine
from flexlink.runtime.udp_rig import UdpSession
from flexlink.sim.simulator import SetPoints, normalise_setpoints

if TYPE_CHECKING:
    from flexlink.runtime.log import ExperimentLog

REMOTE_LOG_COLUMNS: list[tuple[str, type]] = [
    ("row", np.int64),
    ("rig_seq", np.int64),
    ("t_s", np.float64),
    ("arrival_s", np.float64),
    ("theta_m_rad", np.float64),
    ("gamma_coup_N_m", np.float64),
    ("v_tip_m_s", np.float64),
    ("v_tip_valid", np.bool_),
    ("V_m_applied", np.float64),
    ("V_p_applied", np.float64),
    ("brake", np.bool_),
    ("armed", np.bool_),
    ("stage", np.int8),
    ("fault", np.int16),
    ("reaction", np.int8),
    ("rig_fault", np.int64),
    ("reference_rad", np.float64),
]
"""One row per telemetry packet. ``t_s`` is the rig's sample time since the session's
first packet; ``arrival_s`` our clock since the same packet."""


@dataclass
class RemoteReport:
    rig: str
    controller: str
    sample_time_s: float
    duration_s: float
    decimation: int
    stages: list[int] = field(default_factory=list)
    moves: int = 0
    moves_completed: int = 0
    """Moves that went through stage 1, the brake and stage 2 to done."""
    fault: int = 0
    fault_name: str = "none"
    rig_fault: int = 0
    safe_stops: int = 0
    telemetry_received: int = 0
    telemetry_expected: int = 0
    host_rejected: dict[str, int] = field(default_factory=dict)
    rig_rejected: int = 0
    interrupted: bool = False
    final_theta_m_rad: float = math.nan
    final_v_tip_m_s: float = math.nan
    rig_silent: bool = False
    """No telemetry for ``silence_s``: the rig stopped, rebooted or the link broke."""
    max_gap_s: float = 0.0
    """Longest time between two telemetry packets on our clock."""

    @property
    def telemetry_loss(self) -> float:
        e = self.telemetry_expected
        return max(0.0, 1.0 - self.telemetry_received / e) if e else 0.0

    @property
    def ok(self) -> bool:
        return not (self.fault or self.rig_fault or self.safe_stops or self.interrupted or self.rig_silent) and (
            self.moves_completed == self.moves
        )

    def summary(self) -> dict[str, object]:
        return {
            "rig": self.rig, "controller": self.controller, "loop": "rig", "sample_time_s": self.sample_time_s,
            "duration_s": self.duration_s, "stages": [Stage(s).name for s in self.stages], "moves": self.moves,
            "moves_completed": self.moves_completed, "fault": self.fault, "fault_name": self.fault_name,
            "rig_fault": self.rig_fault, "safe_stops": self.safe_stops, "telemetry_loss": self.telemetry_loss,
            "host_rejected": self.host_rejected, "rig_rejected": self.rig_rejected, "interrupted": self.interrupted,
            "max_gap_s": self.max_gap_s, "rig_silent": self.rig_silent,
        }  # fmt: skip

    def format(self) -> str:
        stages = " -> ".join(Stage(s).name for s in self.stages) or "none"
        host_rej = ", ".join(f"{k} {v}" for k, v in sorted(self.host_rejected.items())) or "none"
        faults = ", ".join(f.name.lower() for f in pk.RigFault if self.rig_fault & f) or "none"
        lines = [
            f"rig {self.rig} (rig-side loop, controller {self.controller or '?'}): {self.duration_s:.3f} s "
            f"at {1 / self.sample_time_s:g} Hz",
            f"stages: {stages}",
            f"moves completed {self.moves_completed} of {self.moves} (stage 1, brake, stage 2, done)",
            f"final theta_m {self.final_theta_m_rad:.5f} rad, v_tip {self.final_v_tip_m_s:.2e} m/s",
            f"telemetry: {self.telemetry_received} packets (1 in {self.decimation} samples), "
            f"loss {100 * self.telemetry_loss:.1f} %, longest gap {self.max_gap_s * 1e3:.1f} ms",
            f"rejected datagrams: host {host_rej}; rig {self.rig_rejected}",
            f"rig latched faults: {faults}",
        ]
        if self.fault:
            lines.append(f"FAULT {self.fault} ({self.fault_name}) at the rig: the rig is in its safe state")
        if self.safe_stops:
            lines.append(f"{self.safe_stops} safe stop(s): a move was aborted, the rig braked")
        if self.rig_silent:
            lines.append("the rig went silent (stopped, rebooted or the link broke): run aborted")
        if self.interrupted:
            lines.append("interrupted: the rig was disarmed")
        return "\n".join(lines)


class _Moves:
    """Counts completed moves from the sequence of stages."""

    def __init__(self) -> None:
        self.seen: set[int] = set()
        self.completed = 0

    def stage(self, stage: int) -> None:
        if stage == Stage.STAGE1:
            self.seen = {Stage.STAGE1}
        elif stage in (Stage.BRAKE, Stage.STAGE2):
            self.seen.add(stage)
        elif stage == Stage.DONE:
            if {Stage.STAGE1, Stage.BRAKE, Stage.STAGE2} <= self.seen:
                self.completed += 1
            self.seen = set()


def _visited(p: pk.SensorPacket, previous: int) -> list[int]:
    """Stages entered since the previous telemetry packet, in lifecycle order, the current one last.

    A stage shorter than the telemetry interval (the brake, when the rig is late) shows
    only in ``stages_seen``. A stage below the previous one belongs to a new move.
    """
    seen = [s for s in Stage if p.stages_seen >> s & 1 and s not in (previous, p.stage)]
    order = [int(s) for s in seen if s > previous] + [int(s) for s in seen if s < previous]
    if p.stage != previous or order:
        order.append(int(p.stage))
    return order


def run_remote(
    link: UdpSession,
    sample_time_s: float,
    setpoints: SetPoints,
    duration_s: float,
    log: ExperimentLog | None = None,
    status: StatusLine | None = None,
    decimation: int = 10,
    heartbeat_s: float = 0.02,
    connect_timeout_s: float = 2.0,
    fault_hold_s: float = 0.1,
    silence_s: float = 1.0,
) -> RemoteReport:
    """Drive the rig-side loop over ``link`` for ``duration_s`` (see the module docstring)."""
    if not (math.isfinite(duration_s) and duration_s > 0):
        raise ValueError(f"duration_s must be a positive number of seconds, got {duration_s!r}")
    sps = normalise_setpoints(setpoints)
    where = f"udp://{link.address[0]}:{link.address[1]}"
    link.open()
    try:
        first = link.connect(sample_time_s, pk.LoopMode.RIG, decimation, connect_timeout_s)
    except ConnectionError:
        link.close()
        raise
    welcome = link.welcome
    report = RemoteReport(where, welcome.controller_name, welcome.sample_time_s, duration_s, decimation)
    if not math.isclose(welcome.sample_time_s, sample_time_s, rel_tol=1e-9):
        link.close()
        raise ValueError(f"the rig samples every {welcome.sample_time_s} s, the host expects {sample_time_s} s")
    moves = _Moves()
    t_start = time.monotonic()
    seq0, rig_t0 = first.seq, first.theta_m_time_s
    next_sp, move, reference = 0, 0, math.nan
    next_beat = t_start
    last_arrival = t_start
    fault_since = math.inf
    row = 0
    last = first
    try:
        while True:
            now = time.monotonic()
            t_rel = now - t_start
            if t_rel >= duration_s or now - fault_since >= fault_hold_s:
                break
            if now - last_arrival > silence_s:  # the rig died, rebooted or lost its link
                report.rig_silent = True
                break
            while next_sp < len(sps) and sps[next_sp][0] <= t_rel:
                reference, move = sps[next_sp][1], move + 1
                next_sp += 1
                next_beat = now
            if now >= next_beat and math.isfinite(reference):
                link.send(pk.SetPoint(link.session, link.next_seq(), reference, move))
                next_beat = now + heartbeat_s
            link.wait_readable(min(next_beat - now, heartbeat_s))
            for arrival, p in link.drain():
                report.max_gap_s = max(report.max_gap_s, arrival - last_arrival)
                last_arrival, last = arrival, p
                report.telemetry_received += 1
                for stage in _visited(p, report.stages[-1] if report.stages else -1):
                    report.stages.append(stage)
                    moves.stage(stage)
                if p.reaction == Reaction.SAFE_STOP:
                    report.safe_stops += 1
                armed = bool(p.flags & pk.SensorFlag.ARMED)
                if (p.stage == Stage.FAULT or p.rig_fault or not armed) and not math.isfinite(fault_since):
                    fault_since = arrival
                    report.fault = p.fault if p.stage == Stage.FAULT else 0
                    report.rig_fault = p.rig_fault | (0 if armed else pk.RigFault.WATCHDOG)
                if log is not None:
                    log.append((
                        row, p.seq, p.theta_m_time_s - rig_t0, arrival - t_start, p.theta_m, p.gamma_coup, p.v_tip,
                        bool(p.flags & pk.SensorFlag.V_TIP_VALID), p.V_m_applied, p.V_p_applied,
                        bool(p.flags & pk.SensorFlag.BRAKE_ENGAGED), armed, p.stage, p.fault, p.reaction,
                        p.rig_fault, reference,
                    ))  # fmt: skip
                row += 1
            if log is not None:
                log.maybe_flush(now)
            if status is not None and status.due(now):
                status.show(
                    now, f"t {t_rel:7.3f} s  {Stage(last.stage).name:<6}  v_tip {last.v_tip:+.2e} m/s  "
                    f"moves {moves.completed}/{move}",
                )  # fmt: skip
    except KeyboardInterrupt:
        report.interrupted = True
    finally:
        if link.sock is not None:
            link.send(pk.Arm(link.session, link.next_seq(), False))
        link.close()
        if status is not None:
            status.finish()
    report.moves = move
    report.moves_completed = moves.completed
    report.telemetry_expected = max(report.telemetry_received, (last.seq - seq0) // decimation + 1)
    report.final_theta_m_rad, report.final_v_tip_m_s = last.theta_m, last.v_tip
    report.host_rejected = dict(link.rejected)
    report.rig_rejected = last.rejected
    if report.fault:
        try:
            report.fault_name = FaultCode(report.fault).name.lower()
        except ValueError:
            report.fault_name = str(report.fault)
    if log is not None:
        log.close(report.summary())
    return report
