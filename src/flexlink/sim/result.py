"""Time series of one simulated run."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from flexlink.control.supervisor import Stage


@dataclass(frozen=True)
class SimulationResult:
    """Sampled signals, one entry per controller sample (values at the sample instant).

    Units: ``t`` [s], ``theta_m``, ``theta_t``, ``reference`` [rad], ``gamma_coup`` [N m],
    ``v_tip`` [m/s], ``V_m``, ``V_p`` [V]; ``stage`` holds ``Stage`` values.
    """

    t: np.ndarray
    theta_m: np.ndarray
    theta_t: np.ndarray
    gamma_coup: np.ndarray
    v_tip: np.ndarray
    v_tip_valid: np.ndarray
    V_m: np.ndarray
    V_p: np.ndarray
    brake: np.ndarray
    stage: np.ndarray
    reference: np.ndarray
    sample_time_s: float

    @property
    def switch_times_s(self) -> np.ndarray:
        """Times at which the supervisor switched from stage 1 to the brake."""
        braking = self.stage == Stage.BRAKE
        starts = np.flatnonzero(braking[1:] & ~braking[:-1]) + 1
        if braking.size and braking[0]:
            starts = np.concatenate([[0], starts])
        return self.t[starts]

    @property
    def switch_time_s(self) -> float:
        """First switch time [s], ``nan`` if the run never switched."""
        times = self.switch_times_s
        return float(times[0]) if times.size else float("nan")

    def at(self, name: str, time_s: float) -> float:
        """Value of signal ``name`` at the sample nearest ``time_s``."""
        index = round(time_s / self.sample_time_s)
        return float(getattr(self, name)[index])

    def window(self, name: str, start_s: float, stop_s: float) -> np.ndarray:
        mask = (self.t >= start_s - 1e-12) & (self.t <= stop_s + 1e-12)
        return getattr(self, name)[mask]

    def as_columns(self) -> dict[str, np.ndarray]:
        """Columns with units in their names, for CSV or pandas."""
        return {
            "t_s": self.t,
            "reference_rad": self.reference,
            "theta_m_rad": self.theta_m,
            "theta_t_rad": self.theta_t,
            "gamma_coup_N_m": self.gamma_coup,
            "v_tip_m_s": self.v_tip,
            "v_tip_valid": self.v_tip_valid.astype(int),
            "V_m_V": self.V_m,
            "V_p_V": self.V_p,
            "brake": self.brake.astype(int),
            "stage": self.stage.astype(int),
        }
