"""The two control stages as discrete blocks (Fig. 3 and Fig. 4)."""

from __future__ import annotations

from dataclasses import dataclass

from flexlink.control.bandpass import filter_section
from flexlink.control.blocks import ZERO_STATE, SecondOrderSection, State2
from flexlink.control.parameters import OuterLoopParameters, PiezoParameters, ServoParameters

Stage1State = tuple[State2, State2, State2]
STAGE1_ZERO: Stage1State = (ZERO_STATE, ZERO_STATE, ZERO_STATE)


@dataclass(frozen=True)
class Stage1:
    """First stage (Fig. 3): outer loop, 2DOF servo and decoupling.

    Per sample::

        theta_m* = theta_t* - C(z) Gamma_coup                    eq. (25)
        V_m^c    = C1(z) (theta_m* - theta_m) - C2(z) theta_m     eqs. (22)-(23)
        V_m      = V_m^c + Gamma_coup / (n K_m)                   eq. (12)

    State: ``(outer, c1, c2)`` block states.
    """

    outer: SecondOrderSection
    c1: SecondOrderSection
    c2: SecondOrderSection
    decoupling_V_per_N_m: float

    @classmethod
    def from_continuous(
        cls,
        servo: ServoParameters,
        outer: OuterLoopParameters,
        decoupling_V_per_N_m: float,
        sample_time_s: float,
        method: str = "tustin",
    ) -> Stage1:
        return cls(
            outer=SecondOrderSection.from_continuous(*outer.tf(), sample_time_s, method),
            c1=SecondOrderSection.from_continuous(*servo.c1(), sample_time_s, method),
            c2=SecondOrderSection.from_continuous(*servo.c2(), sample_time_s, method),
            decoupling_V_per_N_m=decoupling_V_per_N_m,
        )

    def step(
        self, state: Stage1State, theta_t_ref: float, theta_m: float, gamma_coup: float
    ) -> tuple[float, Stage1State]:
        """Motor voltage ``V_m`` [V] and the next state."""
        s_outer, s_c1, s_c2 = state
        correction, s_outer = self.outer.step(s_outer, gamma_coup)
        theta_m_ref = theta_t_ref - correction
        u1, s_c1 = self.c1.step(s_c1, theta_m_ref - theta_m)
        u2, s_c2 = self.c2.step(s_c2, theta_m)
        V_m = u1 - u2 + gamma_coup * self.decoupling_V_per_N_m
        return V_m, (s_outer, s_c1, s_c2)


@dataclass(frozen=True)
class Stage2:
    """Second stage (Fig. 4, eq. 27): ``V_p = -kp sum_i F_i(z) v_tip``. State: one per filter.

    Band-pass filters are discretised keeping their centre, bandwidth and peak gain
    (``flexlink.control.bandpass``); any other section by ``from_continuous``.
    """

    filters: tuple[SecondOrderSection, ...]
    kp: float

    @classmethod
    def from_continuous(cls, piezo: PiezoParameters, sample_time_s: float, method: str = "tustin") -> Stage2:
        filters = tuple(filter_section(num, den, sample_time_s, method) for num, den in piezo.filters)
        return cls(filters=filters, kp=piezo.kp)

    @property
    def zero_state(self) -> tuple[State2, ...]:
        return (ZERO_STATE,) * len(self.filters)

    def step(self, state: tuple[State2, ...], v_tip: float) -> tuple[float, tuple[State2, ...]]:
        """PEA voltage ``V_p`` [V] and the next state."""
        total = 0.0
        nxt = []
        for f, s in zip(self.filters, state, strict=True):
            y, s = f.step(s, v_tip)
            total += y
            nxt.append(s)
        return -self.kp * total, tuple(nxt)
