"""Build the rig model from identified transfer functions (eqs. 21, 24, 26).

The identified data fix, per mode (docs/paper-notes.md, section 9)::

    k_i = -c_i gamma_i            eq. (24): Gamma_coup / theta_m residue
    n_i = phi_i(L) beta_i         eq. (26): v_tip / V_p residue

but not the tip participation ``p_i = phi_i(L) gamma_i / L`` that the tip angle
``theta_t = theta_m + w(L)/L`` (eq. 8) needs. It comes from Euler-Bernoulli theory:
the identified frequency ratios imply a tip-mass ratio ``mu = m/(rho L)``
(``beam.fit_tip_mass_ratio``), and the clamped beam with that tip mass gives ``p_i``
(``beam.tip_participations``; about 1.13, -0.169, 0.057, -0.027 on the paper's rig).

The modal scale is fixed by the theory's ``k_i = w_i^2 gamma_i^2`` (mass-normalised
modes), so ``gamma_i = sqrt(k_i)/w_i``, ``c_i = -k_i/gamma_i``,
``phi_i(L) = p_i L / gamma_i`` and ``beta_i = n_i / phi_i(L)``. Any other scale gives the
same outputs. Each mode has one state pair (frequency and damping from eq. 26, the
identification with the motor braked that stage 2 acts on), shared by both stages.
"""

from __future__ import annotations

import numpy as np

from flexlink.model import beam
from flexlink.model.identified import IdentifiedLink, paper_identified_link
from flexlink.model.plant import FlexibleLinkPlant, ModalLink, MotorParameters


def implied_tip_mass_ratio(ident: IdentifiedLink) -> float:
    """Tip-mass ratio ``m/(rho L)`` whose beam frequency ratios match the identified ones.

    The eq. (24) frequencies are used (ratios 6.29, 17.59, 34.61 on the paper's rig,
    mu ~ 0.019, docs/paper-notes.md); eq. (26)'s give mu ~ 0.026 and p_i within 2 %.
    """
    w = np.sqrt([m.coupling_den[2] for m in ident.modes])
    if w.size < 2:
        return 0.0
    return beam.fit_tip_mass_ratio(w[1:] / w[0])


def plant_from_identified(
    ident: IdentifiedLink,
    motor: MotorParameters | None = None,
    length_m: float = 1.0,
    tip_participation: np.ndarray | None = None,
    V_p_max: float = 100.0,
    vibrometer_window_rad: float = 0.01,
    name: str = "identified",
) -> FlexibleLinkPlant:
    """The rig model of an identified link (see the module docstring)."""
    motor = motor or MotorParameters(drive_gain_rad_s2_per_V=ident.motor_gain, viscous_per_s=ident.motor_pole)
    if not np.isclose(motor.drive_gain_rad_s2_per_V, ident.motor_gain) or not np.isclose(
        motor.viscous_per_s, ident.motor_pole
    ):
        raise ValueError(
            "motor.drive_gain_rad_s2_per_V and motor.viscous_per_s must match the identified motor "
            f"(gain {ident.motor_gain}, pole {ident.motor_pole})"
        )
    mu = implied_tip_mass_ratio(ident)
    if tip_participation is None:
        tip_participation = beam.tip_participations(mu, ident.n_modes)
    p = np.asarray(tip_participation, dtype=float)
    k = np.array([m.coupling_gain for m in ident.modes])
    n = np.array([m.piezo_gain for m in ident.modes])
    w = ident.omega_rad_s
    zeta = np.array([m.damping_ratio for m in ident.modes])
    gamma = np.sqrt(k) / w
    phi_tip = p * length_m / gamma
    link = ModalLink(
        omega_rad_s=w,
        zeta=zeta,
        gamma=gamma,
        coupling_N_m=-k / gamma,
        pea_gain_per_V=n / phi_tip,
        phi_tip_m=phi_tip,
        length_m=length_m,
    )
    return FlexibleLinkPlant(
        motor=motor,
        link=link,
        V_p_max=V_p_max,
        vibrometer_window_rad=vibrometer_window_rad,
        name=name,
        notes={"tip_mass_ratio": mu},
    )


def paper_platform(
    coulomb_friction_N_m: float = 0.02,
    J0_kg_m2: float = 0.1,
    length_m: float = 1.0,
    V_m_max: float = 10.0,
    V_p_max: float = 100.0,
) -> FlexibleLinkPlant:
    """The paper's identified platform (eqs. 21, 24, 26) as a rig model.

    Defaults, documented because the paper does not give them: hub inertia
    ``J0 = 0.1 kg m^2`` (with exact decoupling, eq. 12, the closed loop does not depend
    on it; it scales the friction's effect), Coulomb friction 0.02 N m (0.5 % of the
    torque at 1 V), link length 1 m (it only converts ``w(L)`` to the tip angle),
    motor drive +/-10 V, PEA amplifier +/-100 V.
    """
    ident = paper_identified_link()
    motor = MotorParameters(
        drive_gain_rad_s2_per_V=ident.motor_gain,
        viscous_per_s=ident.motor_pole,
        J0_kg_m2=J0_kg_m2,
        coulomb_friction_N_m=coulomb_friction_N_m,
        V_m_max=V_m_max,
    )
    return plant_from_identified(ident, motor, length_m=length_m, V_p_max=V_p_max, name="paper")
