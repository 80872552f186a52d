"""``SimRig``: the simulated plant behind the ``Rig`` interface, in the loop's process.

The plant's sample ``k`` is at ``t0 + k Ts`` in the loop's clock (``t0`` is the first
deadline, returned by ``start``). ``read(now_s)`` first advances the plant to the last
sample instant at or before ``now_s`` with the command held, so a loop that overruns
finds the plant moved on, as a physical rig would; then it returns the sensors at
that sample. With a real-time clock this is a real-time simulation; with
``flexlink.runtime.timing.VirtualClock`` it runs as fast as possible and a run
reproduces ``flexlink.sim.simulator.simulate`` sample for sample.
"""

from __future__ import annotations

import math

import numpy as np

from flexlink.model.plant import FlexibleLinkPlant
from flexlink.runtime.plant import RigPlant
from flexlink.runtime.rig import RigSample, SensorReading
from flexlink.sim.simulator import SensorModel
from flexlink.sim.stepper import HybridStepper

_EPS_SAMPLES = 1e-6


class SimRig:
    """A simulated rig (see the module docstring)."""

    def __init__(
        self,
        plant: FlexibleLinkPlant,
        sample_time_s: float = 1e-3,
        sensors: SensorModel | None = None,
        x0: np.ndarray | None = None,
        stepper: HybridStepper | None = None,
    ) -> None:
        self.rig_plant = RigPlant(plant, sample_time_s, sensors, x0, stepper)
        self.sample_time_s = self.rig_plant.sample_time_s
        self.t0_s = 0.0
        self._held = (0.0, 0.0, True)
        self._estop = False
        self._last_read_k = -1
        self.rejected_commands = 0
        """Non-finite commands refused (each replaced by motor off, brake on, PEA off)."""

    def describe(self) -> str:
        return f"sim ({self.rig_plant.plant.name} plant, Ts = {self.sample_time_s * 1e3:g} ms)"

    def start(self, now_s: float) -> float:
        self.t0_s = now_s + self.sample_time_s
        return self.t0_s

    def read(self, now_s: float) -> RigSample:
        rp = self.rig_plant
        target = math.floor((now_s - self.t0_s) / self.sample_time_s + _EPS_SAMPLES)
        while rp.k < target:
            rp.advance(*self._held)
        m = rp.measure()
        t_k = self.t0_s + rp.k * self.sample_time_s
        fresh = rp.k > self._last_read_k
        lost = max(0, rp.k - self._last_read_k - 1)
        self._last_read_k = rp.k
        return RigSample(
            seq=rp.k,
            theta_m=SensorReading(m.theta_m, t_k, math.isfinite(m.theta_m)),
            gamma_coup=SensorReading(m.gamma_coup, t_k, math.isfinite(m.gamma_coup)),
            v_tip=SensorReading(m.v_tip, t_k, bool(m.v_tip_valid)),
            fresh=fresh,
            lost=lost,
            estop=self._estop,
        )

    def write(self, V_m: float, V_p: float, brake: bool) -> None:
        if self._estop:
            return
        if not (math.isfinite(V_m) and math.isfinite(V_p)):
            self.rejected_commands += 1  # a drive refuses it: safe state for this sample
            self._held = (0.0, 0.0, True)
            return
        self._held = (float(V_m), float(V_p), bool(brake))

    def aim_vibrometer(self, theta_rad: float) -> None:
        self.rig_plant.aim_rad = float(theta_rad)

    def emergency_stop(self) -> None:
        self._estop = True
        self._held = (0.0, 0.0, True)

    def close(self) -> None:
        self._held = (0.0, 0.0, True)

    def true_outputs(self) -> tuple[float, float, float, float]:
        """True ``(theta_m, gamma_coup, theta_t, v_tip)`` of the simulated plant (not a sensor)."""
        return self.rig_plant.outputs()
