"""Stage 2 robust to the modes the model leaves out (spillover), from beam theory.

A real link has more modes than the identified ones. The braked-link model of eq. (26)
is extended by Euler-Bernoulli theory: ``flexlink.model.calibrate.calibrate`` fits
the tip-mass ratio the identified frequency ratios imply, the stiffness scale and the
PEA patch to the identified data; the fitted beam then gives the frequencies, signs
and gains of modes ``n + 1 ...`` (``extrapolated_plant``). Their damping is not
identifiable: by default the last identified ratio is held (the worst plausible case:
real links damp higher modes more), or ``damping`` sets it.

Why the plain bank destabilises the next mode: above its band the last filter
``F_n ~ sigma_n B_n / s`` leaks a small in-phase part ``sigma_n B_n^2 / w^2`` whose
sign is that of mode ``n``, while mode ``n + 1``'s piezo gain has the opposite sign
(the signs alternate along the beam), so the leak is positive feedback on it (the
paper's link: mode 5 at 378 rad/s is unstable for ``K_p > 18.6``). The shaping beyond
the last filter is a narrow band-pass (``B = SHAPING_BANDWIDTH w``) on each
extrapolated mode up to ``COVER_RATIO`` times the last identified frequency, signed
by the extrapolated piezo gain: it turns the leak on those modes into damping, and
being narrow it neither overlaps the identified modes' bands nor leaks much further up.

``K_p`` then maximises the minimum damping on the identified model (sampled loop) under
the constraint that the sampled loop on the extrapolated model (at least ``MIN_MODES``
modes, and every mode up to ``COVER_RATIO`` x the last) is stable with every
oscillatory pole damped at least ``MARGIN_FRACTION`` times the assumed damping of the
unmodelled modes (spillover may take at most half of it), and still stable at
``GAIN_MARGIN`` times the gain. The loops checked are the continuous one, the sampled
one and the sampled one with a sample of computation delay.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from flexlink.control.bandpass import check_reach
from flexlink.control.parameters import PiezoParameters
from flexlink.design.stage2_loops import SampledStage2, sampled_mode_damping, stable_range
from flexlink.model.calibrate import calibrate
from flexlink.model.identified import IdentifiedLink
from flexlink.model.physical import physical_modes, physical_platform
from flexlink.model.plant import FlexibleLinkPlant

MIN_MODES = 12
"""The extrapolated link has at least this many modes (and every mode up to ``COVER_RATIO`` x the last)."""
COVER_RATIO = 3.0
"""Shaping filters on every extrapolated mode up to ``COVER_RATIO`` x the last identified one, and the next."""
SHAPING_BANDWIDTH = 0.2
"""Relative bandwidth ``B / w`` of the shaping band-passes."""
MARGIN_FRACTION = 0.5
"""Every pole of the extrapolated loops keeps at least this fraction of the unmodelled modes' damping."""
GAIN_MARGIN = 1.25
"""... and the extrapolated loops stay stable up to ``GAIN_MARGIN`` times the chosen ``K_p``."""


@dataclass(frozen=True)
class Extrapolation:
    """The extended link: its rig model, frequencies, piezo residues and damping per mode."""

    plant: FlexibleLinkPlant
    omega_rad_s: np.ndarray
    piezo_residue: np.ndarray
    zeta: np.ndarray
    n_identified: int
    tip_mass_ratio: float

    @property
    def unmodelled_damping(self) -> float:
        return float(np.min(self.zeta[self.n_identified :]))


def extrapolated_plant(
    ident: IdentifiedLink, n_modes: int | None = None, damping: float | None = None
) -> Extrapolation:
    """Beam-theory extension of ``ident`` (module docstring); ``ValueError`` when the fit is impossible."""
    cal = calibrate(ident)
    w_last = ident.omega_rad_s[-1]
    n = max(MIN_MODES, ident.n_modes + 1) if n_modes is None else int(n_modes)
    params = cal.params.replace(n_modes=n)
    while physical_modes(params).modes.omega_rad_s[-1] < COVER_RATIO * w_last:
        n += 2
        params = params.replace(n_modes=n)
    zeta = tuple(m.damping_ratio for m in ident.modes)
    if damping is not None:
        zeta = zeta + (float(damping),) * (n - len(zeta))
    params = params.replace(zeta=zeta, damping_rule="hold")
    pm = physical_modes(params)
    plant = physical_platform(params, name="extrapolated")
    return Extrapolation(plant, pm.modes.omega_rad_s, pm.piezo_residue, pm.zeta, ident.n_modes, cal.tip_mass_ratio)


def narrow_bandpass(omega_rad_s: float, sign: float) -> tuple[tuple[float, float], tuple[float, float, float]]:
    """``sign B s / (s^2 + B s + w^2)``, ``B = SHAPING_BANDWIDTH w``: unit peak gain at ``w``."""
    bw = SHAPING_BANDWIDTH * omega_rad_s
    return (math.copysign(bw, sign), 0.0), (1.0, bw, omega_rad_s**2)


def shaped_bank(
    bank: PiezoParameters, ext: Extrapolation, w_last: float, sample_time_s: float, method: str
) -> PiezoParameters:
    """``bank`` plus a narrow band-pass per extrapolated mode up to ``COVER_RATIO * w_last`` and the next one.

    Only filters within the sampled filters' reach (``control.bandpass.check_reach``) are added.
    """
    w_extra = ext.omega_rad_s[ext.n_identified :]
    n_extra = ext.piezo_residue[ext.n_identified :]
    count = min(int(np.sum(w_extra <= COVER_RATIO * w_last)) + 1, w_extra.size)
    extra = []
    for w, n in zip(w_extra[:count], n_extra[:count], strict=True):
        f = narrow_bandpass(w, n)
        try:
            check_reach(*f, sample_time_s, method)
        except ValueError:
            break
        extra.append(f)
    return PiezoParameters(filters=tuple(bank.filters) + tuple(extra), kp=bank.kp)


def braked_v_tip(plant: FlexibleLinkPlant):
    """``V_p -> v_tip`` of a rig model with the motor braked."""
    from flexlink.analysis.loops import stage2_plant_rig

    return stage2_plant_rig(plant)


@dataclass(frozen=True)
class SpilloverCheck:
    """Stage 2 on the extrapolated link at one gain: per-mode damping and the stable ``K_p`` range."""

    n_modes: int
    kp: float
    stable: bool
    mode_damping: np.ndarray
    n_identified: int
    stable_kp_range: tuple[float, float]
    continuous_stable_kp_range: tuple[float, float]
    required_damping: float

    @property
    def modelled_min_damping(self) -> float:
        return float(np.min(self.mode_damping[: self.n_identified]))

    @property
    def unmodelled_min_damping(self) -> float:
        return float(np.min(self.mode_damping[self.n_identified :]))

    def as_dict(self) -> dict[str, object]:
        return {
            "n_modes": self.n_modes,
            "kp": self.kp,
            "stable": self.stable,
            "modelled_min_damping": self.modelled_min_damping,
            "unmodelled_min_damping": self.unmodelled_min_damping,
            "required_unmodelled_damping": self.required_damping,
            "mode_damping": self.mode_damping.tolist(),
            "stable_kp_range_sampled_delayed": list(self.stable_kp_range),
            "stable_kp_range_continuous": list(self.continuous_stable_kp_range),
        }


def _damped(p: np.ndarray, required: float) -> bool:
    if np.max(p.real) >= 0:
        return False
    osc = p[np.abs(p.imag) > 1e-6]
    return bool(np.min(-osc.real / np.abs(osc)) >= required) if osc.size else True


class SpilloverLoop:
    """Stage 2 on the extrapolated link: the ``K_p`` constraint and the report.

    The constraint holds on three loops: continuous, sampled, and sampled with one
    sample of computation delay (a real rig's, and the truth rig's default).
    """

    def __init__(self, ext: Extrapolation, piezo: PiezoParameters, sample_time_s: float, method: str) -> None:
        self.ext, self.piezo = ext, piezo
        g = braked_v_tip(ext.plant)
        self.g = g
        self.loop = SampledStage2(g, piezo, sample_time_s, method)
        self.delayed = SampledStage2(g, piezo, sample_time_s, method, delay_samples=1)
        self.required = MARGIN_FRACTION * ext.unmodelled_damping

    def continuous_poles(self, kp: float) -> np.ndarray:
        from flexlink.analysis.loops import poles, stage2_closed_loop

        return poles(stage2_closed_loop(self.g, self.piezo, kp))

    def admissible(self, kp: float) -> bool:
        """Every loop damped at least ``required`` at ``kp`` and stable at ``GAIN_MARGIN * kp``."""
        loops = (self.loop.poles, self.delayed.poles, self.continuous_poles)
        return all(_damped(f(kp), self.required) for f in loops) and all(
            np.max(f(GAIN_MARGIN * kp).real) < 0 for f in loops
        )

    def check(self, kp: float) -> SpilloverCheck:
        """Per-mode damping (sampled loop), stability of all three loops, stable ranges (delayed, continuous)."""
        damping = sampled_mode_damping(self.loop, kp, self.ext.omega_rad_s)
        stable = all(np.max(f(kp).real) < 0 for f in (self.loop.poles, self.delayed.poles, self.continuous_poles))
        top = 1e3 * max(kp, 1.0)
        probe = kp if stable else 1e-6 * max(kp, 1.0)
        ranges = []
        for f in (self.delayed.poles, self.continuous_poles):
            ranges.append(stable_range(f, probe, top) if np.max(f(probe).real) < 0 else (0.0, 0.0))
        n = self.ext.omega_rad_s.size
        return SpilloverCheck(n, kp, stable, damping, self.ext.n_identified, ranges[0], ranges[1], self.required)


@dataclass(frozen=True)
class RobustStage2:
    """The spillover-robust stage 2: shaped bank, checks on the extrapolated link, the paper's 153 there."""

    extrapolation: Extrapolation
    piezo: PiezoParameters
    loop: SpilloverLoop
    check: SpilloverCheck
    unshaped_check: SpilloverCheck
    paper_check: SpilloverCheck
    damping_assumption: str

    def as_dict(self) -> dict[str, object]:
        ext = self.extrapolation
        return {
            "extrapolation": {
                "method": "Euler-Bernoulli beam calibrated on the identified modes (tip mass, stiffness, PEA patch)",
                "tip_mass_ratio": ext.tip_mass_ratio,
                "n_modes": int(ext.omega_rad_s.size),
                "omega_rad_s": ext.omega_rad_s.tolist(),
                "piezo_residue": ext.piezo_residue.tolist(),
                "damping": ext.zeta.tolist(),
                "damping_assumption": self.damping_assumption,
            },
            "shaping_filters": len(self.piezo.filters) - ext.n_identified,
            "shaping_bandwidth_ratio": SHAPING_BANDWIDTH,
            "margin": (
                f"every pole of the extrapolated loops (continuous, sampled, sampled + 1 sample delay) damped >= "
                f"{MARGIN_FRACTION:g} x the unmodelled modes' damping = {self.loop.required:.3g}, and stable up to "
                f"{GAIN_MARGIN:g} x K_p"
            ),
            "design": self.check.as_dict(),
            "without_shaping": self.unshaped_check.as_dict(),
            "paper_kp_153": self.paper_check.as_dict(),
        }


def robust_stage2(
    ident: IdentifiedLink, bank: PiezoParameters, ext: Extrapolation, sample_time_s: float, method: str
) -> tuple[PiezoParameters, SpilloverLoop]:
    """The shaped bank and its constraint loop on the extended link ``ext`` (module docstring)."""
    shaped = shaped_bank(bank, ext, float(ident.omega_rad_s[-1]), sample_time_s, method)
    return shaped, SpilloverLoop(ext, shaped, sample_time_s, method)


def spillover_report(
    loop: SpilloverLoop,
    piezo: PiezoParameters,
    bank: PiezoParameters,
    sample_time_s: float,
    method: str,
    damping: float | None,
) -> RobustStage2:
    """Checks of the design, of the unshaped bank at the same ``K_p``, and of the paper's ``K_p = 153``."""
    ext = loop.ext
    unshaped = SpilloverLoop(ext, bank, sample_time_s, method)
    paper = unshaped.check(153.0)
    assumption = "held from the last identified mode" if damping is None else f"set to {damping:g}"
    return RobustStage2(ext, piezo, loop, loop.check(piezo.kp), unshaped.check(piezo.kp), paper, assumption)
