"""Outer loop ``C(s) = Kc (s + lambda) / s`` (eq. 17): first-mode poles as far left as possible.

The loop (Fig. 3, eq. 25) on the identified model with exact decoupling (eq. 12)::

    theta_m* = theta_t* - C(s) Gamma_coup,   Gamma_coup = sum_i k_i s^2 / den_i theta_m  (eq. 24)
    theta_m  = K / (s (s + p)) V_c,          V_c = C1 (theta_m* - theta_m) - C2 theta_m

State ``[theta_m, omega_m, x_1, x_1', ..., w_1, w_2]``: ``x_i'' + d1_i x_i' + d0_i x_i =
theta_m''`` gives ``Gamma_coup = sum k_i x_i``, and the integral in ``C`` is
``int Gamma_coup = sum k_i (omega_m - x_i' - d1_i x_i) / d0_i`` (from rest). Writing it
so drops the uncontrollable pole at the origin that a separate integrator state would
carry (``flexlink.analysis.loops.hidden_origin_mode_removed``): the realisation is
minimal and ``2 n + 4`` poles remain.

Criterion. At ``Kc = 0`` the poles are the servo's ``-a, -a, -b, -b`` and the link's
open-loop modes. The *first-mode poles* are the four that start at the servo's
dominant pair ``-b, -b`` and at mode 1's pair, followed by continuity along
``Kc: 0 -> Kc`` (``tracking.follow``): on the paper's rig they end at
``-2.97 +/- 0.39j`` and ``-4.88 +/- 17.6j`` and exchange roles on the way (the servo
pair and the mode interact), so the four are treated as one set. The criterion is
the slowest decay rate among them, ``J = min |Re p|``, to be maximised with every
closed-loop pole stable. ``Kc, lambda > 0`` keeps ``C`` a PI on ``Gamma_coup``, the
passivity argument of [17] (``int Gamma_coup`` to ``theta_m``).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from scipy.optimize import minimize

from flexlink.control.parameters import OuterLoopParameters, ServoParameters
from flexlink.design.servo import servo_characteristic
from flexlink.design.spec import DesignError
from flexlink.design.tracking import follow, label_poles
from flexlink.model.identified import IdentifiedLink

PAPER_OUTER = OuterLoopParameters(Kc=0.84, lam=4.76)
FIRST = 0  # group label of the first-mode poles
FAST = 1  # group label of the servo's fast pair
GRID_POINTS = 17
MAX_FOLLOW_EVALS = 500
"""Eigenvalue solves per criterion evaluation at most (the search's cost bound; typical: 30)."""


def stage1_matrix(ident: IdentifiedLink, servo: ServoParameters, Kc: float, lam: float) -> np.ndarray:
    """Closed-loop state matrix of stage 1 (module docstring), ``2 n + 4`` states."""
    n = ident.n_modes
    size = 2 * n + 4
    iw1, iw2 = 2 * n + 2, 2 * n + 3
    k = np.array([m.coupling_gain for m in ident.modes])
    d1 = np.array([m.coupling_den[1] for m in ident.modes])
    d0 = np.array([m.coupling_den[2] for m in ident.modes])
    gamma = np.zeros(size)
    gamma[2 : 2 * n + 2 : 2] = k
    integral = np.zeros(size)
    integral[1] = np.sum(k / d0)
    integral[2 : 2 * n + 2 : 2] = -k * d1 / d0
    integral[3 : 2 * n + 2 : 2] = -k / d0
    theta = np.zeros(size)
    theta[0] = 1.0
    e = -theta - Kc * gamma - Kc * lam * integral  # theta_m* - theta_m without the reference
    v_c = servo.a2 * e - servo.b1 * theta
    v_c[iw1] += 1.0
    K, p = ident.motor_gain, ident.motor_pole
    alpha = K * v_c
    alpha[1] -= p
    a = np.zeros((size, size))
    a[0, 1] = 1.0
    a[1] = alpha
    for i in range(n):
        q, dq = 2 + 2 * i, 3 + 2 * i
        a[q, dq] = 1.0
        a[dq] = alpha
        a[dq, q] -= d0[i]
        a[dq, dq] -= d1[i]
    g = servo.g
    a[iw1] = (servo.a1 - g * servo.a2) * e + (g * servo.b1 - servo.b0) * theta
    a[iw1, iw1] -= g
    a[iw1, iw2] += 1.0
    a[iw2] = servo.a0 * e
    return a


def stage1_labels(ident: IdentifiedLink, servo: ServoParameters, lam: float) -> tuple[np.ndarray, np.ndarray]:
    """Open-loop (``Kc = 0``) poles and their group labels: ``FIRST``, ``FAST``, ``10 + i`` for mode i."""
    p0 = np.linalg.eigvals(stage1_matrix(ident, servo, 0.0, lam))
    servo_roots = np.roots(servo_characteristic(servo, ident.motor_gain, ident.motor_pole))
    servo_roots = servo_roots[np.argsort(np.abs(servo_roots))]
    groups = [
        (FIRST, np.concatenate([servo_roots[:2], np.roots(ident.modes[0].coupling_den)])),
        (FAST, servo_roots[2:]),
    ]
    groups += [(10 + i, np.roots(m.coupling_den)) for i, m in enumerate(ident.modes) if i > 0]
    return p0, label_poles(p0, groups)


class Stage1Poles:
    """Closed-loop poles of stage 1 for any ``(Kc, lambda)``, followed from ``Kc = 0``.

    The open-loop poles do not depend on ``lambda`` (``C = 0``), so they and their labels
    are computed once.
    """

    def __init__(self, ident: IdentifiedLink, servo: ServoParameters) -> None:
        self.ident, self.servo = ident, servo
        self.p0, self.labels = stage1_labels(ident, servo, 1.0)

    def __call__(self, Kc: float, lam: float) -> np.ndarray:
        path = lambda t: stage1_matrix(self.ident, self.servo, t * Kc, lam)  # noqa: E731
        return follow(path, self.labels, self.p0, max_evals=MAX_FOLLOW_EVALS)

    def criterion(self, Kc: float, lam: float) -> float:
        """``min |Re p|`` over the first-mode poles; ``-max Re p`` (<= 0) if the loop is unstable."""
        p1 = self(Kc, lam)
        worst = float(np.max(p1.real))
        if worst >= 0.0:
            return -worst if worst > 0 else -1e-12
        return float(np.min(-p1[self.labels == FIRST].real))


def stage1_poles(
    ident: IdentifiedLink, servo: ServoParameters, outer: OuterLoopParameters
) -> tuple[np.ndarray, np.ndarray]:
    """Closed-loop poles of stage 1 and their labels (``FIRST``, ``FAST``, ``10 + i`` for mode i)."""
    tracker = Stage1Poles(ident, servo)
    return tracker(outer.Kc, outer.lam), tracker.labels


def first_mode_criterion(ident: IdentifiedLink, servo: ServoParameters, Kc: float, lam: float) -> float:
    """The criterion of the module docstring at ``(Kc, lambda)``."""
    return Stage1Poles(ident, servo).criterion(Kc, lam)


@dataclass(frozen=True)
class OuterDesign:
    """Optimum of the criterion, the grid it started from, and the paper's values."""

    parameters: OuterLoopParameters
    criterion_per_s: float
    fixed: bool
    paper_criterion_per_s: float
    grid_Kc: np.ndarray
    grid_lambda: np.ndarray
    grid_criterion: np.ndarray


def _scales(ident: IdentifiedLink) -> tuple[float, float]:
    """``Kc`` scale ``1/k_1`` (C turns N m into rad) and ``lambda`` scale ``w_1``."""
    return 1.0 / ident.modes[0].coupling_gain, ident.modes[0].omega_rad_s


def design_outer(
    ident: IdentifiedLink,
    servo: ServoParameters,
    fixed: tuple[float, float] | None = None,
    progress: Callable[[str, int, int], None] | None = None,
    admissible: Callable[[float, float], bool] | None = None,
) -> OuterDesign:
    """Maximise the first-mode criterion over ``Kc, lambda > 0`` (or check ``fixed = (Kc, lambda)``).

    A log grid (``Kc k_1`` and ``lambda / w_1`` over four decades) finds the region,
    Nelder-Mead on ``log Kc, log lambda`` (so both stay positive) refines the best two
    grid points. ``admissible(Kc, lambda)``: a constraint (the move's tip overshoot and
    peak voltage, ``outer_constraint``); it is evaluated only where the criterion beats
    the best admissible value found so far (it cannot change the optimum elsewhere).
    """
    tracker = Stage1Poles(ident, servo)
    kc_scale, lam_scale = _scales(ident)
    grid_kc = kc_scale * np.geomspace(1e-2, 1e2, GRID_POINTS)
    grid_lam = lam_scale * np.geomspace(1e-2, 1e2, GRID_POINTS)
    paper = tracker.criterion(PAPER_OUTER.Kc, PAPER_OUTER.lam)
    if fixed is not None:
        kc, lam = fixed
        if not (kc > 0 and lam > 0):
            raise DesignError(
                f"passivity condition violated: C(s) = Kc (s + lambda)/s needs Kc > 0 and lambda > 0, "
                f"got Kc = {kc:g}, lambda = {lam:g}"
            )
        value = tracker.criterion(kc, lam)
        if value <= 0:
            raise DesignError(
                f"the stage-1 loop is unstable with Kc = {kc:g}, lambda = {lam:g} "
                f"(a pole at Re = {-value:.3g} 1/s); leave outer_Kc/outer_lambda out to optimise them"
            )
        empty = np.zeros((0, 0))
        return OuterDesign(OuterLoopParameters(kc, lam), value, True, paper, grid_kc, grid_lam, empty)
    total = GRID_POINTS + 2
    rows = []
    for i, kc in enumerate(grid_kc):
        rows.append([tracker.criterion(kc, lam) for lam in grid_lam])
        if progress:
            progress("outer loop", i + 1, total)
    grid = np.array(rows)
    if np.max(grid) <= 0:
        raise DesignError(
            "no outer loop C(s) = Kc (s + lambda)/s with Kc, lambda > 0 makes stage 1 stable on this model "
            "(searched Kc k_1 and lambda/w_1 in [0.01, 100]); check the signs of coupling_gain and the motor model"
        )

    best_ok = [-math.inf]

    def cost(x: np.ndarray) -> float:
        kc, lam = math.exp(x[0]), math.exp(x[1])
        value = tracker.criterion(kc, lam)
        if admissible is None or value <= best_ok[0]:
            return -value
        if admissible(kc, lam):
            best_ok[0] = value
            return -value
        return 1.0  # worse than any stable admissible point (those cost < 0)

    starts = []
    for flat in np.argsort(grid, axis=None)[::-1]:
        i, j = np.unravel_index(flat, grid.shape)
        if grid[i, j] <= 0 or len(starts) == 2:
            break
        if admissible is None or admissible(grid_kc[i], grid_lam[j]):
            starts.append((i, j))
            best_ok[0] = max(best_ok[0], grid[i, j])
    if not starts:
        raise DesignError(
            "no outer loop C(s) on the search grid keeps the tip overshoot and peak motor voltage of the move "
            "within the paper's pair's; use --outer-constraint off, or fix --outer-kc and --outer-lambda"
        )
    best = None
    for i, j in starts:
        x0 = np.log([grid_kc[i], grid_lam[j]])
        res = minimize(cost, x0, method="Nelder-Mead", options={"xatol": 1e-4, "fatol": 1e-5, "maxfev": 300})
        if best is None or res.fun < best.fun:
            best = res
        if progress:
            progress("outer loop", total - 1, total)
    if progress:
        progress("outer loop", total, total)
    kc, lam = (float(v) for v in np.exp(best.x))
    value = -float(best.fun)
    if admissible is not None and not admissible(kc, lam):
        i, j = starts[0]
        kc, lam, value = float(grid_kc[i]), float(grid_lam[j]), float(grid[i, j])
    return OuterDesign(OuterLoopParameters(kc, lam), value, False, paper, grid_kc, grid_lam, grid)
