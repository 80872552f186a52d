"""Sensors of the truth rig: encoder, strain gauge and laser vibrometer (Section II).

``TruthSensors`` implements the ``SensorModel`` protocol of ``flexlink.sim.simulator``:
at sample ``k`` it turns the rig's true ``theta_m``, ``Gamma_coup`` (eq. 2, already
including the PEA's distortion of the strain reading, see ``flexlink.model.physical``),
``theta_t`` (eq. 8) and ``v_tip`` (eq. 9) into a ``Measurement``:

* encoder: ``theta_m`` rounded to ``2 pi / encoder_counts_per_rev`` (counts per revolution
  of the hub, i.e. motor-side counts times the gear ratio ``n``);
* strain gauge: ``Gamma_coup + offset + N(0, strain_noise_N_m^2)``;
* vibrometer: valid only while ``|theta_t - aim| <= vibrometer_window_rad`` (the laser
  spot is on the tip only near the target angle, eq. 9); then ``v_tip + N(0, noise^2)``
  clipped to ``+/- vibrometer_range_m_s`` (the decoder's range); else 0 and invalid.

Every effect has a documented default and is switched off by 0 (``None`` for the
encoder); ``SensorParameters.ideal()`` switches all of them off. The noise comes from
``numpy.random.default_rng(seed)``, restarted at ``k = 0``, so every run of
``simulate`` with the same sensors sees the same noise.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from flexlink.control.controller import Measurement

_BLOCK = 4096


def _check(name: str, value: float, positive: bool = False) -> float:
    try:
        x = float(value)
    except (TypeError, ValueError):
        x = math.nan
    if not math.isfinite(x) or x < 0 or (positive and x == 0):
        kind = "positive" if positive else "non-negative"
        raise ValueError(f"SensorParameters.{name} must be a {kind} finite number, got {value!r}")
    return x


@dataclass(frozen=True, kw_only=True)
class SensorParameters:
    """Truth-rig sensor effects (defaults: a good laboratory rig; 0 switches an effect off).

    ``encoder_counts_per_rev``: hub-side counts per revolution (default 2**22, 1.5 urad:
    a 16384-line quadrature encoder behind a 1:64 gear); ``None`` for an exact angle.
    With the paper's servo one count moves ``V_m`` by about ``b1 * step`` (C2's
    high-frequency gain, eq. 23): at 2**20 counts the motor's hunting keeps the mean
    ``|V_m|`` above the switching threshold ``mu = 0.01 V`` of eq. (20) and stage 2 never
    starts; 2**22 counts switch as the exact angle does.
    ``strain_noise_N_m``: standard deviation of the coupling-torque reading (2e-4 N m);
    ``strain_offset_N_m``: constant bias (0: the gauge is zeroed at rest before a move,
    docs/paper-notes.md); ``vibrometer_noise_m_s``: standard deviation (1e-5 m/s);
    ``vibrometer_range_m_s``: velocity range (0.5 m/s; 0 = unlimited);
    ``vibrometer_window_rad``: field of view around the aim (0.01 rad; 0 = sees the tip at
    any angle); ``seed``: noise seed.
    """

    encoder_counts_per_rev: int | None = 2**22
    strain_noise_N_m: float = 2e-4
    strain_offset_N_m: float = 0.0
    vibrometer_noise_m_s: float = 1e-5
    vibrometer_range_m_s: float = 0.5
    vibrometer_window_rad: float = 0.01
    seed: int = 0

    def __post_init__(self) -> None:
        counts = self.encoder_counts_per_rev
        if counts is not None and (isinstance(counts, bool) or not isinstance(counts, int | np.integer) or counts < 1):
            raise ValueError(
                f"SensorParameters.encoder_counts_per_rev must be a positive integer or None, got {counts!r}"
            )
        for name in ("strain_noise_N_m", "vibrometer_noise_m_s", "vibrometer_range_m_s", "vibrometer_window_rad"):
            object.__setattr__(self, name, _check(name, getattr(self, name)))
        offset = float(self.strain_offset_N_m)
        if not math.isfinite(offset):
            raise ValueError(f"SensorParameters.strain_offset_N_m must be finite, got {self.strain_offset_N_m!r}")
        object.__setattr__(self, "strain_offset_N_m", offset)
        if isinstance(self.seed, bool) or not isinstance(self.seed, int | np.integer) or self.seed < 0:
            raise ValueError(f"SensorParameters.seed must be a non-negative integer, got {self.seed!r}")

    @classmethod
    def ideal(cls, vibrometer_window_rad: float = 0.01) -> SensorParameters:
        """Exact readings (only the vibrometer's field of view remains, as in ``IdealSensors``)."""
        return cls(
            encoder_counts_per_rev=None,
            strain_noise_N_m=0.0,
            vibrometer_noise_m_s=0.0,
            vibrometer_range_m_s=0.0,
            vibrometer_window_rad=vibrometer_window_rad,
        )

    @property
    def encoder_step_rad(self) -> float:
        """Quantisation step [rad] (0 without quantisation)."""
        return 0.0 if self.encoder_counts_per_rev is None else 2.0 * math.pi / self.encoder_counts_per_rev


def noise_sequence(params: SensorParameters, n_samples: int) -> np.ndarray:
    """The standard-normal draws ``TruthSensors`` uses at samples ``0..n_samples-1``: rows
    ``(e_strain, e_vibrometer)``, drawn in the same blocks (what the compiled kernel reads)."""
    rng = np.random.default_rng(params.seed)
    n_blocks = max(1, -(-int(n_samples) // _BLOCK))
    return np.concatenate([rng.standard_normal((_BLOCK, 2)) for _ in range(n_blocks)])[: max(int(n_samples), 1)]


class TruthSensors:
    """The ``SensorModel`` of ``SensorParameters`` (module docstring).

    ``flexlink.simulate`` compiles it (``flexlink.sim.kernel``): the same readings,
    computed in the same order, from ``noise_sequence``.
    """

    def __init__(self, params: SensorParameters) -> None:
        self.params = params
        self._step = params.encoder_step_rad
        self._rng = np.random.default_rng(params.seed)
        self._noise = np.zeros((0, 2))
        self._start = 0

    def _noise_at(self, k: int) -> np.ndarray:
        if k == 0:
            self._rng = np.random.default_rng(self.params.seed)
            self._noise, self._start = np.zeros((0, 2)), 0
        if k < self._start:
            raise ValueError("TruthSensors must be sampled in increasing k from 0 (restart with k = 0)")
        while k >= self._start + len(self._noise):
            self._start += len(self._noise)
            self._noise = self._rng.standard_normal((_BLOCK, 2))
        return self._noise[k - self._start]

    def measure(
        self, k: int, theta_m: float, gamma_coup: float, theta_t: float, v_tip: float, aim_rad: float
    ) -> Measurement:
        p = self.params
        e_strain, e_vib = self._noise_at(k)
        if self._step > 0.0:
            theta_m = round(theta_m / self._step) * self._step
        gamma = gamma_coup + p.strain_offset_N_m + p.strain_noise_N_m * e_strain
        valid = p.vibrometer_window_rad == 0.0 or abs(theta_t - aim_rad) <= p.vibrometer_window_rad
        if not valid:
            return Measurement(theta_m, gamma, 0.0, False)
        v = v_tip + p.vibrometer_noise_m_s * e_vib
        if p.vibrometer_range_m_s > 0.0:
            v = min(max(v, -p.vibrometer_range_m_s), p.vibrometer_range_m_s)
        return Measurement(theta_m, gamma, v, True)
