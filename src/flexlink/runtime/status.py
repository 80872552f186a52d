"""The live one-line status of a run on the terminal (stage, tip speed, lateness)."""

from __future__ import annotations

import sys
from typing import TextIO


class StatusLine:
    """Rewrites one terminal line at most every ``interval_s`` (loop clock seconds)."""

    def __init__(self, stream: TextIO | None = None, interval_s: float = 0.25) -> None:
        self.stream = stream if stream is not None else sys.stderr
        self.interval_s = interval_s
        self._next_s = float("-inf")
        self._shown = False

    @staticmethod
    def wanted(force: bool | None, stream: TextIO | None = None) -> bool:
        """``force`` if given, else whether ``stream`` (stderr) is a terminal."""
        if force is not None:
            return force
        stream = stream if stream is not None else sys.stderr
        return bool(getattr(stream, "isatty", lambda: False)())

    def due(self, now_s: float) -> bool:
        return now_s >= self._next_s

    def show(self, now_s: float, text: str) -> None:
        self._next_s = now_s + self.interval_s
        self.stream.write("\r" + text + "\x1b[K")
        self.stream.flush()
        self._shown = True

    def finish(self) -> None:
        """End the status line so that what follows starts on a new line."""
        if self._shown:
            self.stream.write("\n")
            self.stream.flush()
            self._shown = False
