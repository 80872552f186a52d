"""Continuous-time controller parameters of the two-stage scheme (Figs. 3, 4, 6).

These are what a design produces and what ``controller.toml`` stores. The discrete
blocks that run every sample are built from them (``flexlink.control.controller``).
"""

from __future__ import annotations

from dataclasses import dataclass, field

from flexlink.control.blocks import METHODS
from flexlink.validation import finite, positive


def _finite(owner: str, name: str, value: float) -> float:
    return finite(f"{owner}.{name}", value)


def _positive(owner: str, name: str, value: float) -> float:
    return positive(f"{owner}.{name}", value)


@dataclass(frozen=True)
class ServoParameters:
    """2DOF servo, eq. (15): ``C1 = (a2 s^2 + a1 s + a0)/(s^2 + g s)``, ``C2 = (b1 s + b0)/(s + g)``.

    Control law (Fig. 3): ``V_m^c = C1 (theta_m* - theta_m) - C2 theta_m``.
    """

    a2: float
    a1: float
    a0: float
    g: float
    b1: float
    b0: float

    def __post_init__(self) -> None:
        for name in ("a2", "a1", "a0", "b1", "b0"):
            _finite("servo", name, getattr(self, name))
        _positive("servo", "g", self.g)

    def c1(self) -> tuple[list[float], list[float]]:
        return [self.a2, self.a1, self.a0], [1.0, self.g, 0.0]

    def c2(self) -> tuple[list[float], list[float]]:
        return [self.b1, self.b0], [1.0, self.g]


@dataclass(frozen=True)
class OuterLoopParameters:
    """Outer loop, eq. (17): ``C(s) = Kc (s + lambda) / s``; ``theta_m* = theta_t* - C Gamma_coup``."""

    Kc: float
    lam: float

    def __post_init__(self) -> None:
        _positive("outer", "Kc", self.Kc)
        _positive("outer", "lambda", self.lam)

    def tf(self) -> tuple[list[float], list[float]]:
        return [self.Kc, self.Kc * self.lam], [1.0, 0.0]


@dataclass(frozen=True)
class PiezoParameters:
    """Stage 2, eq. (27): ``V_p = -kp sum_i F_i(s) v_tip`` with band-pass ``F_i = num_i/den_i``."""

    filters: tuple[tuple[tuple[float, ...], tuple[float, ...]], ...]
    kp: float

    def __post_init__(self) -> None:
        if not self.filters:
            raise ValueError("piezo.filters must hold at least one band-pass filter")
        clean = []
        for i, (num, den) in enumerate(self.filters):
            num_t = tuple(_finite("piezo", f"filters[{i}].num", c) for c in num)
            den_t = tuple(_finite("piezo", f"filters[{i}].den", c) for c in den)
            if len(den_t) != 3 or len(num_t) > 3 or den_t[0] == 0:
                raise ValueError(f"piezo.filters[{i}] must be a second-order num/den, got {num}/{den}")
            clean.append((num_t, den_t))
        object.__setattr__(self, "filters", tuple(clean))
        _finite("piezo", "kp", self.kp)
        if self.kp < 0:
            raise ValueError(f"piezo.kp must be >= 0 (the sign is in the filters), got {self.kp}")


@dataclass(frozen=True)
class SwitchingParameters:
    """Supervisor, Fig. 6 and eq. (20).

    ``rule = "paper"``: switch when the mean of ``|V_m|`` over the last ``N`` samples is
    ``<= mu`` (eq. 20 sums N+1 samples but divides by N; the mean of N is used).
    ``rule = "guarded"`` (default): the same condition must also hold with the motor
    within ``position_tol_rad`` of its set-point, for ``hold_s`` without interruption,
    and with a valid vibrometer reading. This rejects the zero crossings of ``V_m``
    during the transient that fire eq. (20) early (docs/paper-notes.md).

    Stage 2 ends, and the controller returns to rest ready for the next set-point,
    when ``|v_tip|`` has stayed below ``done_v_tip_m_s`` for ``done_hold_s``, or after
    ``stage2_timeout_s``.
    """

    N: int = 10
    mu: float = 0.01
    rule: str = "guarded"
    position_tol_rad: float = 5e-4
    hold_s: float = 0.1
    brake_s: float = 0.001
    done_v_tip_m_s: float = 2e-4
    done_hold_s: float = 0.5
    stage2_timeout_s: float = 10.0

    def __post_init__(self) -> None:
        if int(self.N) != self.N or self.N < 1:
            raise ValueError(f"switching.N must be a positive integer number of samples, got {self.N!r}")
        if self.rule not in ("paper", "guarded"):
            raise ValueError(f"switching.rule must be 'paper' or 'guarded', got {self.rule!r}")
        _positive("switching", "mu", self.mu)
        for name in ("position_tol_rad", "done_v_tip_m_s"):
            _positive("switching", name, getattr(self, name))
        for name in ("hold_s", "brake_s", "done_hold_s", "stage2_timeout_s"):
            value = _finite("switching", name, getattr(self, name))
            if value < 0:
                raise ValueError(f"switching.{name} must be >= 0 seconds, got {value}")


@dataclass(frozen=True)
class ReferenceProfile:
    """How a new tip set-point reaches stage 1 (``flexlink.control.reference``).

    ``move_time_s = 0`` (default): as a step, as in the paper. ``move_time_s = T > 0``:
    along a minimum-jerk profile that takes ``T`` seconds.
    """

    move_time_s: float = 0.0

    def __post_init__(self) -> None:
        value = _finite("reference", "move_time_s", self.move_time_s)
        if value < 0:
            raise ValueError(f"reference.move_time_s must be >= 0 seconds (0: a step), got {value}")


@dataclass(frozen=True)
class ControllerParameters:
    """Everything needed to build the discrete two-stage controller."""

    servo: ServoParameters
    outer: OuterLoopParameters
    piezo: PiezoParameters
    decoupling_V_per_N_m: float
    switching: SwitchingParameters = field(default_factory=SwitchingParameters)
    sample_time_s: float = 1e-3
    method: str = "tustin"
    V_m_max: float = 10.0
    V_p_max: float = 100.0
    reference: ReferenceProfile = field(default_factory=ReferenceProfile)

    def __post_init__(self) -> None:
        _finite("controller", "decoupling_V_per_N_m", self.decoupling_V_per_N_m)
        _positive("controller", "sample_time_s", self.sample_time_s)
        _positive("controller", "V_m_max", self.V_m_max)
        _positive("controller", "V_p_max", self.V_p_max)
        if self.method not in METHODS:
            raise ValueError(f"controller.method must be one of {METHODS}, got {self.method!r}")
