"""The emulator's counters and timing, printed when it stops."""

from __future__ import annotations

import math
from collections import Counter
from dataclasses import dataclass, field

import numpy as np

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
