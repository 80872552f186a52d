"""What a design is asked to achieve (``DesignSpec``) and how it refuses (``DesignError``).

Every field has a documented default so that ``flexlink design --model FILE`` works on
an identified link alone; ``docs/design.md`` explains each choice.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields

from flexlink.control.blocks import METHODS

KP_OBJECTIVES = ("damping", "decay")
SPILLOVER = ("robust", "off")
OUTER_CONSTRAINTS = ("paper", "off")


class DesignError(ValueError):
    """A design that cannot work; the message says why and what to change."""


def _optional_positive(name: str, value: float | None) -> float | None:
    if value is None:
        return None
    value = float(value)
    if not math.isfinite(value) or value <= 0:
        raise ValueError(f"design.{name} must be a positive finite number, got {value!r}")
    return value


@dataclass(frozen=True)
class DesignSpec:
    """Targets of the design pipeline (``flexlink.design.design.design_controller``).

    Servo (eq. 15, ``docs/design.md``): the fast pole ``a`` defaults to
    ``FAST_POLE_TIMES_TS / sample_time_s``; the dominant pole ``b`` is given directly,
    or by the 2 % settling time of ``b^2/(s+b)^2``, or by the initial voltage of a
    ``step_rad`` move (``a2 * step_rad = initial_voltage_V``, default
    ``DEFAULT_VOLTAGE_FRACTION * V_m_max``). At most one of the three may be given.

    ``outer_Kc`` / ``outer_lambda`` fix C(s) (eq. 17) instead of optimising it (both or
    neither); ``kp`` fixes the stage-2 gain instead of choosing it by ``kp_objective``
    (``"damping"``: maximise the minimum damping ratio; ``"decay"``: maximise the
    slowest decay rate ``min |Re p|``).

    ``outer_constraint = "paper"`` (default) keeps the optimised ``C(s)`` to a move whose
    tip overshoot and peak motor voltage are no larger than with the paper's pair
    (``flexlink.design.outer_constraint``); ``"off"`` optimises the criterion alone.

    ``spillover = "robust"`` (default) designs stage 2 against the modes beyond the
    identified ones (``flexlink.design.spillover``): beam-theory extrapolation to
    ``spillover_modes`` modes (default at least 12, covering 3x the last identified
    frequency), their damping ``spillover_damping`` (default: the last identified
    ratio held); ``"off"`` is the plain design on the identified modes.
    """

    sample_time_s: float = 1e-3
    method: str = "tustin"
    servo_fast_pole_rad_s: float | None = None
    servo_dominant_pole_rad_s: float | None = None
    servo_settling_time_s: float | None = None
    initial_voltage_V: float | None = None
    step_rad: float = 0.5
    outer_Kc: float | None = None
    outer_lambda: float | None = None
    kp: float | None = None
    kp_objective: str = "damping"
    outer_constraint: str = "paper"
    spillover: str = "robust"
    spillover_damping: float | None = None
    spillover_modes: int | None = None

    def __post_init__(self) -> None:
        if self.method not in METHODS:
            raise ValueError(f"design.method must be one of {METHODS}, got {self.method!r}")
        for name in (
            "sample_time_s",
            "servo_fast_pole_rad_s",
            "servo_dominant_pole_rad_s",
            "servo_settling_time_s",
            "initial_voltage_V",
            "step_rad",
        ):
            object.__setattr__(self, name, _optional_positive(name, getattr(self, name)))
        if self.sample_time_s is None or self.step_rad is None:
            raise ValueError("design.sample_time_s and design.step_rad must be positive numbers")
        speed = [
            n for n in ("servo_dominant_pole_rad_s", "servo_settling_time_s", "initial_voltage_V") if getattr(self, n)
        ]
        if len(speed) > 1:
            raise ValueError(f"design: give at most one of {', '.join(speed)} (each one fixes the servo speed)")
        for name in ("outer_Kc", "outer_lambda"):
            value = getattr(self, name)
            if value is not None:
                if not math.isfinite(float(value)):
                    raise ValueError(f"design.{name} must be a finite number, got {value!r}")
                object.__setattr__(self, name, float(value))
        if (self.outer_Kc is None) != (self.outer_lambda is None):
            raise ValueError("design: give both outer_Kc and outer_lambda (to fix C(s)) or neither (to optimise it)")
        if self.kp is not None:
            kp = float(self.kp)
            if not math.isfinite(kp) or kp < 0:
                raise ValueError(f"design.kp must be a finite gain >= 0, got {self.kp!r}")
            object.__setattr__(self, "kp", kp)
        if self.outer_constraint not in OUTER_CONSTRAINTS:
            raise ValueError(
                f"design.outer_constraint must be one of {OUTER_CONSTRAINTS}, got {self.outer_constraint!r}"
            )
        if self.spillover not in SPILLOVER:
            raise ValueError(f"design.spillover must be one of {SPILLOVER}, got {self.spillover!r}")
        if self.spillover_damping is not None:
            zd = float(self.spillover_damping)
            if not (math.isfinite(zd) and 0 < zd < 1):
                raise ValueError(f"design.spillover_damping must be a damping ratio in (0, 1), got {zd!r}")
            object.__setattr__(self, "spillover_damping", zd)
        n = self.spillover_modes
        if n is not None and (isinstance(n, bool) or not isinstance(n, int) or not 2 <= n <= 60):
            raise ValueError(f"design.spillover_modes must be an integer in [2, 60], got {n!r}")
        if self.kp_objective not in KP_OBJECTIVES:
            raise ValueError(f"design.kp_objective must be one of {KP_OBJECTIVES}, got {self.kp_objective!r}")

    @classmethod
    def field_names(cls) -> tuple[str, ...]:
        return tuple(f.name for f in fields(cls))
