"""The robust set: the plants every tuned candidate (and every compared controller) must handle.

From a link model (identified transfer functions, eqs. 21, 24, 26) the set holds

* the nominal rig model of the model file (``plant_from_model``);
* the nominal rig making moves ``move_factors`` times the tuned one (default 0.4x and
  2x: 0.2 rad and 1 rad for a 0.5 rad move), so that a controller tuned for one move
  is not fitted to that move alone (friction weighs more in a short move, a long one
  asks for more voltage);
* the same link with the tip payload scaled by each factor in ``payload_factors``
  (default 0.5, 0.75, 1.5 and 2: the extremes and two payloads between them, since a
  controller fitted to the extremes alone can fail between them): the link's physics is calibrated to the model
  (``flexlink.model.calibrate``) and the payload mass changed, which moves every
  frequency, coupling and PEA gain consistently;
* the truth rig (``flexlink.model.truth``) with ``truth_modes`` modes (default 12) at the
  nominal payload and at the lightest and heaviest payload: unmodelled modes (spillover), the PEA's
  distortion of the strain reading, friction, one sample of computation delay, and its
  sensors (encoder quantisation, strain and vibrometer noise, the vibrometer's range),
  which the compiled kernel simulates too.
"""

from __future__ import annotations

from dataclasses import dataclass

from flexlink.config.model_file import ModelExtras, motor_from_model, plant_from_model
from flexlink.model.calibrate import calibrate
from flexlink.model.identified import IdentifiedLink
from flexlink.model.physical import PhysicalParameters, physical_platform
from flexlink.model.plant import FlexibleLinkPlant
from flexlink.model.sensors import TruthSensors
from flexlink.model.truth import TruthRig, truth_rig

DEFAULT_PAYLOAD_FACTORS = (0.5, 0.75, 1.5, 2.0)
DEFAULT_MOVE_FACTORS = (0.4, 2.0)
DEFAULT_TRUTH_MODES = 12


@dataclass(frozen=True)
class RobustCase:
    """One plant of the robust set; ``sensors`` is the truth rig's sensor model (None: exact)."""

    name: str
    plant: FlexibleLinkPlant
    command_delay_samples: int = 0
    payload_factor: float = 1.0
    truth: bool = False
    sensors: TruthSensors | None = None
    move_factor: float = 1.0
    """The move of this case is ``move_factor`` times the tuned one."""


def physical_of_model(ident: IdentifiedLink, extras: ModelExtras) -> PhysicalParameters:
    """The link's physics calibrated to the model, with the model file's rig data and limits."""
    motor = motor_from_model(ident, extras)
    params = calibrate(
        ident,
        length_m=extras.physical.length_m,
        J0_kg_m2=motor.J0_kg_m2,
        coulomb_friction_N_m=motor.coulomb_friction_N_m,
        V_m_max=extras.limits.V_m_max,
        V_p_max=extras.limits.V_p_max,
        vibrometer_window_rad=extras.physical.vibrometer_window_rad,
    ).params
    if motor.static_friction_N_m is not None:
        params = params.replace(static_friction_N_m=motor.static_friction_N_m)
    return params


def robust_set(
    ident: IdentifiedLink,
    extras: ModelExtras,
    payload_factors: tuple[float, ...] = DEFAULT_PAYLOAD_FACTORS,
    truth_modes: int | None = DEFAULT_TRUTH_MODES,
    move_factors: tuple[float, ...] = DEFAULT_MOVE_FACTORS,
) -> list[RobustCase]:
    """Nominal first, then the other moves, the payload variants, then the truth rig (module docstring).

    The truth rig runs at the nominal payload and at the lightest and heaviest of ``payload_factors``.
    """
    for f in payload_factors:
        if not (f > 0):
            raise ValueError(f"payload factors must be positive multiples of the nominal payload, got {f!r}")
    for f in move_factors:
        if not (f > 0):
            raise ValueError(f"move factors must be positive multiples of the tuned move, got {f!r}")
    nominal = plant_from_model(ident, extras)
    cases = [RobustCase("nominal", nominal)]
    cases += [RobustCase(f"move x{f:g}", nominal, move_factor=f) for f in move_factors]
    phys = physical_of_model(ident, extras)
    mu0 = phys.tip_mass_ratio
    for f in payload_factors:
        plant = physical_platform(phys.with_tip_mass_ratio(f * mu0), name=f"payload x{f:g}")
        cases.append(RobustCase(f"payload x{f:g}", plant, payload_factor=f))
    if truth_modes:
        truth_payloads = tuple(sorted({min(payload_factors), max(payload_factors)} - {1.0})) if payload_factors else ()
        for f in (1.0, *truth_payloads):
            rig = truth_rig(TruthRig(physical=phys.replace(n_modes=int(truth_modes)), tip_mass_ratio=f * mu0))
            name = f"truth {truth_modes} modes" + ("" if f == 1.0 else f", payload x{f:g}")
            cases.append(RobustCase(name, rig.plant, rig.command_delay_samples, f, True, rig.sensors))
    return cases


__all__ = [
    "DEFAULT_MOVE_FACTORS",
    "DEFAULT_PAYLOAD_FACTORS",
    "DEFAULT_TRUTH_MODES",
    "RobustCase",
    "physical_of_model",
    "robust_set",
]
