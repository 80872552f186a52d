"""The real-time loop: one controller cycle per sample, on absolute deadlines.

Cycle ``k`` has the deadline ``t0 + k Ts`` (``t0`` from ``Rig.start``). The loop sleeps
until just before it and spins to it (``timing.RealTimeClock``), then: set-points
due, ``rig.read``, ``controller.step``, ``rig.write``. Lateness is the wake-up time
minus the deadline; execution time is read + step + write. The log row, the live
status line and the periodic log flush come after the write, in the cycle's slack.

Overrun policy (a cycle *overruns* when its command is written after the next
deadline); the next cycle gets ``overrun=True`` so that the controller's safety
reaction applies:

- ``skip`` (default): the deadlines already missed are dropped; the loop runs the
  most recent passed deadline at once and keeps to the ``t0 + k Ts`` grid
  afterwards. The plant does not wait (a ``SimRig`` advances with the held command).
  The controller's discrete state is still advanced over the skipped samples on the
  last readings (``advance_missed``, no command sent), so the integrators keep time.
- ``catch-up``: every missed deadline still gets its cycle, back to back, until the
  loop is on time again (keeps the sample count; each late cycle reads the newest
  sensors).
- ``fault``: as ``skip``, and the controller latches an overrun fault (safe state).

A latched fault (stage ``FAULT``) ends the run after ``fault_hold_s`` of safe
commands. Whatever ends the run (its duration, a fault, Ctrl-C, an exception), the
last command written is the safe one (motor off, brake on, PEA off) and the rig is
closed.
"""

from __future__ import annotations

import gc
import math
import time
from dataclasses import dataclass, field
from enum import StrEnum
from typing import TYPE_CHECKING

import numpy as np

from flexlink.control.safety_policy import Reaction
from flexlink.control.supervisor import Stage
from flexlink.runtime.adapters import SAFE_BRAKE, CycleController, SAFE_V_m, SAFE_V_p
from flexlink.runtime.rig import Rig
from flexlink.runtime.status import StatusLine
from flexlink.runtime.timing import RealTimeClock, TimingStats, VirtualClock
from flexlink.sim.simulator import SetPoints, normalise_setpoints

if TYPE_CHECKING:  # pyarrow is needed only when there is a log
    from flexlink.runtime.log import ExperimentLog


class OverrunPolicy(StrEnum):
    SKIP = "skip"
    CATCH_UP = "catch-up"
    FAULT = "fault"


LOG_COLUMNS: list[tuple[str, type]] = [
    ("row", np.int64),
    ("cycle", np.int64),
    ("t_s", np.float64),
    ("lateness_s", np.float64),
    ("exec_s", np.float64),
    ("overrun", np.bool_),
    ("skipped", np.int64),
    ("rig_seq", np.int64),
    ("fresh", np.bool_),
    ("lost", np.int64),
    ("theta_m_rad", np.float64),
    ("theta_m_valid", np.bool_),
    ("theta_m_age_s", np.float64),
    ("gamma_coup_N_m", np.float64),
    ("gamma_coup_valid", np.bool_),
    ("gamma_coup_age_s", np.float64),
    ("v_tip_m_s", np.float64),
    ("v_tip_valid", np.bool_),
    ("v_tip_age_s", np.float64),
    ("estop", np.bool_),
    ("drive_tripped", np.bool_),
    ("reference_rad", np.float64),
    ("V_m", np.float64),
    ("V_p", np.float64),
    ("brake", np.bool_),
    ("stage", np.int8),
    ("fault", np.int16),
    ("reaction", np.int8),
]
"""One row per cycle. ``t_s`` is the deadline relative to ``t0``; ages are ``now - sample time``;
``fault`` and ``reaction`` are the safety supervisor's code and reaction of the cycle."""


@dataclass
class LoopReport:
    """What a run did: timing, stages, faults and the rig's link quality."""

    stats: TimingStats
    rig: str
    sample_time_s: float
    duration_s: float
    stages: list[int] = field(default_factory=list)
    """Stages in the order they were entered (``Stage`` values)."""
    switch_time_s: float = math.nan
    fault: int = 0
    """The fault code that latched the run into ``FAULT`` (0: none)."""
    fault_name: str = "none"
    events: dict[str, int] = field(default_factory=dict)
    """Cycles in which the safety supervisor reported each fault code (tolerated ones included)."""
    interrupted: bool = False
    final_theta_m_rad: float = math.nan
    final_v_tip_m_s: float = math.nan
    lost_samples: int = 0
    stale_reads: int = 0
    safe_stops: int = 0
    """Safe stops (a move aborted, the rig braked): the run did not do what was asked."""
    controller: str = ""
    """The controller that ran (file and model name)."""
    host_rejected: dict[str, int] = field(default_factory=dict)
    """Datagrams this side rejected, by reason (UDP rigs)."""
    rig_rejected: int = -1
    """Datagrams the rig rejected (its own counter; -1: the rig does not report one)."""
    readback_mismatches: int = -1
    """Samples whose applied voltages differed from the command sent (-1: no readback)."""

    def summary(self) -> dict[str, object]:
        return {
            "timing": self.stats.as_dict(),
            "rig": self.rig,
            "sample_time_s": self.sample_time_s,
            "duration_s": self.duration_s,
            "stages": [Stage(s).name for s in self.stages],
            "switch_time_s": self.switch_time_s,
            "fault": self.fault,
            "fault_name": self.fault_name,
            "events": self.events,
            "interrupted": self.interrupted,
            "final_theta_m_rad": self.final_theta_m_rad,
            "final_v_tip_m_s": self.final_v_tip_m_s,
            "lost_samples": self.lost_samples,
            "stale_reads": self.stale_reads,
            "safe_stops": self.safe_stops,
            "controller": self.controller,
            "host_rejected": self.host_rejected,
            "rig_rejected": self.rig_rejected,
            "readback_mismatches": self.readback_mismatches,
        }

    def format(self) -> str:
        stages = " -> ".join(Stage(s).name for s in self.stages) or "none"
        switch = self.switch_time_s
        lines = [
            f"rig {self.rig} (host-side loop{', controller ' + self.controller if self.controller else ''}): "
            f"{self.duration_s:.3f} s at {1 / self.sample_time_s:g} Hz",
            f"stages: {stages}" + (f" (switch at {switch:.3f} s)" if math.isfinite(switch) else ""),
            f"final theta_m {self.final_theta_m_rad:.5f} rad, v_tip {self.final_v_tip_m_s:.2e} m/s",
            f"rig samples lost {self.lost_samples}, stale reads {self.stale_reads}",
            "rejected datagrams: host "
            + (", ".join(f"{k} {v}" for k, v in sorted(self.host_rejected.items())) or "none")
            + (f"; rig {self.rig_rejected}" if self.rig_rejected >= 0 else ""),
            "safety events (cycles): " + (", ".join(f"{k} {v}" for k, v in sorted(self.events.items())) or "none"),
            self.stats.format(),
        ]
        if self.readback_mismatches >= 0:
            lines.append(f"applied-voltage readback mismatches {self.readback_mismatches}")
        if self.fault:
            lines.append(f"FAULT {self.fault} ({self.fault_name}): the rig was left in its safe state")
        if self.safe_stops:
            lines.append(f"{self.safe_stops} safe stop(s): a move was aborted and the rig braked")
        if self.interrupted:
            lines.append("interrupted: the rig was left in its safe state")
        return "\n".join(lines)


def run_loop(
    rig: Rig,
    controller: CycleController,
    setpoints: SetPoints,
    duration_s: float,
    clock: RealTimeClock | VirtualClock | None = None,
    policy: OverrunPolicy | str = OverrunPolicy.SKIP,
    log: ExperimentLog | None = None,
    status: StatusLine | None = None,
    fault_hold_s: float = 0.1,
    label: str = "",
) -> LoopReport:
    """Run ``controller`` against ``rig`` for ``duration_s`` (see the module docstring)."""
    if not (math.isfinite(duration_s) and duration_s > 0):
        raise ValueError(f"duration_s must be a positive number of seconds, got {duration_s!r}")
    policy = OverrunPolicy(policy)
    ts = controller.sample_time_s
    if not math.isclose(rig.sample_time_s, ts, rel_tol=1e-9):
        raise ValueError(f"rig sample time {rig.sample_time_s} s differs from the controller's {ts} s")
    sps = normalise_setpoints(setpoints)
    clock = clock if clock is not None else RealTimeClock()
    n_cycles = round(duration_s / ts)
    lateness = np.zeros(n_cycles)
    exec_time = np.zeros(n_cycles)
    report = LoopReport(TimingStats.from_samples(lateness[:0], exec_time[:0], 0, 0), rig.describe(), ts, duration_s)
    report.controller = label
    monotonic = time.monotonic
    row = 0
    overruns = skipped_total = 0
    fault_cycles = 0
    events: dict[int, int] = {}
    fault_limit = max(1, round(fault_hold_s / ts))
    gc_enabled = gc.isenabled()
    gc.collect()
    gc.freeze()  # a full collection takes milliseconds: none during the run
    gc.disable()
    started = False
    try:
        t0 = rig.start(clock.now())
        started = True
        k = 0
        next_sp = 0
        reference = sps[0][1]
        late_flag = False
        skipped = 0
        while k < n_cycles:
            deadline = t0 + k * ts
            t_wake = clock.wait_until(deadline)
            c_start = monotonic()
            t_rel = k * ts
            while next_sp < len(sps) and sps[next_sp][0] <= t_rel + 1e-12:
                reference = sps[next_sp][1]
                controller.set_reference(reference)
                rig.aim_vibrometer(reference)
                next_sp += 1
            sample = rig.read(t_wake)
            out = controller.step(sample, t_wake, late_flag)
            rig.write(out.V_m, out.V_p, out.brake)
            c_end = monotonic()
            t_done = clock.now()
            late = t_wake - deadline
            lateness[row] = late
            exec_time[row] = c_end - c_start
            overran = t_done > deadline + ts
            if not report.stages or report.stages[-1] != out.stage:
                report.stages.append(out.stage)
                if out.stage == Stage.BRAKE and not math.isfinite(report.switch_time_s):
                    report.switch_time_s = t_rel
            if log is not None:
                log.append((
                    row, k, t_rel, late, c_end - c_start, overran, skipped, sample.seq, sample.fresh, sample.lost,
                    sample.theta_m.value, sample.theta_m.valid, t_wake - sample.theta_m.time_s,
                    sample.gamma_coup.value, sample.gamma_coup.valid, t_wake - sample.gamma_coup.time_s,
                    sample.v_tip.value, sample.v_tip.valid, t_wake - sample.v_tip.time_s,
                    sample.estop, sample.drive_tripped, reference, out.V_m, out.V_p, out.brake, out.stage, out.fault,
                    out.reaction,
                ))  # fmt: skip
            report.lost_samples += sample.lost
            report.stale_reads += not sample.fresh
            report.final_theta_m_rad, report.final_v_tip_m_s = sample.theta_m.value, sample.v_tip.value
            if out.fault:
                events[out.fault] = events.get(out.fault, 0) + 1
            if out.reaction == Reaction.SAFE_STOP:
                report.safe_stops += 1
            row += 1
            skipped = 0
            late_flag = overran
            if overran:
                overruns += 1
                if policy == OverrunPolicy.FAULT:
                    controller.trip()
                if policy != OverrunPolicy.CATCH_UP:
                    k_now = math.floor((t_done - t0) / ts)
                    skipped = max(0, k_now - k - 1)
                    skipped_total += skipped
                    k += skipped
                    controller.advance_missed(skipped)
            k += 1
            if out.stage == Stage.FAULT:
                if not fault_cycles:
                    report.fault = out.fault
                fault_cycles += 1
                if fault_cycles >= fault_limit:
                    break
            if log is not None:
                log.maybe_flush(t_done)
            if status is not None and status.due(t_done):
                status.show(
                    t_done,
                    f"t {t_rel:7.3f} s  {Stage(out.stage).name:<6}  v_tip {sample.v_tip.value:+.2e} m/s  "
                    f"late {late * 1e6:6.1f} us  overruns {overruns}",
                )
    except KeyboardInterrupt:
        report.interrupted = True
    finally:
        if started:
            rig.write(SAFE_V_m, SAFE_V_p, SAFE_BRAKE)
            rig.close()
        gc.unfreeze()
        if gc_enabled:
            gc.enable()
        if status is not None:
            status.finish()
    report.stats = TimingStats.from_samples(lateness[:row], exec_time[:row], overruns, skipped_total)
    report.events = {controller.fault_name(code): n for code, n in sorted(events.items())}
    report.host_rejected = dict(getattr(rig, "rejected", {}))
    report.rig_rejected = int(getattr(rig, "rig_rejected", -1))
    report.readback_mismatches = int(getattr(rig, "readback_mismatches", -1))
    if report.fault:
        report.fault_name = controller.fault_name(report.fault)
    if log is not None:
        log.close(report.summary())
    return report
