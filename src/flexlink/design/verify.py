"""Every design checked on a link with at least 12 modes, both stages, mode by mode.

The link is the beam-theory extrapolation of the identified model
(``flexlink.design.spillover.extrapolated_plant``, the same physics as a physical
model file). Stage 1 runs on the moving link (continuous loop of Fig. 3 with the
decoupling of eq. 12, ``analysis.loops.stage1_closed_loop_plant``), stage 2 on the braked
link (continuous, sampled, and sampled with one sample of delay). The damping each
stage gives to each mode is that of the closed-loop pole pair paired with the mode's
open-loop pair (minimum total distance in the upper half plane).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.optimize import linear_sum_assignment

from flexlink.analysis import loops
from flexlink.control.parameters import ControllerParameters
from flexlink.design.spillover import Extrapolation, SpilloverLoop


def paired_damping(closed: np.ndarray, omegas: np.ndarray, zetas: np.ndarray) -> np.ndarray:
    """Damping of the closed-loop pole paired with each open-loop mode ``-z w + j w sqrt(1 - z^2)``."""
    up = closed[closed.imag > 1e-9]
    targets = -zetas * omegas + 1j * omegas * np.sqrt(1.0 - zetas**2)
    rows, cols = linear_sum_assignment(np.abs(targets[:, None] - up[None, :]) / omegas[:, None])
    out = np.full(omegas.size, np.nan)
    out[rows] = loops.damping(up[cols])
    return out


@dataclass(frozen=True)
class Verification:
    """Stability and per-mode damping of both stages on the extended link."""

    n_modes: int
    omega_rad_s: np.ndarray
    open_loop: np.ndarray
    stage1_stable: bool
    stage1: np.ndarray
    stage2_stable: bool
    stage2_sampled_stable: bool
    stage2_delayed_stable: bool
    stage2: np.ndarray

    @property
    def stable(self) -> bool:
        return self.stage1_stable and self.stage2_stable and self.stage2_sampled_stable and self.stage2_delayed_stable

    def as_dict(self) -> dict[str, object]:
        return {
            "n_modes": self.n_modes,
            "stable": self.stable,
            "stage1_stable": self.stage1_stable,
            "stage2_stable_continuous": self.stage2_stable,
            "stage2_stable_sampled": self.stage2_sampled_stable,
            "stage2_stable_sampled_delayed": self.stage2_delayed_stable,
            "modes": [
                {
                    "mode": i + 1,
                    "omega_rad_s": float(w),
                    "open_loop": float(z0),
                    "stage1": float(z1),
                    "stage2": float(z2),
                }
                for i, (w, z0, z1, z2) in enumerate(
                    zip(self.omega_rad_s, self.open_loop, self.stage1, self.stage2, strict=True)
                )
            ],
        }


def verify(ext: Extrapolation, params: ControllerParameters) -> Verification:
    """Both stages of ``params`` on the extended link ``ext`` (module docstring)."""
    w, z = ext.omega_rad_s, ext.zeta
    s1 = loops.hidden_origin_mode_removed(loops.poles(loops.stage1_closed_loop_plant(ext.plant, params)))
    loop = SpilloverLoop(ext, params.piezo, params.sample_time_s, params.method)
    kp = params.piezo.kp
    s2 = loop.continuous_poles(kp)
    return Verification(
        n_modes=int(w.size),
        omega_rad_s=w,
        open_loop=z,
        stage1_stable=bool(np.max(s1.real) < 0),
        stage1=paired_damping(s1, w, z),
        stage2_stable=bool(np.max(s2.real) < 0),
        stage2_sampled_stable=bool(np.max(loop.loop.poles(kp).real) < 0),
        stage2_delayed_stable=bool(np.max(loop.delayed.poles(kp).real) < 0),
        stage2=paired_damping(s2, w, z),
    )
