"""Discrete-time linear blocks with explicit state.

Every controller transfer function of the scheme (``C1``, ``C2``, ``C``, ``F_i``) is at
most second order, so one block type serves all of them: a second-order section in
transposed direct form II,

    y/u = (b0 + b1 z^-1 + b2 z^-2) / (1 + a1 z^-1 + a2 z^-2),

with state ``(s1, s2)``. ``step(state, u) -> (y, next_state)`` is pure: the block holds
coefficients only, the caller holds the state. The per-sample path is plain float
arithmetic (no numpy or scipy), so it runs the same in a simulator, a real-time loop or
translated to C.

Discretisation (``from_continuous``) is Tustin's bilinear map by default. It maps the
stable left half-plane onto the unit disc for any sample time, keeps the integrators of
``C1`` and ``C`` as exact discrete integrators (pole at z = 1, so zero steady error is
kept), and is what the C export and most real-time kits use. ``"zoh"`` and
``"matched"`` are available for comparison (see ``tests/test_discretisation.py`` and
the report for how closely each follows the continuous loop).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import control as ct
import numpy as np
from scipy import signal

State2 = tuple[float, float]
ZERO_STATE: State2 = (0.0, 0.0)
METHODS = ("tustin", "zoh", "matched")


@dataclass(frozen=True)
class SecondOrderSection:
    """``(b0 + b1 z^-1 + b2 z^-2) / (1 + a1 z^-1 + a2 z^-2)``, transposed direct form II."""

    b0: float
    b1: float
    b2: float
    a1: float
    a2: float

    def __post_init__(self) -> None:
        for name in ("b0", "b1", "b2", "a1", "a2"):
            if not math.isfinite(getattr(self, name)):
                raise ValueError(f"SecondOrderSection.{name} must be finite, got {getattr(self, name)!r}")

    def step(self, state: State2, u: float) -> tuple[float, State2]:
        """Output for input ``u`` and the state for the next sample."""
        s1, s2 = state
        y = self.b0 * u + s1
        return y, (self.b1 * u - self.a1 * y + s2, self.b2 * u - self.a2 * y)

    @property
    def num(self) -> tuple[float, float, float]:
        return (self.b0, self.b1, self.b2)

    @property
    def den(self) -> tuple[float, float, float]:
        return (1.0, self.a1, self.a2)

    def as_tf(self, sample_time_s: float) -> ct.TransferFunction:
        """The block as a discrete python-control transfer function (powers of z)."""
        return ct.tf(list(self.num), list(self.den), sample_time_s)

    @classmethod
    def from_continuous(
        cls, num: Sequence[float], den: Sequence[float], sample_time_s: float, method: str = "tustin"
    ) -> SecondOrderSection:
        """Discretise ``num(s)/den(s)`` (proper, order <= 2) by ``method``."""
        if method not in METHODS:
            raise ValueError(f"discretisation method must be one of {METHODS}, got {method!r}")
        if not sample_time_s > 0:
            raise ValueError(f"sample_time_s must be positive, got {sample_time_s!r}")
        num_a = np.trim_zeros(np.asarray(num, dtype=float), "f")
        den_a = np.trim_zeros(np.asarray(den, dtype=float), "f")
        if den_a.size < 1 or den_a.size > 3 or num_a.size > den_a.size:
            raise ValueError(f"only proper transfer functions of order <= 2 are blocks, got {num}/{den}")
        if method == "matched":
            bz, az = _matched(num_a, den_a, sample_time_s)
        else:
            scipy_method = "bilinear" if method == "tustin" else "zoh"
            bz, az, _ = signal.cont2discrete((num_a, den_a), sample_time_s, method=scipy_method)
            bz = np.atleast_1d(np.squeeze(bz))
        bz = np.asarray(bz, dtype=float) / az[0]
        az = np.asarray(az, dtype=float) / az[0]
        # powers of z divided by z^order become powers of z^-1 with the same coefficients
        bz = np.concatenate([np.zeros(az.size - bz.size), bz])
        b = np.pad(bz, (0, 3 - bz.size))
        a = np.pad(az, (0, 3 - az.size))
        return cls(float(b[0]), float(b[1]), float(b[2]), float(a[1]), float(a[2]))


def _matched(num: np.ndarray, den: np.ndarray, dt: float) -> tuple[np.ndarray, np.ndarray]:
    """Pole-zero matching ``z = exp(s dt)`` with the DC (or first non-zero) gain matched at z=1."""
    poles = np.exp(np.roots(den) * dt) if den.size > 1 else np.array([])
    zeros_s = np.roots(num) if num.size > 1 else np.array([])
    zeros = np.exp(zeros_s * dt)
    # zeros at infinity map to z = -1, keeping the relative degree at most zero
    zeros = np.concatenate([zeros, -np.ones(poles.size - zeros.size)])
    bz = np.real(np.poly(zeros)) if zeros.size else np.array([1.0])
    az = np.real(np.poly(poles)) if poles.size else np.array([1.0])
    s_probe = 1e-3 / dt
    z_probe = np.exp(s_probe * dt)
    gain_c = np.polyval(num, s_probe) / np.polyval(den, s_probe)
    gain_d = np.polyval(bz, z_probe) / np.polyval(az, z_probe)
    return bz * (gain_c / gain_d).real, az
