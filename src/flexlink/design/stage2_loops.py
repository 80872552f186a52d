"""Stage-2 loops as ``K_p`` functions: the sampled loop that runs and the extrapolated rig.

The gain ``K_p`` of eq. (27) is chosen on the loop that actually runs: the braked link
(eq. 26, or a rig model) held by a ZOH over each sample, the filters discretised as the
controller runs them (``flexlink.control.stages.Stage2``, centre and bandwidth kept).
For a gain ``kp``, with ``x+ = Phi x + Gamma V_p``, ``v_tip = C x`` and the unit-gain
filter bank ``xf+ = Af xf + Bf v_tip``, ``y = Cf xf + Df v_tip``, ``V_p = -kp y``::

    [x; xf]+ = [[Phi - kp Gamma Df C, -kp Gamma Cf], [Bf C, Af]] [x; xf]

Its equivalent continuous poles ``log(z) / Ts`` carry the damping ratios reported
(``-Re/|p|``); ``Re < 0`` exactly when ``|z| < 1``.
"""

from __future__ import annotations

from collections.abc import Callable

import control as ct
import numpy as np

from flexlink.control.parameters import PiezoParameters
from flexlink.control.stages import Stage2
from flexlink.design.sampled import zoh

PolesAt = Callable[[float], np.ndarray]


def discrete_bank(piezo: PiezoParameters, sample_time_s: float, method: str) -> ct.StateSpace:
    """``sum F_i(z)`` at unit gain as the controller runs it (``v_tip -> y``)."""
    st = Stage2.from_continuous(piezo, sample_time_s, method)
    total = None
    for f in st.filters:
        block = ct.ss(f.as_tf(sample_time_s))
        total = block if total is None else ct.parallel(total, block)
    return total


class SampledStage2:
    """The sampled stage-2 loop of ``plant_v_tip`` (continuous ``V_p -> v_tip``) for any ``kp``.

    ``delay_samples = 1``: the command computed at ``t_k`` is applied at ``t_k+1`` (one
    extra state holds it), as on a rig whose computation takes a sample.
    """

    def __init__(
        self,
        plant_v_tip: ct.StateSpace,
        piezo: PiezoParameters,
        sample_time_s: float,
        method: str,
        delay_samples: int = 0,
    ):
        if delay_samples not in (0, 1):
            raise ValueError(f"delay_samples must be 0 or 1, got {delay_samples!r}")
        self.delay = delay_samples
        a, b, c = (np.asarray(m, dtype=float) for m in (plant_v_tip.A, plant_v_tip.B, plant_v_tip.C))
        self.ts = sample_time_s
        self.phi, self.gam = zoh(a, b, sample_time_s)
        self.c = c
        bank = discrete_bank(piezo, sample_time_s, method)
        self.af, self.bf, self.cf, self.df = (np.asarray(m, dtype=float) for m in (bank.A, bank.B, bank.C, bank.D))

    def matrix(self, kp: float) -> np.ndarray:
        """One-sample transition at gain ``kp`` (module docstring)."""
        if self.delay:
            n, nf = self.phi.shape[0], self.af.shape[0]
            top = np.hstack([self.phi, np.zeros((n, nf)), self.gam])
            mid = np.hstack([self.bf @ self.c, self.af, np.zeros((nf, 1))])
            low = np.hstack([-kp * self.df @ self.c, -kp * self.cf, np.zeros((1, 1))])
            return np.vstack([top, mid, low])
        top = np.hstack([self.phi - kp * self.gam @ self.df @ self.c, -kp * self.gam @ self.cf])
        bottom = np.hstack([self.bf @ self.c, self.af])
        return np.vstack([top, bottom])

    def spectral_radius(self, kp: float) -> float:
        return float(np.max(np.abs(np.linalg.eigvals(self.matrix(kp)))))

    def poles(self, kp: float) -> np.ndarray:
        """Equivalent continuous poles ``log(z) / Ts`` (zero eigenvalues dropped)."""
        z = np.linalg.eigvals(self.matrix(kp))
        z = z[np.abs(z) > 1e-12].astype(complex)
        return np.log(z) / self.ts


def stable_range(poles_at: PolesAt, probe: float, top: float, rel_tol: float = 1e-6) -> tuple[float, float]:
    """``[lo, hi]`` of the stable gain interval around ``probe`` (bisection on ``max Re p < 0``)."""

    def stable(k: float) -> bool:
        return bool(np.max(poles_at(k).real) < 0)

    def boundary(inside: float, outside: float) -> float:
        for _ in range(200):
            if abs(outside - inside) <= rel_tol * max(abs(inside), 1e-12):
                break
            mid = 0.5 * (inside + outside)
            inside, outside = (mid, outside) if stable(mid) else (inside, mid)
        return inside

    lo = 0.0 if stable(1e-9 * probe) else boundary(probe, 0.0)
    hi = top if stable(top) else boundary(probe, top)
    return lo, hi


def sampled_mode_damping(loop: SampledStage2, kp: float, omega_rad_s: np.ndarray) -> np.ndarray:
    """Damping ratio of each plant mode's pair in the sampled loop at ``kp``, followed from ``kp = 0``.

    ``omega_rad_s`` lists the plant's modes (one pole pair each, in the order of its states).
    """
    from flexlink.design.tracking import damping_ratio, follow, label_poles

    m0 = loop.matrix(0.0)
    z0 = np.linalg.eigvals(m0)
    n_plant = loop.phi.shape[0]
    z_plant = np.linalg.eigvals(loop.phi)
    groups = []
    for i, w in enumerate(omega_rad_s):
        k = np.argsort(np.abs(np.abs(np.log(z_plant.astype(complex)) / loop.ts) - w))[:2]
        groups.append((i, z_plant[k]))
    labels = label_poles(z0, groups)
    z = follow(lambda t: loop.matrix(t * kp), labels, z0, max_evals=2000)
    p = np.log(z.astype(complex)) / loop.ts
    del n_plant
    return np.array([np.min(damping_ratio(p[labels == i])) for i in range(len(omega_rad_s))])
