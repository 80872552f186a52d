"""The simulated rig's physics, shared by ``SimRig`` and the HIL emulator.

One ``RigPlant`` is the state of the plant model (``flexlink.model.plant``) advanced
one sample at a time by ``HybridStepper`` (exact ZOH, stick-slip events) with the
command held over the sample, and the sensors sampled at the sample instants exactly
as ``flexlink.sim.simulator.simulate`` samples them: the strain reading sees the PEA
voltage in force, the vibrometer is valid within the plant's window of its aim.
"""

from __future__ import annotations

import numpy as np

from flexlink.control.controller import Measurement
from flexlink.model.plant import FlexibleLinkPlant
from flexlink.sim.propagators import row_sums
from flexlink.sim.simulator import IdealSensors, SensorModel
from flexlink.sim.stepper import STUCK, HybridStepper


class RigPlant:
    """Plant state, held inputs and sample counter of a simulated rig."""

    def __init__(
        self,
        plant: FlexibleLinkPlant,
        sample_time_s: float,
        sensors: SensorModel | None = None,
        x0: np.ndarray | None = None,
        stepper: HybridStepper | None = None,
    ) -> None:
        self.plant = plant
        self.sample_time_s = float(sample_time_s)
        if stepper is None:
            stepper = HybridStepper(plant, self.sample_time_s)
        elif stepper.plant is not plant or stepper.sample_time_s != self.sample_time_s:
            raise ValueError("stepper was built for another plant or sample time")
        self.stepper = stepper
        self.sensors = sensors if sensors is not None else IdealSensors(plant.vibrometer_window_rad)
        self._c_out, self._d_out = plant.output_matrices()
        self.x = np.zeros(plant.n_states) if x0 is None else np.array(x0, dtype=float)
        if self.x.shape != (plant.n_states,):
            raise ValueError(f"x0 must have {plant.n_states} entries, got {self.x.shape}")
        self.regime = STUCK
        self.k = 0
        """Index of the current sample (the state is the one at ``k * sample_time_s``)."""
        self.V_p_applied = 0.0
        self.aim_rad = 0.0

    def outputs(self) -> tuple[float, float, float, float]:
        """True ``(theta_m, gamma_coup, theta_t, v_tip)`` now."""
        y = row_sums(self._c_out, self.x) + self._d_out[:, 1] * self.V_p_applied
        return float(y[0]), float(y[1]), float(y[2]), float(y[3])

    def measure(self) -> Measurement:
        """The sensor readings at the current sample."""
        theta_m, gamma_coup, theta_t, v_tip = self.outputs()
        return self.sensors.measure(self.k, theta_m, gamma_coup, theta_t, v_tip, self.aim_rad)

    def advance(self, V_m: float, V_p: float, brake: bool) -> None:
        """One sample with ``V_m``, ``V_p`` [V] and the brake held (the drives saturate)."""
        self.x, self.regime = self.stepper.advance(self.x, self.regime, V_m, V_p, brake)
        self.V_p_applied = min(max(V_p, -self.plant.V_p_max), self.plant.V_p_max)
        self.k += 1
