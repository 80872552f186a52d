"""Fit physical parameters to an identified link (eqs. 21, 24, 26) and report the residuals.

What the identified transfer functions fix, and how (beam theory, ``flexlink.model.beam``):

1. Frequency ratios -> tip-mass ratio ``mu = m/(rho L)`` (eq. 24 ratios, as
   ``platform.implied_tip_mass_ratio``, so that the tip participations ``p_i`` are those
   of ``paper_platform()``).
2. Frequency scale -> ``EI/(rho L^4)``: log least squares of ``w_i = (beta_i L)^2
   sqrt(EI/(rho L^4))`` on the eq. (26) frequencies (the ones the rig model uses).
3. Coupling residues ``k_i = w_i^2 gamma_i^2 = (EI/L) kappa_i(mu)`` (eq. 24) -> ``EI/L``
   by log least squares; the residual per mode is what beam physics cannot give.
4. PEA residues ``n_i = phi_i(L) b_i = k_p phi_i(L) (phi_i'(x2) - phi_i'(x1))``
   (eq. 26) -> patch end ``x2`` and moment constant ``k_p`` by least squares on the
   relative residuals (``x1`` given, 0 for a patch at the root as in the paper).
5. Damping ratios: per mode from eq. (26). Motor (eq. 21): ``n K_m = gain J0``,
   ``nu = pole J0`` for the given ``J0`` (not identifiable, as in ``paper_platform``).
   That ``J0`` is the identified model's: the rig's motor also carries the residual
   inertia ``J_r`` of the modes beyond the identified ones (``flexlink.model.physical``),
   so the physical hub inertia is ``J0 - J_r``. The calibrated ``n``-mode plant then has
   the identified motor, and a truth rig with more modes the beam's total inertia.

The length ``L`` is not identifiable either (it only converts ``w(L)`` to an angle).
Per-mode correction factors ``k_i^id / k_i^beam`` and ``n_i^id / n_i^beam`` close the
residues exactly; ``CalibrationResult.params`` carries them, ``physics_only`` does not.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
from scipy.optimize import linear_sum_assignment, minimize_scalar

from flexlink.control.parameters import ControllerParameters
from flexlink.model.beam import BeamParameters, beam_modes, frequency_parameters
from flexlink.model.identified import IdentifiedLink, paper_identified_link
from flexlink.model.physical import PhysicalParameters
from flexlink.model.physical_file import save_physical_parameters
from flexlink.model.plant import FlexibleLinkPlant
from flexlink.model.platform import implied_tip_mass_ratio

if TYPE_CHECKING:
    from flexlink.config.model_file import ModelExtras


@dataclass(frozen=True)
class CalibrationResult:
    """Fitted parameters and residuals (``model / identified - 1`` per mode)."""

    params: PhysicalParameters
    tip_mass_ratio: float
    frequency_residual_eq24: np.ndarray
    frequency_residual_eq26: np.ndarray
    coupling_residual: np.ndarray
    piezo_residual: np.ndarray

    @property
    def coupling_correction(self) -> np.ndarray:
        """Factors ``k_i^id / k_i^beam`` that close the eq. (24) residues."""
        return np.asarray(self.params.coupling_correction)

    @property
    def pea_correction(self) -> np.ndarray:
        """Factors ``n_i^id / n_i^beam`` that close the eq. (26) residues."""
        return np.asarray(self.params.pea_correction)

    @property
    def physics_only(self) -> PhysicalParameters:
        """The fitted link without per-mode corrections (pure Euler-Bernoulli)."""
        return self.params.replace(coupling_correction=(), pea_correction=())

    def summary(self) -> dict[str, object]:
        """Plain numbers for reports and the parameter file's ``[calibration]`` table."""
        return {
            "tip_mass_ratio": self.tip_mass_ratio,
            "frequency_residual_eq24": self.frequency_residual_eq24.tolist(),
            "frequency_residual_eq26": self.frequency_residual_eq26.tolist(),
            "coupling_residual_beam_only": self.coupling_residual.tolist(),
            "piezo_residual_beam_only": self.piezo_residual.tolist(),
            "coupling_correction": self.coupling_correction.tolist(),
            "pea_correction": self.pea_correction.tolist(),
        }


def _fit_patch(phi_tip: np.ndarray, slope_at, x1: float, L: float, n_id: np.ndarray) -> tuple[float, float]:
    """``(x2, k_p)`` minimising ``sum ((k_p g_i(x2) - n_i) / n_i)^2``, ``g_i = phi_i(L)(phi_i'(x2) - phi_i'(x1))``."""

    def solve(x2: float) -> tuple[float, float]:
        r = phi_tip * (slope_at(x2) - slope_at(x1)) / n_id
        kp = float(np.sum(r) / np.sum(r * r))
        return float(np.sum((kp * r - 1.0) ** 2)), kp

    grid = x1 + (L - x1) * np.linspace(0.002, 1.0, 500)
    costs = np.array([solve(x)[0] for x in grid])
    k = int(np.argmin(costs))
    lo, hi = grid[max(k - 1, 0)], grid[min(k + 1, grid.size - 1)]
    res = minimize_scalar(lambda x: solve(x)[0], bounds=(lo, hi), method="bounded", options={"xatol": 1e-10 * L})
    x2 = float(res.x) if res.fun <= costs[k] else float(grid[k])
    return x2, solve(x2)[1]


def calibrate(
    identified_model: IdentifiedLink,
    *,
    length_m: float = 1.0,
    J0_kg_m2: float = 0.1,
    pea_x1_m: float = 0.0,
    coulomb_friction_N_m: float = 0.02,
    static_friction_N_m: float | None = None,
    V_m_max: float = 10.0,
    V_p_max: float = 100.0,
    vibrometer_window_rad: float = 0.01,
) -> CalibrationResult:
    """Physical parameters of ``identified_model`` (module docstring); defaults as ``paper_platform()``.

    The rig data the transfer functions do not fix (``length_m``, ``J0_kg_m2``, friction,
    voltage limits, vibrometer window) are copied into the result as given;
    ``calibrate_model`` takes them from a model file's ``[physical]`` and ``[limits]``.
    """
    ident = identified_model
    n = ident.n_modes
    if n < 2:
        raise ValueError("calibrate needs at least two identified modes (frequency ratios fix the tip mass)")
    if not (math.isfinite(length_m) and length_m > 0):
        raise ValueError(f"length_m must be a positive number of metres, got {length_m!r}")
    if not (math.isfinite(pea_x1_m) and 0.0 <= pea_x1_m < length_m):
        raise ValueError(f"pea_x1_m must lie in [0, length_m) = [0, {length_m}) m, got {pea_x1_m!r}")
    w24 = np.sqrt([m.coupling_den[2] for m in ident.modes])
    w26 = ident.omega_rad_s
    k_id = np.array([m.coupling_gain for m in ident.modes])
    n_id = np.array([m.piezo_gain for m in ident.modes])

    mu = implied_tip_mass_ratio(ident)
    bL = frequency_parameters(mu, n)
    scale = float(np.exp(np.mean(np.log(w26 / bL**2))))  # sqrt(EI / (rho L^4)) [rad/s]
    unit = beam_modes(BeamParameters(1.0, 1.0, 1.0, mu), n)  # rho = EI = L = 1
    kappa = unit.omega_rad_s**2 * unit.gamma**2  # k_i / (EI/L)
    EI_per_L = float(np.exp(np.mean(np.log(k_id / kappa))))
    EI = EI_per_L * length_m
    rho = EI / (scale**2 * length_m**4)
    beam = BeamParameters(rho, EI, length_m, mu * rho * length_m)
    modes = beam_modes(beam, n)

    def slope_at(x: float) -> np.ndarray:
        return modes.slope(np.array([x]))[:, 0]

    x2, kp = _fit_patch(modes.phi_tip, slope_at, pea_x1_m, length_m, n_id)
    k_beam = modes.omega_rad_s**2 * modes.gamma**2
    n_beam = modes.pea_gains(pea_x1_m, x2, kp) * modes.phi_tip
    if np.any(np.sign(n_beam) != np.sign(n_id)):
        raise ValueError(
            f"the PEA residues of eq. (26) {n_id.tolist()} cannot be matched in sign by a patch on "
            f"[{pea_x1_m}, x2] m (best fit gives {n_beam.tolist()}): check pea_x1_m and the mode order"
        )
    # the identified motor carries the residual inertia of the modes beyond n (module docstring)
    residual = beam.tip_mass_kg * length_m**2 + rho * length_m**3 / 3.0 - float(np.sum(modes.gamma**2))
    if J0_kg_m2 <= residual:
        raise ValueError(
            f"J0_kg_m2 = {J0_kg_m2} kg m^2 is below the residual inertia {residual:.3g} kg m^2 of the modes "
            f"beyond the {n} identified ones: give the identified model's hub inertia (eq. 21), which includes it"
        )
    params = PhysicalParameters(
        rho_kg_per_m=rho,
        EI_N_m2=EI,
        length_m=length_m,
        tip_mass_kg=mu * rho * length_m,
        J0_kg_m2=J0_kg_m2 - max(residual, 0.0),
        nu_N_m_s_per_rad=ident.motor_pole * J0_kg_m2,
        nKm_N_m_per_V=ident.motor_gain * J0_kg_m2,
        coulomb_friction_N_m=coulomb_friction_N_m,
        static_friction_N_m=static_friction_N_m,
        V_m_max=V_m_max,
        pea_x1_m=pea_x1_m,
        pea_x2_m=x2,
        pea_moment_N_m_per_V=kp,
        V_p_max=V_p_max,
        n_modes=n,
        zeta=tuple(m.damping_ratio for m in ident.modes),
        damping_rule="hold",
        coupling_correction=tuple(k_id / k_beam),
        pea_correction=tuple(n_id / n_beam),
        vibrometer_window_rad=vibrometer_window_rad,
    )
    w_beam = modes.omega_rad_s
    return CalibrationResult(
        params=params,
        tip_mass_ratio=mu,
        frequency_residual_eq24=w_beam / w24 - 1.0,
        frequency_residual_eq26=w_beam / w26 - 1.0,
        coupling_residual=k_beam / k_id - 1.0,
        piezo_residual=n_beam / n_id - 1.0,
    )


def calibrate_model(identified_model: IdentifiedLink, extras: ModelExtras, pea_x1_m: float = 0.0) -> CalibrationResult:
    """``calibrate`` with the rig data of a model file (``flexlink.config.model_file.load_model``).

    Hub inertia, friction (Coulomb and static), length, vibrometer window and the voltage
    limits come from the file's ``[physical]`` and ``[limits]`` tables, so that
    ``save_calibration`` writes the user's values, not the defaults.
    """
    phys, limits = extras.physical, extras.limits
    return calibrate(
        identified_model,
        length_m=phys.length_m,
        J0_kg_m2=phys.J0_kg_m2,
        pea_x1_m=pea_x1_m,
        coulomb_friction_N_m=phys.coulomb_friction_N_m,
        static_friction_N_m=phys.static_friction_N_m,
        V_m_max=limits.V_m_max,
        V_p_max=limits.V_p_max,
        vibrometer_window_rad=phys.vibrometer_window_rad,
    )


@dataclass(frozen=True)
class PoleComparison:
    """Closed-loop poles of a reference and a candidate plant, paired one to one (upper half plane)."""

    stage1_reference: np.ndarray
    stage1_candidate: np.ndarray
    stage2_reference: np.ndarray
    stage2_candidate: np.ndarray

    @staticmethod
    def _residual(ref: np.ndarray, cand: np.ndarray) -> np.ndarray:
        return np.abs(cand - ref) / np.abs(ref)

    @property
    def stage1_residual(self) -> np.ndarray:
        """``|p - p_ref| / |p_ref|`` per stage-1 pole."""
        return self._residual(self.stage1_reference, self.stage1_candidate)

    @property
    def stage2_residual(self) -> np.ndarray:
        """``|p - p_ref| / |p_ref|`` per stage-2 pole."""
        return self._residual(self.stage2_reference, self.stage2_candidate)

    @property
    def max_residual(self) -> float:
        return float(max(np.max(self.stage1_residual), np.max(self.stage2_residual)))


def _paired(ref: np.ndarray, cand: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    from flexlink.analysis.loops import upper_half

    r, c = upper_half(ref), upper_half(cand)
    if r.size != c.size:
        raise ValueError(f"the plants have different closed-loop orders ({r.size} vs {c.size} poles)")
    cost = np.abs(r[:, None] - c[None, :]) / np.abs(r)[:, None]
    rows, cols = linear_sum_assignment(cost)
    return r[rows], c[cols]


def compare_closed_loop_poles(
    reference: FlexibleLinkPlant, candidate: FlexibleLinkPlant, controller: ControllerParameters
) -> PoleComparison:
    """Stage-1 (Fig. 3) and stage-2 (Fig. 4) closed-loop poles of both plants under ``controller``."""
    from flexlink.analysis import loops

    def stage1(plant: FlexibleLinkPlant) -> np.ndarray:
        return loops.hidden_origin_mode_removed(loops.poles(loops.stage1_closed_loop_plant(plant, controller)))

    def stage2(plant: FlexibleLinkPlant) -> np.ndarray:
        return loops.poles(loops.stage2_closed_loop(loops.stage2_plant_rig(plant), controller.piezo))

    s1 = _paired(stage1(reference), stage1(candidate))
    s2 = _paired(stage2(reference), stage2(candidate))
    return PoleComparison(s1[0], s1[1], s2[0], s2[1])


def save_calibration(result: CalibrationResult, path: str | Path, source: str = "identified model") -> None:
    """Write the calibrated parameters as a physical-parameter file (``[calibration]`` holds the residuals)."""
    header = (
        f"flexlink physical parameters calibrated to {source} (eqs. 21, 24, 26).",
        "Load with flexlink.model.physical_file.load_physical_parameters; build with physical_platform.",
    )
    save_physical_parameters(result.params, path, header, {"calibration": result.summary()})


@lru_cache(maxsize=1)
def paper_physical_parameters() -> PhysicalParameters:
    """The paper's link calibrated to eqs. (21), (24), (26) with ``calibrate`` (4 modes, corrections on)."""
    return calibrate(paper_identified_link()).params
