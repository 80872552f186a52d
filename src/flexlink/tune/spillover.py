"""Stage 2's sampled loop on every plant of the robust set: the spillover check of the tuner.

With the motor braked, the rig from ``V_p`` to ``v_tip`` (every mode the plant has,
also those no filter was designed for) is discretised with a zero-order hold; the
controller's band-pass sections run exactly as ``Stage2`` runs them (transposed direct
form II of ``SecondOrderSection``), ``V_p = -K_p sum_i F_i(z) v_tip`` (eq. 27),
optionally delayed by the rig's computation delay. The loop is acceptable when its
spectral radius is at most ``exp(-MIN_DECAY_PER_S Ts)``: every mode, the unmodelled
ones included, decays at least that fast. The rig's discretisation depends on the
plant only, so it is computed once per plant (``BrakedRig``) and reused for every
candidate.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy.linalg import expm

from flexlink.control.parameters import ControllerParameters
from flexlink.control.stages import Stage2
from flexlink.model.plant import FlexibleLinkPlant

MIN_DECAY_PER_S = 0.05
"""Slowest acceptable decay rate of the stage-2 loop [1/s] (time constant 20 s)."""


@dataclass(frozen=True)
class BrakedRig:
    """ZOH discretisation of the braked rig ``V_p -> v_tip`` at ``sample_time_s``."""

    A: np.ndarray
    B: np.ndarray
    C: np.ndarray
    D: float
    sample_time_s: float

    @classmethod
    def of(cls, plant: FlexibleLinkPlant, sample_time_s: float) -> BrakedRig:
        a, b = plant.matrices(locked=True)
        c, d = plant.output_matrices()
        keep = np.arange(2, plant.n_states)
        a = a[np.ix_(keep, keep)]
        b = b[keep, 1:2]
        n = a.shape[0]
        m = np.zeros((n + 1, n + 1))
        m[:n, :n] = a * sample_time_s
        m[:n, n:] = b * sample_time_s
        e = expm(m)
        return cls(e[:n, :n], e[:n, n:], c[3:4, keep], float(d[3, 1]), sample_time_s)


def filter_state_space(stage2: Stage2) -> tuple[np.ndarray, np.ndarray, np.ndarray, float]:
    """``K_p sum_i F_i(z)`` as the controller's stage 2 runs it: ``(A, B, C, D)``, input ``v_tip``."""
    n = 2 * len(stage2.filters)
    a = np.zeros((n, n))
    b = np.zeros((n, 1))
    c = np.zeros((1, n))
    d = 0.0
    for i, f in enumerate(stage2.filters):
        j = 2 * i
        a[j : j + 2, j : j + 2] = [[-f.a1, 1.0], [-f.a2, 0.0]]
        b[j : j + 2, 0] = [f.b1 - f.a1 * f.b0, f.b2 - f.a2 * f.b0]
        c[0, j] = 1.0
        d += f.b0
    return a, b, stage2.kp * c, stage2.kp * d


def stage2_spectral_radius(rig: BrakedRig, stage2: Stage2 | ControllerParameters, delay_samples: int = 0) -> float:
    """Largest ``|z|`` of the sampled stage-2 loop (module docstring)."""
    if rig.D != 0.0:
        raise ValueError("the braked rig must have no direct feedthrough from V_p to v_tip")
    if isinstance(stage2, ControllerParameters):
        stage2 = Stage2.from_continuous(stage2.piezo, stage2.sample_time_s, stage2.method)
    af, bf, cf, df = filter_state_space(stage2)
    nx, nf = rig.A.shape[0], af.shape[0]
    # u_k = -(cf z_k + df C x_k); x_{k+1} = A x_k + B u_{k-d}; z_{k+1} = af z_k + bf C x_k
    n = nx + nf + delay_samples
    m = np.zeros((n, n))
    gain_x = -df * rig.C  # u from x
    gain_z = -cf  # u from z
    m[nx : nx + nf, :nx] = bf @ rig.C
    m[nx : nx + nf, nx : nx + nf] = af
    m[:nx, :nx] = rig.A
    if delay_samples == 0:
        m[:nx, :nx] += rig.B @ gain_x
        m[:nx, nx : nx + nf] = rig.B @ gain_z
    else:
        w0 = nx + nf
        m[:nx, n - 1 : n] = rig.B  # the oldest command is applied
        m[w0 : w0 + 1, :nx] = gain_x
        m[w0 : w0 + 1, nx : nx + nf] = gain_z
        for k in range(1, delay_samples):
            m[w0 + k, w0 + k - 1] = 1.0
    return float(np.max(np.abs(np.linalg.eigvals(m))))


def radius_limit(sample_time_s: float) -> float:
    """The largest acceptable spectral radius, ``exp(-MIN_DECAY_PER_S Ts)``."""
    return math.exp(-MIN_DECAY_PER_S * sample_time_s)


__all__ = ["MIN_DECAY_PER_S", "BrakedRig", "filter_state_space", "radius_limit", "stage2_spectral_radius"]
