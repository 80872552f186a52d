"""Exact inter-sample propagation of the rig through stick-slip and the brake.

Between two samples the inputs are held (zero-order hold). In each motor regime the
plant is linear (``FlexibleLinkPlant.matrices``): slipping in direction ``d`` with the
constant friction torque ``d Gamma_c``, or locked (stuck or braked). Within a regime
the state is advanced with matrix exponentials, so the linear part is exact.

Regime changes (slip -> stick when ``omega_m`` reaches zero, stick -> slip when the
drive torque ``n K_m V_m - Gamma_coup`` leaves the static band) are located by a
binary search on a dyadic grid of the sample: the propagators ``Phi(Ts / 2^k)``,
``k = 0..levels`` are precomputed (``flexlink.sim.propagators``, cached per plant), and
an event is bracketed to ``Ts / 2^levels`` (about 1 ns at 1 ms). With zero friction no
event is ever searched and each sample is one exact ZOH step, identical to the linear
discretisation. Products are summed row by row from left to right (``row_sums``), the
order the compiled kernel repeats.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from flexlink.model.plant import FlexibleLinkPlant
from flexlink.sim.propagators import dyadic_propagators, plant_propagators, row_sums

STUCK = 0

__all__ = ["STUCK", "HybridStepper", "dyadic_propagators"]


@dataclass(frozen=True)
class HybridStepper:
    """Advances the rig by one sample; holds only precomputed matrices (no state)."""

    plant: FlexibleLinkPlant
    sample_time_s: float
    levels: int = 20

    def __post_init__(self) -> None:
        if not self.sample_time_s > 0:
            raise ValueError(f"sample_time_s must be positive, got {self.sample_time_s!r}")
        slip, locked = plant_propagators(
            self.plant.matrices(locked=False), self.plant.matrices(locked=True), self.sample_time_s, self.levels
        )
        object.__setattr__(self, "_slip", slip)
        object.__setattr__(self, "_locked", locked)
        object.__setattr__(self, "_coupling", np.asarray(self.plant.link.coupling_N_m, dtype=float))

    @property
    def propagators(self) -> tuple[tuple[np.ndarray, np.ndarray], tuple[np.ndarray, np.ndarray]]:
        """``((Phi_k, Gamma_k) slipping, (Phi_k, Gamma_k) locked)`` over ``Ts / 2^k``, ``k = 0..levels``."""
        return self._slip, self._locked

    @property
    def frictionless(self) -> bool:
        return self.plant.motor.coulomb_friction_N_m == 0.0 and self.plant.motor.breakaway_N_m == 0.0

    def drive_torque(self, x: np.ndarray, V_m: float, V_p: float = 0.0) -> float:
        """``n K_m V_m - Gamma_hub`` [N m]: what friction must hold while stuck."""
        hub = float(row_sums(self._coupling, x[2::2])) + self.plant.link.hub_pea_N_m_per_V * V_p
        return self.plant.motor.nKm_N_m_per_V * V_m - hub

    def advance(self, x: np.ndarray, regime: int, V_m: float, V_p: float, braked: bool) -> tuple[np.ndarray, int]:
        """One sample from ``x``. ``regime`` is 0 (stuck) or +/-1 (slipping direction).

        Voltages are saturated at the drive limits here, as the amplifiers would.
        Returns the new state and regime.
        """
        mot = self.plant.motor
        V_m = min(max(V_m, -mot.V_m_max), mot.V_m_max)
        V_p = min(max(V_p, -self.plant.V_p_max), self.plant.V_p_max)
        if braked:
            x = x.copy()
            x[1] = 0.0
            phi, gam = self._locked
            return row_sums(phi[0], x) + row_sums(gam[0], np.array([V_m, V_p, 0.0])), STUCK
        if self.frictionless:
            phi, gam = self._slip
            return row_sums(phi[0], x) + row_sums(gam[0], np.array([V_m, V_p, 0.0])), 1 if x[1] >= 0 else -1
        if regime == STUCK or x[1] == 0.0:
            regime = self._leave_rest(x, V_m, V_p)
            if regime == STUCK and x[1] != 0.0:
                x = x.copy()
                x[1] = 0.0
        return self._advance_with_events(x, regime, V_m, V_p)

    def _leave_rest(self, x: np.ndarray, V_m: float, V_p: float) -> int:
        torque = self.drive_torque(x, V_m, V_p)
        if abs(torque) > self.plant.motor.breakaway_N_m:
            return 1 if torque > 0 else -1
        return STUCK

    def _advance_with_events(self, x: np.ndarray, regime: int, V_m: float, V_p: float) -> tuple[np.ndarray, int]:
        full = 1 << self.levels
        fc = self.plant.motor.coulomb_friction_N_m
        fs = self.plant.motor.breakaway_N_m
        j = 0
        cap = full
        while j < full:
            size = min(cap, (j & -j) or full)
            k = self.levels - size.bit_length() + 1
            phi, gam = self._locked if regime == STUCK else self._slip
            u = np.array([V_m, V_p, regime * fc])
            x_try = row_sums(phi[k], x) + row_sums(gam[k], u)
            if regime == STUCK:
                event = abs(self.drive_torque(x_try, V_m, V_p)) > fs
            else:
                event = x_try[1] * regime <= 0.0
            if not event:
                x, j = x_try, j + size
                continue
            if size > 1:
                cap = size // 2
                continue
            x, j, cap = x_try, j + 1, full
            if regime == STUCK:
                regime = 1 if self.drive_torque(x, V_m, V_p) > 0 else -1
            else:
                x[1] = 0.0
                regime = self._leave_rest(x, V_m, V_p)
        return x, regime
