"""An identified link with its uncertainties: what ``flexlink.identify`` returns.

``IdentifiedLinkEstimate`` *is* an ``IdentifiedLink`` (eqs. 21, 24, 26; usable with
``plant_from_identified`` and ``save_model``) carrying an ``Uncertainty``: one standard
deviation per parameter, 95 % intervals (``+/- 1.96 std``), the rig's command delay and
friction as seen by the fits, and the fit figures of merit on held-out data.
"""

from __future__ import annotations

from dataclasses import dataclass, field

from flexlink.model.identified import IdentifiedLink

Z95 = 1.96


@dataclass(frozen=True)
class ModeUncertainty:
    """Standard deviations of one mode's eq. (24) and eq. (26) parameters."""

    coupling_gain: float
    coupling_omega_rad_s: float
    coupling_zeta: float
    piezo_gain: float
    piezo_omega_rad_s: float
    piezo_zeta: float
    coupling_from_piezo: bool = False
    """The mode was too weak in ``Gamma_coup``: its eq. (24) denominator is the eq. (26) one."""
    piezo_from_coupling: bool = False
    """The mode was too weak in ``v_tip``: its eq. (26) denominator is the eq. (24) one."""


@dataclass(frozen=True)
class Uncertainty:
    """Standard deviations and figures of merit of an identification."""

    motor_gain: float
    motor_pole: float
    modes: tuple[ModeUncertainty, ...]
    delay_samples: int
    friction_N_m: float
    """Coulomb friction estimated by the motor fit, ``f J0`` with the assumed ``J0``."""
    strain_offset_N_m: float
    fit_percent: dict[str, float] = field(default_factory=dict)
    """``100 (1 - |y - y_hat| / |y - mean y|)`` on the held-out part of each log, per output."""
    held_out_fraction: float = 0.2
    notes: tuple[str, ...] = ()


@dataclass(frozen=True)
class IdentifiedLinkEstimate(IdentifiedLink):
    """``IdentifiedLink`` plus ``uncertainty`` (module docstring)."""

    uncertainty: Uncertainty | None = field(default=None, compare=False)

    def plain(self) -> IdentifiedLink:
        """The same link without the uncertainty."""
        return IdentifiedLink(self.motor_gain, self.motor_pole, self.modes)
