"""Stage 2 (Fig. 4): band-pass filter bank (eqs. 18-19, corrected) and the gain ``K_p``.

Filters (docs/paper-notes.md, section 1; they reproduce eq. 27 to 0.1 %)::

    F_i(s) = sigma_i B_i s / (s^2 + B_i s + (w_i^2 - B_i^2 / 4)),   B_i = w_i / sqrt(2)   (eq. 19)

with ``w_i^2`` the constant term of the mode's eq. (26) denominator. The control law is
``V_p = -K_p sum_i F_i(s) v_tip`` (negative feedback). Near ``w_i`` the filter is about
``sigma_i`` (unit gain, little phase), the plant ``n_i s / den_i``, so the mode feels a
modal force ``-K_p sigma_i n_i ...`` on its velocity: it is damped when
``sigma_i = sign(n_i)``. The sign of each filter is therefore taken from the sign of
the identified piezo gain ``n_i``; on the paper's data (``n = -, +, -, +``) this is the
``(-1)^i`` of eq. (18).

``K_p`` comes from the root locus of the 4n-state loop (state space, never polynomial
roots): the gain inside the stable range that maximises the minimum damping ratio of the
oscillatory closed-loop poles (``"damping"``) or the slowest decay rate ``min |Re p|``
(``"decay"``).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from scipy.optimize import minimize_scalar

from flexlink.analysis.loops import filter_bank as filter_bank_ss
from flexlink.control.bandpass import bandpass_section
from flexlink.control.parameters import PiezoParameters
from flexlink.design.spec import DesignError
from flexlink.design.stage2_loops import PolesAt, stable_range
from flexlink.design.tracking import damping_ratio, follow, label_poles
from flexlink.model.identified import IdentifiedLink

PAPER_KP = 153.0
MODE, FILTER = 10, 100  # group labels: MODE + i, FILTER + i


def bandpass(
    omega_rad_s: float, sign: float, bandwidth_factor: float = 1.0
) -> tuple[tuple[float, float], tuple[float, float, float]]:
    """``F(s) = sign B s / (s^2 + B s + w^2 - B^2/4)``, ``B = f w / sqrt(2)`` (eqs. 18-19: ``f = 1``)."""
    bw = bandwidth_factor * omega_rad_s / math.sqrt(2.0)
    return (math.copysign(bw, sign), 0.0), (1.0, bw, omega_rad_s**2 - bw * bw / 4.0)


def bandpass_bank(ident: IdentifiedLink, kp: float = 0.0, bandwidth_factor: float = 1.0) -> PiezoParameters:
    """One band-pass per identified mode (eqs. 18-19, signs from the piezo gains), gain ``kp``."""
    filters = tuple(bandpass(math.sqrt(m.piezo_den[2]), m.piezo_gain, bandwidth_factor) for m in ident.modes)
    return PiezoParameters(filters=filters, kp=kp)


def filter_bank(ident: IdentifiedLink, sample_time_s: float, method: str = "tustin") -> PiezoParameters:
    """``bandpass_bank`` (``kp = 0``), refusing modes whose band the sampled filters cannot hold.

    The discrete filters keep centre, bandwidth and peak gain (``flexlink.control.bandpass``)
    while the band's upper -3 dB edge lies below ``EDGE_LIMIT[method]`` x Nyquist; for
    the filters of eq. (19) that is a mode up to ``w Ts = 0.665 pi`` (2089 rad/s at 1 ms;
    ZOH: ``0.517 pi``).
    """
    bank = bandpass_bank(ident)
    for i, (num, den) in enumerate(bank.filters):
        w = ident.modes[i].omega_rad_s
        try:
            bandpass_section(num, den, sample_time_s, method)
        except ValueError as exc:
            raise DesignError(
                f"mode {i + 1} (w = {w:.4g} rad/s) is outside the filters' reach at Ts = {sample_time_s:g} s with "
                f"method {method}: {exc}, or leave the mode out of the model"
            ) from None
    return bank


def _filter_ss(piezo: PiezoParameters) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """``sum_i F_i`` as state-space matrices (input ``v_tip``): ``analysis.loops.filter_bank`` at unit gain."""
    bank = filter_bank_ss(piezo, 1.0)
    return tuple(np.asarray(m, dtype=float) for m in (bank.A, bank.B, bank.C, bank.D))


def stage2_matrix(ident: IdentifiedLink, piezo: PiezoParameters, kp: float) -> np.ndarray:
    """Closed-loop state matrix of ``V_p = -kp sum F_i v_tip`` around eq. (26) (braked motor)."""
    plant = ident.piezo_ss()
    ap, bp, cp = (np.asarray(m) for m in (plant.A, plant.B, plant.C))
    af, bf, cf, df = _filter_ss(piezo)
    return np.block([[ap - kp * bp @ df @ cp, -kp * bp @ cf], [bf @ cp, af]])


class Stage2Poles:
    """Closed-loop poles of stage 2 for any ``kp``, followed from ``kp = 0``.

    Labels: ``MODE + i`` for the poles that start at mode i (eq. 26), ``FILTER + i``
    for those that start at filter i.
    """

    def __init__(self, ident: IdentifiedLink, piezo: PiezoParameters) -> None:
        self.ident, self.piezo = ident, piezo
        self.p0 = np.linalg.eigvals(stage2_matrix(ident, piezo, 0.0))
        groups = [(MODE + i, np.roots(m.piezo_den)) for i, m in enumerate(ident.modes)]
        groups += [(FILTER + i, np.roots(den)) for i, (_, den) in enumerate(piezo.filters)]
        self.labels = label_poles(self.p0, groups)

    def __call__(self, kp: float) -> np.ndarray:
        return follow(lambda t: stage2_matrix(self.ident, self.piezo, t * kp), self.labels, self.p0)

    def mode_damping(self, kp: float) -> np.ndarray:
        """Damping ratio of each mode's closed-loop pair (the least damped of the pair)."""
        p = self(kp)
        return np.array([np.min(damping_ratio(p[self.labels == MODE + i])) for i in range(self.ident.n_modes)])


def objective(p: np.ndarray, kind: str) -> float:
    """``"damping"``: min damping of the oscillatory poles; ``"decay"``: ``min |Re p|``. ``-inf`` if unstable."""
    if np.max(p.real) >= 0:
        return -math.inf
    if kind == "decay":
        return float(np.min(-p.real))
    osc = p[np.abs(p.imag) > 1e-6]
    return float(np.min(damping_ratio(osc))) if osc.size else 1.0


@dataclass(frozen=True)
class PiezoDesign:
    """The chosen gain, its objective, the stable range and the paper's 153 for comparison.

    ``stable_kp_range`` is that of the loop ``K_p`` was chosen on (the sampled loop in
    ``design_controller``), ``continuous_stable_kp_range`` that of the continuous loop.
    """

    parameters: PiezoParameters
    kp_objective: str
    objective_value: float
    min_damping: float
    stable_kp_range: tuple[float, float]
    continuous_stable_kp_range: tuple[float, float]
    paper_kp: float
    paper_min_damping: float
    paper_objective_value: float
    fixed: bool
    grid_kp: np.ndarray
    grid_objective: np.ndarray


def design_kp(
    ident: IdentifiedLink,
    bank: PiezoParameters,
    kind: str = "damping",
    fixed_kp: float | None = None,
    poles_at: PolesAt | None = None,
    admissible: Callable[[float], bool] | None = None,
) -> PiezoDesign:
    """``K_p`` maximising ``objective`` on the root locus (or checks ``fixed_kp``).

    ``poles_at(kp)``: the loop's poles (default the continuous loop of eq. 26; the
    design passes the sampled loop, ``stage2_loops.SampledStage2.poles``).
    ``admissible(kp)``: an extra constraint (the spillover margin); gains where it is
    false score ``-inf``.
    """
    scale = float(np.min(ident.omega_rad_s / np.abs([m.piezo_gain for m in ident.modes])))

    def continuous_poles(kp: float) -> np.ndarray:
        return np.linalg.eigvals(stage2_matrix(ident, bank, kp))

    poles_at = poles_at or continuous_poles

    def score(kp: float) -> float:
        if admissible is not None and not admissible(kp):
            return -math.inf
        return objective(poles_at(kp), kind)

    grid = scale * np.geomspace(1e-4, 1e2, 241)
    values = np.array([score(k) for k in grid])
    if fixed_kp is not None:
        if not fixed_kp > 0:
            raise DesignError(f"kp = {fixed_kp:g} leaves stage 2 inactive; give a positive gain or leave kp out")
        kp, fixed = float(fixed_kp), True
        if objective(poles_at(kp), kind) == -math.inf:
            raise DesignError(
                f"the stage-2 loop is unstable at kp = {kp:g}; leave kp out to choose it on the root locus"
            )
    else:
        best = int(np.argmax(values))
        if not np.isfinite(values[best]):
            what = "and keeps the spillover margin" if admissible is not None else ""
            raise DesignError(
                f"no gain kp > 0 makes the stage-2 loop stable {what}: check the signs of piezo_gain"
                + (" or relax the spillover margin" if admissible is not None else "")
            )
        lo, hi = grid[max(best - 1, 0)], grid[min(best + 1, grid.size - 1)]

        def cost(k: float) -> float:
            value = score(k)
            return -value if math.isfinite(value) else 1e6

        res = minimize_scalar(cost, bounds=(lo, hi), method="bounded", options={"xatol": 1e-6 * grid[best]})
        kp = float(res.x) if -res.fun >= values[best] else float(grid[best])
        fixed = False
    stable = stable_range(poles_at, kp, 1e3 * scale)
    stable_c = stable if poles_at is continuous_poles else stable_range(continuous_poles, kp, 1e3 * scale)
    p = poles_at(kp)
    p153 = poles_at(PAPER_KP)
    return PiezoDesign(
        parameters=PiezoParameters(filters=bank.filters, kp=kp),
        kp_objective=kind,
        objective_value=objective(p, kind),
        min_damping=objective(p, "damping"),
        stable_kp_range=(float(stable[0]), float(stable[1])),
        continuous_stable_kp_range=(float(stable_c[0]), float(stable_c[1])),
        paper_kp=PAPER_KP,
        paper_min_damping=objective(p153, "damping"),
        paper_objective_value=objective(p153, kind),
        fixed=fixed,
        grid_kp=grid,
        grid_objective=values,
    )
