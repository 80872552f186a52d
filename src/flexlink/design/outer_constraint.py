"""Tip overshoot and peak motor voltage of a stage-1 move, as a constraint of the outer-loop search.

The first-mode criterion (``flexlink.design.outer``) alone finds ``C(s)`` that overshoot
the tip (about 0.1 rad on a 0.5 rad move for the paper's link, where eq. 17's pair does
not). So the search keeps only pairs whose linear ``step_rad`` move on the rig model
(``analysis.loops.stage1_closed_loop_plant``: decoupling of eq. 12, no friction) has a
tip overshoot ``max(theta_t) - step`` and a peak ``|V_m|`` no larger than those of the
paper's pair ``Kc = 0.84, lambda = 4.76`` with the same servo (tolerances:
``0.1 %`` of the step, ``1 %`` of the voltage).

The closed loop is affine in ``Kc`` and ``Kc lambda`` (``C = Kc + Kc lambda / s``), so
its matrices are assembled three times and combined per candidate; the move is the
exact ZOH discretisation of the unit step over ``STEPS`` samples of ``horizon_s``.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np
from scipy.linalg import expm

from flexlink.analysis.loops import stage1_closed_loop_plant
from flexlink.control.parameters import ControllerParameters, OuterLoopParameters
from flexlink.design.outer import PAPER_OUTER
from flexlink.model.plant import FlexibleLinkPlant

STEPS = 2000
OVERSHOOT_TOL_FRACTION = 1e-3
VOLTAGE_TOL_FRACTION = 1e-2
THETA_T, V_M = 2, 4  # outputs of stage1_closed_loop_plant


@dataclass(frozen=True)
class MoveMetrics:
    tip_overshoot_rad: float
    peak_V_m: float


class MoveConstraint:
    """``admissible(Kc, lambda)``: the move is no worse than with the paper's pair (module docstring)."""

    def __init__(self, plant: FlexibleLinkPlant, params: ControllerParameters, step_rad: float, horizon_s: float):
        def parts(kc: float, lam: float):
            sys = stage1_closed_loop_plant(plant, replace(params, outer=OuterLoopParameters(Kc=kc, lam=lam)))
            return (np.asarray(m, dtype=float) for m in (sys.A, sys.B, sys.C, sys.D))

        # (Kc, Kc lambda) = (1, 1), (2, 1), (1, 2) fix the affine parts without tiny coefficients
        a11, self.b, c11, self.d = parts(1.0, 1.0)
        a21, _, c21, _ = parts(2.0, 0.5)
        a12, _, c12, _ = parts(1.0, 2.0)
        self.a = (a11 - (a21 - a11) - (a12 - a11), a21 - a11, a12 - a11)
        self.c = (c11 - (c21 - c11) - (c12 - c11), c21 - c11, c12 - c11)
        self.step, self.dt = step_rad, horizon_s / STEPS
        self.paper = self.metrics(PAPER_OUTER.Kc, PAPER_OUTER.lam)
        self.max_overshoot = self.paper.tip_overshoot_rad + OVERSHOOT_TOL_FRACTION * step_rad
        self.max_V_m = self.paper.peak_V_m * (1.0 + VOLTAGE_TOL_FRACTION)

    def metrics(self, kc: float, lam: float) -> MoveMetrics:
        a = self.a[0] + kc * self.a[1] + kc * lam * self.a[2]
        c = self.c[0] + kc * self.c[1] + kc * lam * self.c[2]
        n = a.shape[0]
        aug = np.zeros((n + 1, n + 1))
        aug[:n, :n], aug[:n, n:] = a * self.dt, self.b * self.dt
        e = expm(aug)
        phi, gam = e[:n, :n], e[:n, n] * self.step
        x = np.zeros(n)
        rows = c[[THETA_T, V_M]]
        feed = self.d[[THETA_T, V_M], 0] * self.step
        peak_tip, peak_v = -np.inf, 0.0
        for _ in range(STEPS):
            y = rows @ x + feed
            peak_tip = max(peak_tip, y[0])
            peak_v = max(peak_v, abs(y[1]))
            if not np.all(np.isfinite(y)) or abs(y[0]) > 1e3 * self.step:
                return MoveMetrics(np.inf, np.inf)
            x = phi @ x + gam
        return MoveMetrics(float(peak_tip - self.step), float(peak_v))

    def admissible(self, kc: float, lam: float) -> bool:
        m = self.metrics(kc, lam)
        return m.tip_overshoot_rad <= self.max_overshoot and m.peak_V_m <= self.max_V_m
