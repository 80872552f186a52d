"""Robust offset between the rig's clock and ours: a windowed minimum with outlier rejection.

Each sensor packet gives ``delay = arrival (our clock) - send time (rig clock)``, the
clock offset plus the network and scheduling delay (>= 0). The least-delayed packets
bound the offset, so the estimate is the minimum delay over the last one to two
windows of ``window`` packets (the window follows a slow drift). Two things a plain
minimum gets wrong are handled:

- **outliers**: a delay more than ``step_tol_s`` below the estimate (a garbage or
  glitched send time) is not taken; it would make every later reading look stale;
- **steps**: if the rig's clock really steps, every delay moves by the step. After
  ``confirm`` packets in a row all below (or all above) the estimate by more than
  ``step_tol_s``, and agreeing with each other within ``step_tol_s``, the estimator
  restarts from those packets. Packets that queued up while our side stalled arrive
  together with delays spread over the stall: they do not agree, so they never pass
  for a step (which would make old readings look fresh).

Until the first delay the offset is ``nan``.
"""

from __future__ import annotations

import math


class ClockOffset:
    """Windowed-minimum clock offset with outlier rejection and step resync (see the module docstring)."""

    def __init__(self, window: int = 1000, step_tol_s: float = 2e-3, confirm: int = 20) -> None:
        if window < 1 or confirm < 1 or not step_tol_s > 0:
            raise ValueError("window and confirm must be >= 1 and step_tol_s > 0")
        self.window = int(window)
        self.step_tol_s = float(step_tol_s)
        self.confirm = int(confirm)
        self.offset_s = math.nan
        self.rejected = 0
        self.resyncs = 0
        self._previous = math.inf
        self._current = math.inf
        self._n = 0
        self._below: list[float] = []
        self._above: list[float] = []

    def _take(self, delay_s: float) -> None:
        self._current = min(self._current, delay_s)
        self._n += 1
        if self._n >= self.window:
            self._previous, self._current, self._n = self._current, math.inf, 0
        self.offset_s = min(self._previous, self._current)

    def _restart(self, delays: list[float]) -> None:
        self._previous, self._current, self._n = math.inf, math.inf, 0
        self.resyncs += 1
        for d in delays:
            self._take(d)

    def _agree(self, run: list[float]) -> bool:
        if max(run) - min(run) <= self.step_tol_s:
            return True
        del run[0]  # slide: the run is the last ``confirm`` packets
        return False

    def update(self, delay_s: float) -> float:
        """Take one packet's ``arrival - send time`` [s]; return the offset estimate."""
        if not math.isfinite(delay_s):
            self.rejected += 1
            return self.offset_s
        if math.isnan(self.offset_s):
            self._take(delay_s)
            return self.offset_s
        tol = self.step_tol_s
        if delay_s < self.offset_s - tol:
            self._above.clear()
            self._below.append(delay_s)
            if len(self._below) >= self.confirm and self._agree(self._below):
                self._restart(self._below)
                self._below.clear()
                return self.offset_s
            self.rejected += 1
            return self.offset_s
        self._below.clear()
        if delay_s > self.offset_s + tol:
            self._above.append(delay_s)
            if len(self._above) >= self.confirm and self._agree(self._above):
                self._restart(self._above)
                self._above.clear()
                return self.offset_s
        else:
            self._above.clear()
        self._take(delay_s)
        return self.offset_s
