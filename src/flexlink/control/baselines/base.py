"""What every baseline controller shares: set-point handling, limits and the ``Command`` it returns.

A baseline has the interface of ``TwoStageController`` that ``flexlink.simulate`` and
the real-time loop use: ``sample_time_s``, ``set_reference(theta_t_ref_rad)``,
``reset()`` and ``step(measurement) -> Command``. It has no switching supervisor: it
reports ``Stage.STAGE1`` while it drives the rig (and never engages the brake).
"""

from __future__ import annotations

import math
from abc import ABC, abstractmethod

from flexlink.control.controller import Command, Measurement
from flexlink.control.supervisor import Stage


def clip(value: float, limit: float) -> float:
    return max(-limit, min(limit, value))


class BaselineController(ABC):
    """Base class: a reference, drive limits and one ``step`` per sample."""

    def __init__(self, sample_time_s: float, V_m_max: float = 10.0, V_p_max: float = 100.0) -> None:
        if not (sample_time_s > 0):
            raise ValueError(f"sample_time_s must be positive, got {sample_time_s!r}")
        self.sample_time_s = float(sample_time_s)
        self.V_m_max = float(V_m_max)
        self.V_p_max = float(V_p_max)
        self.reference_rad = 0.0
        self.active = False

    def set_reference(self, theta_t_ref_rad: float) -> None:
        """New tip set-point [rad]; the move starts at the next ``step``."""
        r = float(theta_t_ref_rad)
        if not math.isfinite(r):
            raise ValueError(f"set-point must be a finite angle in rad, got {theta_t_ref_rad!r}")
        self.on_new_reference(self.reference_rad, r)
        self.reference_rad = r
        self.active = True

    def on_new_reference(self, previous_rad: float, new_rad: float) -> None:  # noqa: B027
        """Hook for baselines that plan a move (input shaping)."""

    def reset(self) -> None:
        """Back to rest: every internal state to zero, set-point 0."""
        self.reference_rad = 0.0
        self.active = False
        self.reset_state()

    @abstractmethod
    def reset_state(self) -> None: ...

    @abstractmethod
    def control(self, m: Measurement) -> tuple[float, float]:
        """``(V_m, V_p)`` before the limits."""

    def step(self, m: Measurement) -> Command:
        if not self.active:
            return Command(0.0, 0.0, True, Stage.IDLE)
        V_m, V_p = self.control(m)
        return Command(clip(V_m, self.V_m_max), clip(V_p, self.V_p_max), False, Stage.STAGE1)


__all__ = ["BaselineController", "clip"]
