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


class RunRecord:
    """The series of a run being stepped sample by sample (``simulate_reference``, an FMU master).

    ``store`` writes sample ``k``; ``result`` hands the arrays over as a ``SimulationResult``.
    """

    FLOATS = ("theta_m", "theta_t", "gamma_coup", "v_tip", "V_m", "V_p", "reference")

    def __init__(self, n_samples: int) -> None:
        self.floats = {name: np.zeros(n_samples) for name in self.FLOATS}
        self.v_tip_valid = np.zeros(n_samples, dtype=bool)
        self.brake = np.zeros(n_samples, dtype=bool)
        self.stage = np.zeros(n_samples, dtype=np.int8)

    def store(
        self,
        k: int,
        theta_m: float,
        theta_t: float,
        gamma_coup: float,
        v_tip: float,
        v_tip_valid: bool,
        V_m: float,
        V_p: float,
        brake: bool,
        stage: int,
        reference: float,
    ) -> None:
        f = self.floats
        f["theta_m"][k], f["theta_t"][k], f["gamma_coup"][k], f["v_tip"][k] = theta_m, theta_t, gamma_coup, v_tip
        f["V_m"][k], f["V_p"][k], f["reference"][k] = V_m, V_p, reference
        self.v_tip_valid[k], self.brake[k], self.stage[k] = v_tip_valid, brake, stage

    def result(self, sample_time_s: float) -> SimulationResult:
        n = self.stage.size
        return SimulationResult(
            t=np.arange(n) * sample_time_s,
            v_tip_valid=self.v_tip_valid,
            brake=self.brake,
            stage=self.stage,
            sample_time_s=sample_time_s,
            **self.floats,
        )
