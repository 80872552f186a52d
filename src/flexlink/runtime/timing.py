"""Clocks for the real-time loop and the statistics of its timing.

``RealTimeClock.wait_until`` is the absolute-deadline wait: sleep until ``spin_s``
before the deadline (the OS wakes us up late by tens of microseconds), then spin on
``time.monotonic`` until the deadline. ``VirtualClock`` jumps to the deadline at once:
the same loop then runs as fast as possible.
"""

from __future__ import annotations

import ctypes
import ctypes.util
import math
import os
import sys
import time
from dataclasses import asdict, dataclass

import numpy as np

_PR_SET_TIMERSLACK = 29


def reduce_timer_slack(slack_ns: int = 1000) -> bool:
    """Ask Linux for ``slack_ns`` of timer slack (default 50 us) so sleeps end closer to their time."""
    if not sys.platform.startswith("linux"):
        return False
    try:
        libc = ctypes.CDLL(ctypes.util.find_library("c") or "libc.so.6", use_errno=True)
        return libc.prctl(_PR_SET_TIMERSLACK, ctypes.c_ulong(slack_ns), 0, 0, 0) == 0
    except (OSError, AttributeError):
        return False


def set_realtime_priority(priority: int) -> None:
    """Run this process under ``SCHED_FIFO`` at ``priority`` (1-99); 0 leaves the scheduler alone.

    Linux throttles real-time tasks to 95 % of each second (``sched_rt_runtime_us``), so a
    spinning loop cannot lock a core up completely.
    """
    if priority == 0:
        return
    if not 1 <= priority <= 99:
        raise ValueError(f"rt priority must be between 1 and 99 (0: off), got {priority}")
    try:
        os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(priority))
    except (AttributeError, PermissionError, OSError) as exc:
        raise ValueError(f"cannot set real-time priority {priority} ({exc}): it needs CAP_SYS_NICE or root") from None


class RealTimeClock:
    """Wall-clock time (``time.monotonic``, system-wide on Linux) with sleep-then-spin waits."""

    realtime = True

    def __init__(self, spin_s: float = 2e-4) -> None:
        if not (math.isfinite(spin_s) and spin_s >= 0):
            raise ValueError(f"spin_s must be >= 0 seconds, got {spin_s!r}")
        self.spin_s = float(spin_s)
        reduce_timer_slack()

    @staticmethod
    def now() -> float:
        return time.monotonic()

    def wait_until(self, deadline_s: float) -> float:
        """Return at or just after ``deadline_s`` (at once if it has passed); returns the time."""
        now = time.monotonic
        rest = deadline_s - now() - self.spin_s
        if rest > 0:
            time.sleep(rest)
        t = now()
        while t < deadline_s:
            t = now()
        return t


class VirtualClock:
    """Simulated time that jumps to each deadline: as fast as possible, never late."""

    realtime = False

    def __init__(self, start_s: float = 0.0) -> None:
        self.t_s = float(start_s)

    def now(self) -> float:
        return self.t_s

    def wait_until(self, deadline_s: float) -> float:
        self.t_s = max(self.t_s, deadline_s)
        return self.t_s


@dataclass(frozen=True)
class TimingStats:
    """Lateness (wake-up time minus deadline) and execution time (read + step + write) of a run."""

    cycles: int
    lateness_median_s: float
    lateness_p99_s: float
    lateness_max_s: float
    exec_median_s: float
    exec_p99_s: float
    exec_max_s: float
    overruns: int
    """Cycles whose command was written after the next deadline."""
    skipped: int
    """Deadlines skipped by the overrun policy (no cycle ran for them)."""

    @classmethod
    def from_samples(cls, lateness_s: np.ndarray, exec_s: np.ndarray, overruns: int, skipped: int) -> TimingStats:
        if lateness_s.size == 0:
            nan = float("nan")
            return cls(0, nan, nan, nan, nan, nan, nan, overruns, skipped)
        lq = np.percentile(lateness_s, [50, 99])
        eq = np.percentile(exec_s, [50, 99])
        return cls(
            cycles=int(lateness_s.size),
            lateness_median_s=float(lq[0]),
            lateness_p99_s=float(lq[1]),
            lateness_max_s=float(lateness_s.max()),
            exec_median_s=float(eq[0]),
            exec_p99_s=float(eq[1]),
            exec_max_s=float(exec_s.max()),
            overruns=int(overruns),
            skipped=int(skipped),
        )

    def as_dict(self) -> dict[str, float | int]:
        return asdict(self)

    def format(self) -> str:
        def us(v: float) -> str:
            return f"{v * 1e6:8.1f} us"

        return (
            f"timing over {self.cycles} cycles:\n"
            f"  lateness   median {us(self.lateness_median_s)}   p99 {us(self.lateness_p99_s)}"
            f"   max {us(self.lateness_max_s)}\n"
            f"  execution  median {us(self.exec_median_s)}   p99 {us(self.exec_p99_s)}"
            f"   max {us(self.exec_max_s)}\n"
            f"  overruns {self.overruns}, skipped deadlines {self.skipped}"
        )
