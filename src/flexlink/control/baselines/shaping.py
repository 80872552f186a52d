"""Input shaping of the set-point on top of the motor servo (no strain or tip feedback).

The servo of eq. (15) (``C1``, ``C2``, with the decoupling of eq. 12) makes the hub
follow its reference; the link's modes with the hub driven are those of eq. (24)
(``Gamma_coup / theta_m``: ``w_i``, ``z_i``). The set-point step is convolved with a
shaper per shaped mode, so the hub motion excites no (ZV), or almost no residual
vibration of those modes (ZVD, EI: robust to frequency errors). With
``w_d = w sqrt(1 - z^2)``, ``K = exp(-z pi / sqrt(1 - z^2))``, ``T = pi / w_d``:

* ZV:  amplitudes ``[1, K] / (1 + K)`` at ``[0, T]``;
* ZVD: ``[1, 2K, K^2] / (1 + K)^2`` at ``[0, T, 2T]``;
* EI (5 % vibration tolerance, undamped design): ``[(1+V)/4, (1-V)/2, (1+V)/4]`` at ``[0, T, 2T]``.

Several modes: the shapers are convolved (impulse times add, amplitudes multiply).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

from flexlink.control.baselines.base import BaselineController
from flexlink.control.blocks import ZERO_STATE, SecondOrderSection
from flexlink.control.controller import Measurement
from flexlink.control.parameters import ServoParameters
from flexlink.model.identified import IdentifiedLink

SHAPERS = ("zv", "zvd", "ei")
EI_TOLERANCE = 0.05


@dataclass(frozen=True)
class Shaper:
    """Impulse times [s] (ascending, first 0) and amplitudes (sum 1)."""

    times_s: tuple[float, ...]
    amplitudes: tuple[float, ...]

    @classmethod
    def for_mode(cls, kind: str, omega_rad_s: float, zeta: float) -> Shaper:
        if kind not in SHAPERS:
            raise ValueError(f"shaper must be one of {SHAPERS}, got {kind!r}")
        if not (omega_rad_s > 0 and 0 <= zeta < 1):
            raise ValueError(f"a shaped mode needs w > 0 and 0 <= zeta < 1, got w={omega_rad_s!r}, zeta={zeta!r}")
        root = math.sqrt(1.0 - zeta * zeta)
        half = math.pi / (omega_rad_s * root)
        k = math.exp(-zeta * math.pi / root)
        if kind == "zv":
            amps = (1.0, k)
        elif kind == "zvd":
            amps = (1.0, 2.0 * k, k * k)
        else:
            v = EI_TOLERANCE
            amps = ((1 + v) / 4, (1 - v) / 2, (1 + v) / 4)
        total = sum(amps)
        return cls(tuple(i * half for i in range(len(amps))), tuple(a / total for a in amps))

    def convolve(self, other: Shaper) -> Shaper:
        pairs: dict[float, float] = {}
        for t1, a1 in zip(self.times_s, self.amplitudes, strict=True):
            for t2, a2 in zip(other.times_s, other.amplitudes, strict=True):
                key = round(t1 + t2, 12)
                pairs[key] = pairs.get(key, 0.0) + a1 * a2
        times = sorted(pairs)
        return Shaper(tuple(times), tuple(pairs[t] for t in times))

    @property
    def duration_s(self) -> float:
        return self.times_s[-1]

    def fraction(self, elapsed_s: float) -> float:
        """Share of the move commanded ``elapsed_s`` after it started."""
        return sum(a for t, a in zip(self.times_s, self.amplitudes, strict=True) if t <= elapsed_s + 1e-9)


def link_modes(ident: IdentifiedLink) -> list[tuple[float, float]]:
    """``(w_i, z_i)`` of eq. (24)'s denominators (hub driven)."""
    out = []
    for m in ident.modes:
        w = math.sqrt(m.coupling_den[2])
        out.append((w, m.coupling_den[1] / (2.0 * w)))
    return out


def design_shaper(ident: IdentifiedLink, kind: str = "zvd", modes: Sequence[int] = (1,)) -> Shaper:
    """The shaper for the listed (1-based) modes of ``ident``."""
    pairs = link_modes(ident)
    shaper = Shaper((0.0,), (1.0,))
    for i in modes:
        if not 1 <= i <= len(pairs):
            raise ValueError(f"shaped mode {i} does not exist: the model has modes 1..{len(pairs)}")
        shaper = shaper.convolve(Shaper.for_mode(kind, *pairs[i - 1]))
    return shaper


class ShapedServo(BaselineController):
    """Servo ``V_m = C1 (r_s - theta_m) - C2 theta_m + Gamma_coup / (n K_m)`` on the shaped set-point ``r_s``."""

    def __init__(
        self,
        servo: ServoParameters,
        shaper: Shaper,
        decoupling_V_per_N_m: float,
        sample_time_s: float,
        V_m_max: float = 10.0,
        method: str = "tustin",
    ) -> None:
        super().__init__(sample_time_s, V_m_max)
        self.shaper = shaper
        self.decoupling = float(decoupling_V_per_N_m)
        self.c1 = SecondOrderSection.from_continuous(*servo.c1(), sample_time_s, method)
        self.c2 = SecondOrderSection.from_continuous(*servo.c2(), sample_time_s, method)
        self.s1 = self.s2 = ZERO_STATE
        self.start_rad = 0.0
        self.samples = 0

    def reset_state(self) -> None:
        self.s1 = self.s2 = ZERO_STATE
        self.start_rad = 0.0
        self.samples = 0

    def on_new_reference(self, previous_rad: float, new_rad: float) -> None:
        # the new move starts from where the shaped set-point is now
        self.start_rad = self.shaped_reference()
        self.samples = 0

    def shaped_reference(self) -> float:
        if not self.active:
            return self.reference_rad
        f = self.shaper.fraction(self.samples * self.sample_time_s)
        return self.start_rad + f * (self.reference_rad - self.start_rad)

    def control(self, m: Measurement) -> tuple[float, float]:
        r = self.shaped_reference()
        self.samples += 1
        u1, self.s1 = self.c1.step(self.s1, r - m.theta_m)
        u2, self.s2 = self.c2.step(self.s2, m.theta_m)
        return u1 - u2 + self.decoupling * m.gamma_coup, 0.0


__all__ = ["SHAPERS", "ShapedServo", "Shaper", "design_shaper", "link_modes"]
