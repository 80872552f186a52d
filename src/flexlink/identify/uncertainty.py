"""Parameter covariance of an output-error fit, allowing for coloured residuals.

With the Jacobian ``J`` (N x P) of the output error at the optimum and residuals
``r``, the textbook ``s^2 (J^T J)^-1`` assumes white residuals. The residuals of these
fits are not white: encoder quantisation, friction and the modes above the band leave
slow, structured errors. The estimate used here is the sandwich

    cov = (J^T J)^-1  (sum_f J(f)^H  S_r(f)  J(f) / N)  (J^T J)^-1,

``J(f)`` the DFT of every column and ``S_r`` the residual's periodogram smoothed over
``smooth_bins`` neighbouring frequencies (the frequency-domain form of a
heteroskedasticity-and-autocorrelation-consistent estimate). For white residuals it
equals the textbook value; for coloured ones it weighs each parameter's sensitivity
by the residual power where that parameter acts. ``textbook_covariance`` is kept for
comparison (the report prints both coverages).
"""

from __future__ import annotations

import numpy as np
from scipy.ndimage import uniform_filter1d


def _scaled_inverse(J: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    d = np.linalg.norm(J, axis=0)
    d[d == 0] = 1.0
    inv = np.linalg.pinv((J / d).T @ (J / d))
    return inv, d


def textbook_covariance(J: np.ndarray, r: np.ndarray, n_params: int | None = None) -> np.ndarray:
    """``s^2 (J^T J)^-1`` with ``s^2 = |r|^2 / (N - P)``."""
    p = J.shape[1] if n_params is None else n_params
    s2 = float(r @ r) / max(1, r.size - p)
    inv, d = _scaled_inverse(J)
    return s2 * inv / np.outer(d, d)


def sandwich_covariance(J: np.ndarray, r: np.ndarray, smooth_bins: int = 64) -> np.ndarray:
    """The residual-spectrum sandwich of the module docstring."""
    n = r.size
    inv, d = _scaled_inverse(J)
    Jf = np.fft.rfft(J / d, axis=0)
    power = np.abs(np.fft.rfft(r)) ** 2 / n
    power = uniform_filter1d(power, max(1, smooth_bins), mode="nearest")
    weights = np.full(power.size, 2.0)
    weights[0] = 1.0
    if n % 2 == 0:
        weights[-1] = 1.0
    middle = (Jf.conj().T * (weights * power)) @ Jf / n
    cov = inv @ middle.real @ inv
    return cov / np.outer(d, d)
