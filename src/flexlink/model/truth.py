"""The truth rig: a high-fidelity simulated rig to test a design before it meets hardware.

Compared with the 4-mode identified model the controllers were designed on, the truth
rig has

* ``n_modes`` (default 10 on the paper's link; a user's link keeps its own
  ``PhysicalParameters.n_modes``) Euler-Bernoulli modes from physics (``flexlink.model.physical``;
  the default link is the paper's, calibrated by ``flexlink.model.calibrate``: modes 1-4
  match eqs. 24 and 26, higher modes are pure beam theory with the last identified damping),
* an optional payload change (``tip_mass_ratio``, ``mu = m / (rho L)``),
* the PEA's distortion of the strain reading (``strain_distortion``),
* Coulomb / static friction of the motor (``friction``),
* motor and PEA amplifier saturation (``saturation``: the plant's ``V_m_max``, ``V_p_max``),
* encoder quantisation, strain-gauge noise and offset, vibrometer noise, range and field
  of view (``sensors``, ``flexlink.model.sensors``),
* a computation delay of ``command_delay_samples`` samples (default 1: the command
  computed from the samples at ``t_k`` is applied at ``t_k+1``).

Every effect is a parameter with a documented default and can be switched off
(``TruthRig.ideal()`` switches all of them off). ``truth_rig(config)`` returns what
``flexlink.sim.simulator.simulate`` needs::

    rig = truth_rig(TruthRig(tip_mass_ratio=0.5))
    result = simulate(rig.plant, controller, 0.5, 10.0, sensors=rig.sensors,
                      command_delay_samples=rig.command_delay_samples)
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import NamedTuple

from flexlink.control.controller import TwoStageController
from flexlink.model.calibrate import paper_physical_parameters
from flexlink.model.physical import PhysicalParameters, physical_platform
from flexlink.model.plant import FlexibleLinkPlant
from flexlink.model.sensors import SensorParameters, TruthSensors
from flexlink.sim.result import SimulationResult
from flexlink.sim.simulator import SetPoints, simulate

UNLIMITED_V = 1e9  # amplifier limit used when saturation is switched off [V]
DEFAULT_MODES = 10  # modes of the default truth rig (the paper's link)


@dataclass(frozen=True, kw_only=True)
class TruthRig:
    """Configuration of the truth rig (module docstring); defaults are the realistic rig.

    ``physical``: the link (None: ``paper_physical_parameters()``); ``n_modes`` (>= 1):
    None takes ``physical.n_modes`` (``DEFAULT_MODES`` for the paper's link); a value that
    differs from a given ``physical.n_modes`` is an error, so the number of modes has one
    source (``truth_rig(config, n_modes=k)`` changes both); ``tip_mass_ratio``: payload
    ``m / (rho L)`` (None: that of ``physical``);
    ``sensors``: ``SensorParameters`` (``SensorParameters.ideal()`` for exact readings);
    ``saturation``, ``friction``, ``strain_distortion``: switches;
    ``command_delay_samples``: computation delay (0 = none).
    """

    physical: PhysicalParameters | None = None
    n_modes: int | None = None
    tip_mass_ratio: float | None = None
    sensors: SensorParameters = field(default_factory=SensorParameters)
    saturation: bool = True
    friction: bool = True
    strain_distortion: bool = True
    command_delay_samples: int = 1

    def __post_init__(self) -> None:
        n = self.n_modes
        if n is not None and (isinstance(n, bool) or not isinstance(n, int) or n < 1):
            raise ValueError(f"TruthRig.n_modes must be an integer >= 1 or None, got {n!r}")
        if n is not None and self.physical is not None and n != self.physical.n_modes:
            raise ValueError(
                f"TruthRig.n_modes = {n} conflicts with physical.n_modes = {self.physical.n_modes}: "
                f"give the number of modes once (physical.replace(n_modes={n}), or leave TruthRig.n_modes out)"
            )
        if self.tip_mass_ratio is not None:
            mu = float(self.tip_mass_ratio)
            if not math.isfinite(mu) or mu < 0:
                raise ValueError(f"TruthRig.tip_mass_ratio must be a non-negative number or None, got {mu!r}")
        d = self.command_delay_samples
        if isinstance(d, bool) or not isinstance(d, int) or d < 0:
            raise ValueError(f"TruthRig.command_delay_samples must be an integer >= 0, got {d!r}")
        for name in ("saturation", "friction", "strain_distortion"):
            if not isinstance(getattr(self, name), bool):
                raise ValueError(f"TruthRig.{name} must be true or false, got {getattr(self, name)!r}")

    @classmethod
    def ideal(cls, **kwargs: object) -> TruthRig:
        """Every effect off except the extra modes and the vibrometer's field of view."""
        base: dict[str, object] = {
            "sensors": SensorParameters.ideal(),
            "saturation": False,
            "friction": False,
            "strain_distortion": False,
            "command_delay_samples": 0,
        }
        return cls(**(base | kwargs))  # type: ignore[arg-type]

    def physical_parameters(self) -> PhysicalParameters:
        """The link with this rig's modes, payload and switches applied."""
        p = self.physical or paper_physical_parameters()
        changes: dict[str, object] = {"n_modes": self.modes, "vibrometer_window_rad": self._window(p)}
        if self.tip_mass_ratio is not None:
            changes["tip_mass_kg"] = float(self.tip_mass_ratio) * p.rho_kg_per_m * p.length_m
        if not self.saturation:
            changes |= {"V_m_max": UNLIMITED_V, "V_p_max": UNLIMITED_V}
        if not self.friction:
            changes |= {"coulomb_friction_N_m": 0.0, "static_friction_N_m": None}
        if not self.strain_distortion:
            changes["strain_pea_N_m_per_V"] = 0.0
        return p.replace(**changes)

    @property
    def modes(self) -> int:
        """The number of modes this rig simulates (class docstring)."""
        if self.n_modes is not None:
            return self.n_modes
        return DEFAULT_MODES if self.physical is None else self.physical.n_modes

    def _window(self, p: PhysicalParameters) -> float:
        w = self.sensors.vibrometer_window_rad
        return w if w > 0 else p.vibrometer_window_rad


class TruthRigSetup(NamedTuple):
    """What ``simulate`` needs: the plant, the sensor model and the command delay."""

    plant: FlexibleLinkPlant
    sensors: TruthSensors
    command_delay_samples: int

    def simulate(self, controller: TwoStageController, reference: SetPoints, duration_s: float) -> SimulationResult:
        """``flexlink.sim.simulator.simulate`` on this rig."""
        return simulate(
            self.plant,
            controller,
            reference,
            duration_s,
            sensors=self.sensors,
            command_delay_samples=self.command_delay_samples,
        )


def truth_rig(config: TruthRig | None = None, **overrides: object) -> TruthRigSetup:
    """Plant, sensors and delay of the truth rig ``config`` (default ``TruthRig()``), fields overridden by keyword."""
    config = config or TruthRig()
    if overrides:
        values = {name: getattr(config, name) for name in TruthRig.__dataclass_fields__}
        unknown = set(overrides) - set(values)
        if unknown:
            raise ValueError(f"TruthRig has no field(s) {sorted(unknown)}")
        n = overrides.get("n_modes")
        physical = overrides.get("physical", values["physical"])
        if n is not None and isinstance(physical, PhysicalParameters):
            # an explicit number of modes applies to the given link (one source: physical.n_modes)
            overrides = overrides | {"physical": physical.replace(n_modes=n), "n_modes": None}
        config = TruthRig(**(values | overrides))  # type: ignore[arg-type]
    plant = physical_platform(config.physical_parameters(), name="truth")
    return TruthRigSetup(plant, TruthSensors(config.sensors), config.command_delay_samples)
