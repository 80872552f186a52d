"""Shared, cached test cases of the design tests (no tests here).

Links other than the paper's are built from Euler-Bernoulli physics
(``flexlink.model.beam``): ``k_i = w_i^2 gamma_i^2`` (eq. 24 residues), ``n_i = phi_i(L) b_i``
with ``b_i`` the modal gain of a PEA patch on the first tenth of the link (eq. 26
residues), and a modest damping ratio. The paper-like beam (tip-mass ratio 0.02) has
the paper's first frequency 6.59 rad/s and ``k_1 ~ 5``, ``|n_1| ~ 0.015`` as in eqs. (24),
(26); the others change one thing each.
"""

from __future__ import annotations

import functools
import math

from flexlink.config.model_file import load_model, plant_from_model, resolve_model
from flexlink.design.design import DesignReport, design_controller
from flexlink.model.beam import BeamParameters, beam_modes
from flexlink.model.identified import IdentifiedLink, IdentifiedMode

PAPER_BETA1 = 1.8393  # first root of the frequency equation at mu = 0.02 (docs/paper-notes.md)
RHO_KG_M = 0.336  # gives k_1 ~ 5 like eq. (24)
PEA_N_M_PER_V = 0.00418  # gives |n_1| ~ 0.015 like eq. (26)


def beam_link(
    tip_mass_ratio: float = 0.02, stiffness: float = 1.0, n_modes: int = 4, zeta: float = 0.003
) -> IdentifiedLink:
    """Identified model of a clamped beam with tip mass; ``stiffness`` scales EI (paper-like = 1)."""
    length = 1.0
    ei = stiffness * (6.59 / PAPER_BETA1**2) ** 2 * RHO_KG_M * length**4
    modes = beam_modes(BeamParameters(RHO_KG_M, ei, length, tip_mass_ratio * RHO_KG_M * length), n_modes)
    pea = modes.pea_gains(0.0, 0.1 * length, PEA_N_M_PER_V)
    out = []
    for w, g, phi, b in zip(modes.omega_rad_s, modes.gamma, modes.phi_tip, pea, strict=True):
        den = (1.0, 2.0 * zeta * w, w * w)
        out.append(IdentifiedMode(coupling_gain=w * w * g * g, coupling_den=den, piezo_gain=phi * b, piezo_den=den))
    return IdentifiedLink(motor_gain=39.26, motor_pole=4.24, modes=tuple(out))


LINKS = {
    "stiffer": lambda: beam_link(stiffness=4.0),
    "heavier_payload": lambda: beam_link(tip_mass_ratio=0.5),
    "six_modes": lambda: beam_link(stiffness=0.45, n_modes=6),
}


@functools.cache
def paper_report() -> DesignReport:
    """``flexlink design --model paper`` in memory."""
    ident, extras = resolve_model("paper")
    return design_controller(ident, plant_from_model(ident, extras), extras.design, name=extras.name)


@functools.cache
def link_report(name: str) -> DesignReport:
    ident = LINKS[name]()
    return design_controller(ident, name=name)


def omega_ts_ok(ident: IdentifiedLink, ts: float) -> bool:
    return all(math.sqrt(m.piezo_den[2]) * ts <= 0.5 for m in ident.modes)


__all__ = ["LINKS", "beam_link", "link_report", "load_model", "paper_report"]
