"""The sampled-data loops actually run: ZOH rig between samples, the discrete blocks at each.

The continuous design is only a means; what runs is ``TwoStageController``'s blocks
(``Stage1``, ``Stage2``, discretised by ``method``) against the rig held over each
sample (what ``flexlink.sim.simulator`` does, without friction). These are the loops
whose stability the design must guarantee, and they show what sampling costs (the
fast servo poles, docs/paper-notes.md, section 5). Stage 1 runs on the moving rig with the
decoupling of eq. (12) applied from the sampled strain reading; stage 2 on the braked
rig.

Second-order sections in transposed direct form II, ``y = b0 u + s1``,
``s1+ = (b1 - a1 b0) u - a1 s1 + s2``, ``s2+ = (b2 - a2 b0) u - a2 s1``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy.linalg import expm

from flexlink.control.blocks import SecondOrderSection
from flexlink.control.parameters import ControllerParameters
from flexlink.control.stages import Stage1, Stage2
from flexlink.model.plant import FlexibleLinkPlant


def zoh(a: np.ndarray, b: np.ndarray, dt: float) -> tuple[np.ndarray, np.ndarray]:
    n, m = b.shape
    aug = np.zeros((n + m, n + m))
    aug[:n, :n], aug[:n, n:] = a, b
    e = expm(aug * dt)
    return e[:n, :n], e[:n, n:]


def _sos(block: SecondOrderSection) -> tuple[np.ndarray, np.ndarray, np.ndarray, float]:
    a = np.array([[-block.a1, 1.0], [-block.a2, 0.0]])
    b = np.array([block.b1 - block.a1 * block.b0, block.b2 - block.a2 * block.b0])
    return a, b, np.array([1.0, 0.0]), block.b0


def stage1_sampled_matrix(plant: FlexibleLinkPlant, params: ControllerParameters) -> np.ndarray:
    """One-sample transition of stage 1: state ``[rig, outer, c1, c2]``."""
    ts = params.sample_time_s
    st = Stage1.from_continuous(params.servo, params.outer, params.decoupling_V_per_N_m, ts, params.method)
    a, b = plant.matrices(locked=False)
    phi, gam = zoh(a, b[:, :1], ts)
    c_out, _ = plant.output_matrices()
    n = phi.shape[0]
    size = n + 6
    theta = np.zeros(size)
    theta[:n] = c_out[0]
    gamma = np.zeros(size)
    gamma[:n] = c_out[1]
    blocks = [_sos(st.outer), _sos(st.c1), _sos(st.c2)]
    sl = [slice(n + 2 * i, n + 2 * i + 2) for i in range(3)]

    def out(i: int, u: np.ndarray) -> np.ndarray:
        row = np.zeros(size)
        row[sl[i]] = blocks[i][2]
        return row + blocks[i][3] * u

    corr = out(0, gamma)
    e = -corr - theta
    v_m = out(1, e) - out(2, theta) + params.decoupling_V_per_N_m * gamma
    m = np.zeros((size, size))
    m[:n] = np.hstack([phi, np.zeros((n, 6))]) + gam @ v_m[None, :]
    for i, u in enumerate((gamma, e, theta)):
        ab, bb, _, _ = blocks[i]
        rows = np.zeros((2, size))
        rows[:, sl[i]] = ab
        m[sl[i]] = rows + bb[:, None] * u[None, :]
    return m


def stage2_sampled_matrix(plant: FlexibleLinkPlant, params: ControllerParameters) -> np.ndarray:
    """One-sample transition of stage 2 on the braked rig: state ``[modes, filters]``."""
    ts = params.sample_time_s
    st = Stage2.from_continuous(params.piezo, ts, params.method)
    a, b = plant.matrices(locked=True)
    keep = np.arange(2, plant.n_states)
    phi, gam = zoh(a[np.ix_(keep, keep)], b[keep, 1:2], ts)
    c_out, _ = plant.output_matrices()
    n = keep.size
    nf = len(st.filters)
    size = n + 2 * nf
    v = np.zeros(size)
    v[:n] = c_out[3, keep]
    v_p = np.zeros(size)
    m = np.zeros((size, size))
    for i, f in enumerate(st.filters):
        ab, bb, cb, db = _sos(f)
        sl = slice(n + 2 * i, n + 2 * i + 2)
        v_p[sl] -= st.kp * cb
        v_p -= st.kp * db * v
        m[sl, sl] = ab
        m[sl] += bb[:, None] * v[None, :]
    m[:n, :n] = phi
    m[:n] += gam @ v_p[None, :]
    return m


@dataclass(frozen=True)
class SampledLoop:
    """Spectrum of one sampled loop and its equivalent continuous poles ``log(z)/Ts``."""

    name: str
    spectral_radius: float
    equivalent_poles: np.ndarray

    @property
    def stable(self) -> bool:
        return self.spectral_radius < 1.0

    def min_damping(self) -> float:
        p = self.equivalent_poles[np.abs(self.equivalent_poles.imag) > 1e-6]
        return float(np.min(-p.real / np.abs(p))) if p.size else 1.0


def _spectrum(name: str, m: np.ndarray, ts: float, drop_unit: bool) -> SampledLoop:
    z = np.linalg.eigvals(m)
    if drop_unit:
        # The integration constant of C(s): Gamma_coup/V_m has a zero at z = 1 that
        # cancels C's discrete integrator exactly (docs/paper-notes.md); it is not a loop mode.
        k = int(np.argmin(np.abs(z - 1.0)))
        if abs(z[k] - 1.0) < 1e-7:
            z = np.delete(z, k)
    z_nonzero = z[np.abs(z) > 1e-12]
    return SampledLoop(name, float(np.max(np.abs(z))), np.log(z_nonzero.astype(complex)) / ts)


def sampled_loops(plant: FlexibleLinkPlant, params: ControllerParameters) -> tuple[SampledLoop, SampledLoop]:
    """Stage 1 and stage 2 as sampled (frictionless rig, the controller's discrete blocks)."""
    ts = params.sample_time_s
    s1 = _spectrum("stage 1", stage1_sampled_matrix(plant, params), ts, drop_unit=True)
    s2 = _spectrum("stage 2", stage2_sampled_matrix(plant, params), ts, drop_unit=False)
    return s1, s2


def fast_pole_damping(loop: SampledLoop, fast_pole_rad_s: float) -> float:
    """Damping of the servo's fast pair in the sampled loop: the two equivalent poles nearest ``-a``."""
    p = loop.equivalent_poles
    p = p[np.argsort(np.abs(p + fast_pole_rad_s))[:2]]
    return float(np.min(-p.real / np.abs(p))) if p.size else math.nan
