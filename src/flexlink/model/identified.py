"""Identified transfer functions of a flexible link: eqs. (21), (24) and (26).

An identified link is what a user gets from identification experiments on a rig:

* the decoupled motor, eq. (21)/(14): ``theta_m / V_m = gain / (s (s + pole))``;
* per vibration mode ``i``, the coupling torque measured with the motor driven,
  eq. (24): ``Gamma_coup / theta_m = sum_i k_i s^2 / (s^2 + 2 z_i w_i s + w_i^2)``;
* per mode, the tip speed measured with the motor braked, eq. (26):
  ``v_tip / V_p = sum_i n_i s / (s^2 + 2 z_i w_i s + w_i^2)``.

The two identifications of the same mode give slightly different denominators
(eq. 24 and eq. 26 differ by < 0.4 % in frequency on the paper's rig); both are kept.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Sequence
from dataclasses import dataclass, field

import control as ct
import numpy as np

from flexlink.validation import finite, positive


def _check_denominator(owner: str, name: str, den: Sequence[float]) -> tuple[float, float, float]:
    coeffs = tuple(float(c) for c in den)
    if len(coeffs) != 3:
        raise ValueError(
            f"{owner}.{name} must be [1, 2 z w, w^2] (three coefficients, descending powers of s), got {list(den)!r}"
        )
    if not all(math.isfinite(c) for c in coeffs) or coeffs[0] <= 0 or coeffs[1] < 0 or coeffs[2] <= 0:
        raise ValueError(
            f"{owner}.{name} must describe a stable lightly damped mode s^2 + 2 z w s + w^2 "
            f"with positive leading and constant terms and non-negative damping, got {list(den)!r}"
        )
    lead = coeffs[0]
    return (1.0, coeffs[1] / lead, coeffs[2] / lead)


@dataclass(frozen=True)
class IdentifiedMode:
    """One vibration mode as identified: eq. (24) and eq. (26) terms."""

    coupling_gain: float
    coupling_den: tuple[float, float, float]
    piezo_gain: float
    piezo_den: tuple[float, float, float]

    def __post_init__(self) -> None:
        owner = "mode"
        for name in ("coupling_gain", "piezo_gain"):
            object.__setattr__(self, name, finite(f"{owner}.{name}", getattr(self, name)))
        # a den written as [a, b, c] is stored as [1, b/a, c/a]: the gain is divided by a too,
        # so the stored term is the transfer function the user wrote
        for gain_name, den_name in (("coupling_gain", "coupling_den"), ("piezo_gain", "piezo_den")):
            den = getattr(self, den_name)
            normalised = _check_denominator(owner, den_name, den)
            object.__setattr__(self, den_name, normalised)
            object.__setattr__(self, gain_name, getattr(self, gain_name) / float(den[0]))
        if self.coupling_gain <= 0:
            raise ValueError(
                f"{owner}.coupling_gain must be positive (k_i = w_i^2 gamma_i^2 > 0 for a passive link), "
                f"got {self.coupling_gain!r}"
            )
        if self.piezo_gain == 0:
            raise ValueError(f"{owner}.piezo_gain must be non-zero (a mode the PEA cannot move), got 0")

    @property
    def omega_rad_s(self) -> float:
        """Natural frequency from the eq. (26) denominator [rad/s]."""
        return math.sqrt(self.piezo_den[2])

    @property
    def damping_ratio(self) -> float:
        """Damping ratio from the eq. (26) denominator."""
        return self.piezo_den[1] / (2.0 * self.omega_rad_s)


@dataclass(frozen=True)
class IdentifiedLink:
    """Motor model eq. (21) plus the modes of eqs. (24) and (26)."""

    motor_gain: float
    motor_pole: float
    modes: tuple[IdentifiedMode, ...] = field(default_factory=tuple)

    def __post_init__(self) -> None:
        object.__setattr__(self, "motor_gain", positive("motor.gain", self.motor_gain, "rad/s^2 per V"))
        object.__setattr__(self, "motor_pole", positive("motor.pole", self.motor_pole, "rad/s"))
        object.__setattr__(self, "modes", tuple(self.modes))
        if not self.modes:
            raise ValueError("an identified link needs at least one [[mode]] table")
        omegas = [m.omega_rad_s for m in self.modes]
        if any(b <= a for a, b in itertools.pairwise(omegas)):
            raise ValueError(f"[[mode]] tables must be ordered by increasing frequency, got w = {omegas}")

    @property
    def n_modes(self) -> int:
        return len(self.modes)

    @property
    def omega_rad_s(self) -> np.ndarray:
        return np.array([m.omega_rad_s for m in self.modes])

    def motor_tf(self) -> ct.TransferFunction:
        """Eq. (21): theta_m / V_m^c of the decoupled motor."""
        return ct.tf([self.motor_gain], [1.0, self.motor_pole, 0.0])

    def coupling_tf(self) -> ct.TransferFunction:
        """Eq. (24): Gamma_coup / theta_m as a sum of modal terms."""
        total = ct.tf([0.0], [1.0])
        for m in self.modes:
            total = total + ct.tf([m.coupling_gain, 0.0, 0.0], list(m.coupling_den))
        return total

    def piezo_tf(self) -> ct.TransferFunction:
        """Eq. (26): v_tip / V_p with the motor braked."""
        total = ct.tf([0.0], [1.0])
        for m in self.modes:
            total = total + ct.tf([m.piezo_gain, 0.0], list(m.piezo_den))
        return total

    def coupling_ss(self) -> ct.StateSpace:
        """Eq. (24) in modal state-space form (input theta_m'', output Gamma_coup).

        ``k_i s^2 / den_i`` acting on ``theta_m`` equals ``k_i / den_i`` acting on
        ``theta_m''``; the modal form avoids a high-order polynomial.
        """
        return _modal_ss([m.coupling_den for m in self.modes], [(0.0, m.coupling_gain) for m in self.modes])

    def piezo_ss(self) -> ct.StateSpace:
        """Eq. (26) in modal state-space form (input V_p, output v_tip)."""
        return _modal_ss([m.piezo_den for m in self.modes], [(m.piezo_gain, 0.0) for m in self.modes])


def _modal_ss(dens: Sequence[tuple[float, float, float]], outs: Sequence[tuple[float, float]]) -> ct.StateSpace:
    """Block-diagonal sum of ``(c1 s + c0) / (s^2 + d1 s + d0)`` terms, input to every mode."""
    n = len(dens)
    a = np.zeros((2 * n, 2 * n))
    b = np.zeros((2 * n, 1))
    c = np.zeros((1, 2 * n))
    for i, ((_, d1, d0), (c1, c0)) in enumerate(zip(dens, outs, strict=True)):
        a[2 * i, 2 * i + 1] = 1.0
        a[2 * i + 1, 2 * i] = -d0
        a[2 * i + 1, 2 * i + 1] = -d1
        b[2 * i + 1, 0] = 1.0
        c[0, 2 * i] = c0
        c[0, 2 * i + 1] = c1
    return ct.ss(a, b, c, np.zeros((1, 1)))


def paper_identified_link() -> IdentifiedLink:
    """The paper's platform as identified: eqs. (21), (24), (26)."""
    coupling = [(5.0, 0.075, 43.42), (3.5, 0.131, 1720.2), (3.0, 0.417, 13439.0), (3.0, 0.821, 52020.0)]
    piezo = [
        (-0.01475, 0.07512, 43.42),
        (0.07578, 0.1309, 1725.0),
        (-0.1802, 0.4189, 13540.0),
        (0.2458, 0.824, 52390.0),
    ]
    modes = tuple(
        IdentifiedMode(coupling_gain=k, coupling_den=(1.0, d1, d0), piezo_gain=n, piezo_den=(1.0, e1, e0))
        for (k, d1, d0), (n, e1, e0) in zip(coupling, piezo, strict=True)
    )
    return IdentifiedLink(motor_gain=39.26, motor_pole=4.24, modes=modes)
