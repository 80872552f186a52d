"""``flexlink.identify``: eqs. (21), (24) and (26) from a motor and a piezo experiment.

Steps (``docs/identification.md`` explains the choices):

1. read and check both logs (``logs``);
2. eq. (21) from the motor log: ``V_m^c -> theta_m`` (``motor_fit``), which also gives
   the rig's command delay and friction;
3. the modes: the peaks of the empirical FRFs ``Gamma_coup / theta_m`` (motor log)
   and ``v_tip / V_p`` (piezo log) above their noise floor (``frf.find_modes``), merged
   when within 3 % (the same physical mode seen by both paths);
4. eq. (24) on the motor log (``theta_m -> Gamma_coup``, with a strain offset, the
   residual of the modes above the band and each mode's free response from an unknown
   initial state, so that a log need not start at rest) and eq. (26) on the piezo log
   (``V_p -> v_tip``), each by ``modal_fit.fit_modes`` from those start values;
5. a mode is *resolved* on a path when its gain is at least 5 standard deviations from
   0 (and positive on eq. 24: ``k_i = w_i^2 gamma_i^2``), its damping ratio below 0.1
   and its frequency inside the excited band. Modes resolved on neither path are dropped
   (and everything refitted); a mode resolved on one path only takes that path's
   frequency and damping on the other, where only its gain is fitted ("the path with
   the better signal"). Every resolved mode stays in the fits (a mode left out would
   bias its neighbours); ``n_modes`` keeps the ``n_modes`` lowest in the model, or fails
   if fewer are resolved;
6. the first 80 % of each log is fitted, the last 20 % is held out for the figures of
   merit;
7. standard deviations: the fits' own (``uncertainty.sandwich_covariance``) plus, in
   quadrature, a model-structure term (``_structural``).
"""

from __future__ import annotations

import math
import warnings
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from flexlink.identify import discrete
from flexlink.identify.frf import Frf, empirical_frf, find_modes
from flexlink.identify.logs import ExperimentData, check_log, read_experiment_log
from flexlink.identify.modal_fit import ModalFit, fit_modes
from flexlink.identify.motor_fit import MotorFit, fit_motor
from flexlink.identify.result import IdentifiedLinkEstimate, ModeUncertainty, Uncertainty
from flexlink.model.identified import IdentifiedMode

MERGE_TOLERANCE = 0.03
MIN_SIGNIFICANCE = 5.0
MAX_ZETA = 0.1
HELD_OUT = 0.2


class IdentificationWarning(UserWarning):
    """The data support the fit only partly (e.g. a mode near the band's edge)."""


@dataclass(frozen=True)
class IdentificationDetails:
    """Everything behind an estimate, for the report."""

    motor: ExperimentData
    piezo: ExperimentData
    motor_fit: MotorFit
    coupling_fit: ModalFit
    piezo_fit: ModalFit
    coupling_frf: Frf
    piezo_frf: Frf
    motor_frf: Frf
    fit_rows: tuple[int, int]
    piezo_delay_samples: int
    band_hz: tuple[float, float]


def _load(log: str | Path | ExperimentData, kind: str) -> ExperimentData:
    data = log if isinstance(log, ExperimentData) else read_experiment_log(log)
    return check_log(data, kind)


def _fit_percent(y: np.ndarray, y_hat: np.ndarray) -> float:
    den = np.linalg.norm(y - np.mean(y))
    return float(100.0 * (1.0 - np.linalg.norm(y - y_hat) / den)) if den > 0 else math.nan


def _merge(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    out: list[float] = []
    for w in sorted(np.concatenate((a, b))):
        if out and abs(w - out[-1]) <= MERGE_TOLERANCE * out[-1]:
            out[-1] = 0.5 * (out[-1] + w)
        else:
            out.append(float(w))
    return np.array(out)


def _resolved(fit: ModalFit, top_rad_s: float, positive: bool = False) -> np.ndarray:
    """Modes ``MIN_SIGNIFICANCE`` std from 0, lightly damped, inside the band (``positive``: eq. 24's k_i > 0)."""
    g, s = fit.gain, fit.std_of("gain")
    ok = (np.abs(g) >= MIN_SIGNIFICANCE * np.maximum(s, 1e-300)) & (fit.zeta < MAX_ZETA) & (fit.omega_rad_s < top_rad_s)
    return ok & (g > 0) if positive else ok


class _Paths:
    """The two modal fits with their inputs, so that they can be redone on other modes."""

    def __init__(self, motor: ExperimentData, piezo: ExperimentData, ts: float, band_hz, fit_m, fit_p, delay: int):
        self.ts = ts
        self.theta = motor.theta_m - motor.theta_m[0]
        self.theta_smooth = discrete.interpolation_compensated(self.theta)
        self.gamma = motor.gamma_coup
        self.vp = piezo.V_p
        self.vt = piezo.v_tip
        self.mask_m = fit_m
        self.mask_p = fit_p & piezo.v_tip_valid
        corner = 2 * np.pi * min(3.0 * band_hz[1], 0.45 / ts)
        self.corner = corner
        self.delay = delay

    def c_extras(self, corner: float) -> dict[str, np.ndarray]:
        return {
            "strain_offset_N_m": np.ones_like(self.theta),
            "coupling_residual": discrete.band_limited_derivative(2, corner, self.ts, self.theta),
        }

    def p_extras(self, delay: int, corner: float) -> dict[str, np.ndarray]:
        v = discrete.delayed(self.vp, delay)
        return {
            "vibrometer_offset_m_s": np.ones_like(v),
            "piezo_residual": discrete.band_limited_derivative(1, corner, self.ts, v),
        }

    def coupling(self, omega, res, zeta0=0.005, fixed=False, corner_factor: float = 1.0) -> ModalFit:
        ts, th, sm = self.ts, self.theta, self.theta_smooth

        def term(w: float, z: float) -> np.ndarray:
            return np.vstack((discrete.coupling_term(w, z, ts, th, sm), discrete.free_response(w, z, ts, th.size)))

        return fit_modes(
            term,
            self.gamma, omega, res, self.c_extras(self.corner * corner_factor), self.mask_m, zeta0, fixed,
        )  # fmt: skip

    def piezo(
        self, omega, res, zeta0=0.005, fixed=False, delay: int | None = None, corner_factor: float = 1.0
    ) -> ModalFit:
        ts = self.ts
        d = self.delay if delay is None else delay
        v = discrete.delayed(self.vp, d)

        def term(w: float, z: float) -> np.ndarray:
            return np.vstack((discrete.piezo_term(w, z, ts, v), discrete.free_response(w, z, ts, v.size)))

        return fit_modes(
            term,
            self.vt, omega, res, self.p_extras(d, self.corner * corner_factor), self.mask_p, zeta0, fixed,
        )  # fmt: skip


def _structural(paths: _Paths, cf: ModalFit, pf: ModalFit, res: float) -> dict[str, np.ndarray]:
    """Model-structure standard deviations (added in quadrature to the fits' own).

    Gains: the largest change when the corner of the residual term for the modes
    above the band is halved or doubled (those modes are the main unmodelled
    dynamics). Frequency and damping: both paths see the same physical mode, so their
    disagreement beyond noise is model error; the spread of the two values,
    ``|a - b| / sqrt(2)``, is added to both.
    """
    dk = np.zeros(cf.gain.size)
    dn = np.zeros(pf.gain.size)
    for factor in (0.5, 2.0):
        dk = np.maximum(dk, np.abs(paths.coupling(cf.omega_rad_s, res, cf.zeta, True, factor).gain - cf.gain))
        dn = np.maximum(dn, np.abs(paths.piezo(pf.omega_rad_s, res, pf.zeta, True, None, factor).gain - pf.gain))
    return {
        "k": dk,
        "n": dn,
        "omega": np.abs(cf.omega_rad_s - pf.omega_rad_s) / np.sqrt(2.0),
        "zeta": np.abs(cf.zeta - pf.zeta) / np.sqrt(2.0),
    }


def _fit_rows(n: int) -> np.ndarray:
    mask = np.zeros(n, bool)
    mask[: round((1 - HELD_OUT) * n)] = True
    return mask


def identify_details(
    motor_log: str | Path | ExperimentData,
    piezo_log: str | Path | ExperimentData,
    n_modes: int | None = None,
    J0_kg_m2: float = 0.1,
) -> tuple[IdentifiedLinkEstimate, IdentificationDetails]:
    """``identify`` with the fits and FRFs behind it (for the report); ``J0_kg_m2`` scales the friction."""
    try:
        return _identify_details(motor_log, piezo_log, n_modes, J0_kg_m2)
    except np.linalg.LinAlgError as exc:
        raise ValueError(
            f"the fit did not converge ({exc}): too little data or excitation; lengthen the experiments"
        ) from None


def _identify_details(
    motor_log: str | Path | ExperimentData,
    piezo_log: str | Path | ExperimentData,
    n_modes: int | None,
    J0_kg_m2: float,
) -> tuple[IdentifiedLinkEstimate, IdentificationDetails]:
    if n_modes is not None and (isinstance(n_modes, bool) or not isinstance(n_modes, int) or n_modes < 1):
        raise ValueError(f"n_modes must be a positive integer or None, got {n_modes!r}")
    motor = _load(motor_log, "motor")
    piezo = _load(piezo_log, "piezo")
    ts = motor.sample_time_s
    if not math.isclose(piezo.sample_time_s, ts, rel_tol=1e-3):
        raise ValueError(f"{piezo.path}: sample time {piezo.sample_time_s:g} s differs from the motor log's {ts:g} s")
    band = motor.band_hz or piezo.band_hz or (0.05, 0.2 / ts)
    fit_m, fit_p = _fit_rows(motor.n), _fit_rows(piezo.n)

    mfit = fit_motor(motor.V_m, motor.theta_m, motor.gamma_coup, ts, fit_m)
    segment = min(20.0, motor.n * ts / 3, piezo.n * ts / 3)
    c_frf = empirical_frf(motor.theta_m, motor.gamma_coup, ts, segment, band)
    p_frf = empirical_frf(piezo.V_p, piezo.v_tip, ts, segment, band)
    m_frf = empirical_frf(motor.V_m, motor.theta_m, ts, segment, band)
    candidates = _merge(find_modes(c_frf), find_modes(p_frf))
    if candidates.size == 0:
        raise ValueError(
            f"{motor.path}, {piezo.path}: no resonance stands out of the noise in {band[0]:g}-{band[1]:g} Hz: "
            "raise the excitation amplitude or duration"
        )
    res = max(c_frf.resolution_rad_s, p_frf.resolution_rad_s)
    paths = _Paths(motor, piezo, ts, band, fit_m, fit_p, mfit.delay_samples)
    top = 2 * np.pi * band[1]

    for _ in range(3):
        cf = paths.coupling(candidates, res)
        pf = paths.piezo(candidates, res)
        keep = _resolved(cf, top, True) | _resolved(pf, top)
        if np.all(keep):
            break
        candidates = candidates[keep]
        if candidates.size == 0:
            raise ValueError(f"{motor.path}, {piezo.path}: no mode could be resolved; raise the excitation")
    n_found = cf.omega_rad_s.size
    if n_modes is not None and n_found < n_modes:
        raise ValueError(
            f"{motor.path}, {piezo.path}: only {n_found} mode(s) resolved in the excited band "
            f"{band[0]:g}-{band[1]:g} Hz, {n_modes} asked: a mode outside the band, or too little excitation"
        )
    # the piezo path's delay: the motor's, unless another one fits better with these modes
    best_delay, best_cost = paths.delay, np.inf
    for d in range(4):
        trial = paths.piezo(pf.omega_rad_s, res, pf.zeta, fixed=True, delay=d)
        cost = trial.residual_std
        if cost < best_cost:
            best_delay, best_cost = d, cost
    if best_delay != paths.delay:
        paths.delay = best_delay
        pf = paths.piezo(pf.omega_rad_s, res, pf.zeta)

    n = cf.omega_rad_s.size
    rc, rp = _resolved(cf, top, True), _resolved(pf, top)
    c_from_p = ~rc & rp
    p_from_c = rc & ~rp
    if np.any(c_from_p):
        w = np.where(c_from_p, pf.omega_rad_s, cf.omega_rad_s)
        z = np.where(c_from_p, pf.zeta, cf.zeta)
        cf = paths.coupling(w, res, z, fixed=True) if np.all(c_from_p) else _mixed(paths.coupling, cf, w, z, res)
    if np.any(p_from_c):
        w = np.where(p_from_c, cf.omega_rad_s, pf.omega_rad_s)
        z = np.where(p_from_c, cf.zeta, pf.zeta)
        pf = paths.piezo(w, res, z, fixed=True) if np.all(p_from_c) else _mixed(paths.piezo, pf, w, z, res)
    notes = []
    for i, w in enumerate(np.sort(cf.omega_rad_s)[: n_modes or n]):
        if w > 0.9 * top:
            msg = (
                f"mode {i + 1} at {w / (2 * np.pi):.2f} Hz lies at the edge of the excited band (up to {band[1]:g} Hz)"
            )
            warnings.warn(msg, IdentificationWarning, stacklevel=2)
            notes.append(msg)

    order = np.argsort(pf.omega_rad_s)[: n_modes or n]
    modes = tuple(
        IdentifiedMode(
            coupling_gain=float(cf.gain[i]),
            coupling_den=tuple(discrete.mode_den(cf.omega_rad_s[i], cf.zeta[i])),
            piezo_gain=float(pf.gain[i]),
            piezo_den=tuple(discrete.mode_den(pf.omega_rad_s[i], pf.zeta[i])),
        )
        for i in order
    )
    sc, sp = cf.std(), pf.std()
    st = _structural(paths, cf, pf, res)

    def q(a: float, b: float) -> float:
        return float(np.hypot(a, b))

    mode_unc = tuple(
        ModeUncertainty(
            coupling_gain=q(sc[2 * n + i], st["k"][i]),
            coupling_omega_rad_s=q(sc[i] if not c_from_p[i] else sp[i], st["omega"][i]),
            coupling_zeta=q(sc[n + i] if not c_from_p[i] else sp[n + i], st["zeta"][i]),
            piezo_gain=q(sp[2 * n + i], st["n"][i]),
            piezo_omega_rad_s=q(sp[i] if not p_from_c[i] else sc[i], st["omega"][i]),
            piezo_zeta=q(sp[n + i] if not p_from_c[i] else sc[n + i], st["zeta"][i]),
            coupling_from_piezo=bool(c_from_p[i]),
            piezo_from_coupling=bool(p_from_c[i]),
        )
        for i in order
    )
    held_m, held_p = ~fit_m, ~fit_p & piezo.v_tip_valid
    theta = motor.theta_m - motor.theta_m[0]
    k0 = int(np.argmax(held_m))
    theta_hat = mfit.prediction - mfit.prediction[k0] + theta[k0]
    fit_percent = {
        "theta_m": _fit_percent(theta[held_m], theta_hat[held_m]),
        "gamma_coup": _fit_percent(motor.gamma_coup[held_m], cf.prediction[held_m]),
        "v_tip": _fit_percent(piezo.v_tip[held_p], pf.prediction[held_p]),
    }
    offset = cf.extra[cf.extra_names.index("strain_offset_N_m")]
    unc = Uncertainty(
        motor_gain=mfit.std("gain"),
        motor_pole=mfit.std("pole"),
        modes=mode_unc,
        delay_samples=mfit.delay_samples,
        friction_N_m=mfit.coefficients["friction_rad_s2"] * J0_kg_m2,
        strain_offset_N_m=float(offset),
        fit_percent=fit_percent,
        held_out_fraction=HELD_OUT,
        notes=tuple(notes),
    )
    estimate = IdentifiedLinkEstimate(mfit.gain, mfit.pole, modes, uncertainty=unc)
    details = IdentificationDetails(
        motor, piezo, mfit, cf, pf, c_frf, p_frf, m_frf, (int(fit_m.sum()), int(fit_p.sum())), paths.delay, band
    )
    return estimate, details


def _mixed(fit, current: ModalFit, omega: np.ndarray, zeta: np.ndarray, res: float) -> ModalFit:
    """Refit with some modes' frequency and damping taken from the other path, the rest free.

    Done as a free fit started there: a mode too weak on this path stays where it starts
    (its cost is flat), and its gain is still fitted.
    """
    return fit(omega, res * 0.05, zeta)


def identify(
    motor_log: str | Path | ExperimentData,
    piezo_log: str | Path | ExperimentData,
    n_modes: int | None = None,
) -> IdentifiedLinkEstimate:
    """Identify eqs. (21), (24), (26) from a motor and a piezo experiment log (module docstring).

    ``motor_log``, ``piezo_log``: CSV or Arrow logs (``flexlink.identify.logs``);
    ``n_modes``: how many modes to keep (default: every mode resolved in the band).
    Returns an ``IdentifiedLinkEstimate`` (an ``IdentifiedLink`` with ``uncertainty``).
    """
    return identify_details(motor_log, piezo_log, n_modes)[0]
