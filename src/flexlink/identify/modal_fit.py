"""Prediction-error fit of a sum of lightly damped modes to one record (eqs. 24 and 26).

Model: ``y = sum_i g_i T_i(w_i, z_i) + sum_j c_j R_j + e`` where ``T_i`` is the unit-gain
response of mode ``i`` to the logged input (``discrete.coupling_term`` or
``piezo_term``), ``R_j`` fixed extra regressors (sensor offset, the residual of modes
above the band) and ``e`` the measurement noise. The output error is minimised over
the whole record, simulated from rest:

1. **start values**: the frequencies of the empirical FRF's peaks (``frf.find_modes``);
   each mode's frequency is then searched on a grid finer than the record's resolution
   ``2 pi / T`` (the cost of a mode with damping ``z`` has lobes ``2 pi / T`` wide,
   so a gradient method alone would stop in a side lobe), then its damping on a
   logarithmic grid; two sweeps over the modes;
2. **refinement**: ``scipy.optimize.least_squares`` (trust-region reflective, each
   frequency kept within 20 % of its start, damping in 1e-5..0.5) on all parameters,
   the gains' Jacobian columns being the regressors themselves;
3. **uncertainty**: the covariance of all parameters (frequencies, damping ratios,
   gains, extras) from the Jacobian of the output error at the optimum
   (``uncertainty.sandwich_covariance``, which allows for coloured residuals); the
   gains' columns are the regressors themselves, the others central differences.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from scipy.optimize import least_squares

from flexlink.identify.uncertainty import sandwich_covariance, textbook_covariance

Term = Callable[[float, float], np.ndarray]
"""``(w, z) -> `` unit-gain response of a mode over the record."""


@dataclass(frozen=True)
class ModalFit:
    """Fitted modes of one path with the covariance of ``parameters`` (order in ``names``)."""

    omega_rad_s: np.ndarray
    zeta: np.ndarray
    gain: np.ndarray
    extra: np.ndarray
    extra_names: tuple[str, ...]
    covariance: np.ndarray
    """Sandwich estimate (``uncertainty.sandwich_covariance``)."""
    covariance_white: np.ndarray
    """Textbook ``s^2 (J^T J)^-1``, for comparison."""
    names: tuple[str, ...]
    prediction: np.ndarray
    residual_std: float
    modes_response: np.ndarray
    """Per mode, its contribution to the prediction (rows)."""

    def std(self) -> np.ndarray:
        return np.sqrt(np.diag(self.covariance))

    def std_of(self, prefix: str) -> np.ndarray:
        s = self.std()
        return np.array([s[i] for i, n in enumerate(self.names) if n.startswith(prefix + "[")])


class _Problem:
    """Regressors of the current modes with their Gram matrix, updated one mode at a time.

    ``term(w, z)`` returns a block of rows per mode: row 0 is the forced response (its
    coefficient is the mode's gain), further rows are nuisance shapes (the free
    response from an unknown initial state).
    """

    def __init__(self, term: Term, y: np.ndarray, extras: np.ndarray, mask: np.ndarray) -> None:
        self.term, self.mask = term, mask
        self.y = y[mask]
        self.extras = extras[:, mask]
        self.yy = float(self.y @ self.y)
        self.m = 1

    def block(self, w: float, z: float) -> np.ndarray:
        return np.atleast_2d(self.term(w, z))[:, self.mask]

    def set_columns(self, omega: np.ndarray, zeta: np.ndarray) -> None:
        blocks = [self.block(w, z) for w, z in zip(omega, zeta, strict=True)]
        self.m = blocks[0].shape[0]
        self.cols = np.vstack([*blocks, self.extras])
        self.gram = self.cols @ self.cols.T
        self.cy = self.cols @ self.y

    def replace(self, i: int, block: np.ndarray) -> None:
        for r in range(self.m):
            j = i * self.m + r
            self.cols[j] = block[r]
            row = self.cols @ block[r]
            self.gram[j, :] = row
            self.gram[:, j] = row
            self.cy[j] = block[r] @ self.y

    def coefficients(self) -> np.ndarray:
        d = np.sqrt(np.maximum(np.diag(self.gram), 1e-300))
        coef, *_ = np.linalg.lstsq(self.gram / np.outer(d, d), self.cy / d, rcond=None)
        return coef / d

    def cost(self) -> float:
        c = self.coefficients()
        return self.yy - 2.0 * float(c @ self.cy) + float(c @ self.gram @ c)


def _grid_search(p: _Problem, omega: np.ndarray, zeta: np.ndarray, resolution: np.ndarray) -> None:
    p.set_columns(omega, zeta)
    for sweep in range(2):
        for i in range(omega.size):
            best = (p.cost(), omega[i], zeta[i])
            span = 1.5 if sweep == 0 else 0.3
            for w in omega[i] + resolution[i] * np.linspace(-span, span, 25):
                if w <= 0:
                    continue
                p.replace(i, p.block(w, zeta[i]))
                c = p.cost()
                if c < best[0]:
                    best = (c, w, zeta[i])
            omega[i] = best[1]
            for z in np.geomspace(2e-4, 0.1, 19):
                p.replace(i, p.block(omega[i], z))
                c = p.cost()
                if c < best[0]:
                    best = (c, omega[i], z)
            zeta[i] = best[2]
            p.replace(i, p.block(omega[i], zeta[i]))


def fit_modes(
    term: Term,
    y: np.ndarray,
    omega0: np.ndarray,
    resolution_rad_s: np.ndarray,
    extras: dict[str, np.ndarray] | None = None,
    mask: np.ndarray | None = None,
    zeta0: float | np.ndarray = 0.005,
    fixed: bool = False,
) -> ModalFit:
    """Fit the modes starting near ``omega0`` to ``y`` (module docstring); ``mask`` selects the fitted samples.

    ``term(w, z)``: the mode's unit-gain response, or a block whose first row is that
    and whose other rows are nuisance shapes (``_Problem``). ``fixed``: keep ``omega0``
    and ``zeta0`` (the modes found on the other path) and fit the gains only.
    """
    y = np.asarray(y, dtype=float)
    mask = np.ones(y.size, bool) if mask is None else np.asarray(mask, bool)
    extras = extras or {}
    ext = np.array(list(extras.values())) if extras else np.zeros((0, y.size))
    p = _Problem(term, y, ext, mask)
    omega = np.array(omega0, dtype=float)
    zeta = np.broadcast_to(np.asarray(zeta0, dtype=float), omega.shape).copy()
    n, n_ext = omega.size, ext.shape[0]
    if fixed:
        p.set_columns(omega, zeta)
    else:
        _grid_search(p, omega, zeta, np.broadcast_to(resolution_rad_s, omega.shape).astype(float))
    m = p.m
    coef = p.coefficients()

    def unpack(x: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        return x[:n], np.exp(x[n : 2 * n]), x[2 * n :]

    def columns(w: np.ndarray, z: np.ndarray) -> np.ndarray:
        return np.vstack([p.block(w[i], z[i]) for i in range(n)] + [p.extras])

    def residual(x: np.ndarray) -> np.ndarray:
        w, z, c = unpack(x)
        return c @ columns(w, z) - p.y

    def jacobian(x: np.ndarray) -> np.ndarray:
        w, z, c = unpack(x)
        cb = [c[i * m : (i + 1) * m] for i in range(n)]
        dw = [cb[i] @ _central(lambda v, i=i: p.block(v, z[i]), w[i], 1e-6 * w[i]) for i in range(n)]
        # d/d(log z) = z d/dz
        dz = [z[i] * (cb[i] @ _central(lambda v, i=i: p.block(w[i], v), z[i], 1e-3 * z[i])) for i in range(n)]
        return np.vstack([*dw, *dz, columns(w, z)]).T

    x = np.concatenate((omega, np.log(zeta), coef))
    if not fixed:
        lo = np.concatenate((0.8 * omega, np.full(n, np.log(1e-5)), np.full(coef.size, -np.inf)))
        hi = np.concatenate((1.2 * omega, np.full(n, np.log(0.5)), np.full(coef.size, np.inf)))
        span = hi[: 2 * n] - lo[: 2 * n]
        x[: 2 * n] = np.clip(x[: 2 * n], lo[: 2 * n] + 1e-9 * span, hi[: 2 * n] - 1e-9 * span)
        x = least_squares(residual, x, jac=jacobian, method="trf", bounds=(lo, hi), x_scale="jac", max_nfev=50).x
    omega, zeta, coef = unpack(x)
    J = jacobian(x)
    r = residual(x)
    if fixed:  # frequencies and damping are not estimated here: no variance from this path
        J[:, : 2 * n] = 0.0
    s2 = float(r @ r) / max(1, r.size - J.shape[1])
    scale_back = np.concatenate((np.ones(n), zeta, np.ones(coef.size)))  # zeta columns were d/d(log z)
    cov = sandwich_covariance(J, r) * np.outer(scale_back, scale_back)
    cov_white = textbook_covariance(J, r) * np.outer(scale_back, scale_back)
    gain_index = 2 * n + m * np.arange(n)
    keep = np.concatenate((np.arange(2 * n), gain_index, 2 * n + n * m + np.arange(n_ext)))
    cov, cov_white = cov[np.ix_(keep, keep)], cov_white[np.ix_(keep, keep)]
    gains, extra = coef[m * np.arange(n)], coef[n * m :]
    blocks = [np.atleast_2d(term(w, z)) for w, z in zip(omega, zeta, strict=True)]
    modes_response = np.array([g * b[0] for g, b in zip(gains, blocks, strict=True)]).reshape(-1, y.size)
    full = np.vstack([*blocks, ext]) if n_ext else np.vstack(blocks)
    prediction = coef @ full
    names = (
        tuple(f"omega[{i}]" for i in range(n))
        + tuple(f"zeta[{i}]" for i in range(n))
        + tuple(f"gain[{i}]" for i in range(n))
        + tuple(extras)
    )
    return ModalFit(
        omega_rad_s=omega,
        zeta=zeta,
        gain=gains,
        extra=extra,
        extra_names=tuple(extras),
        covariance=cov,
        covariance_white=cov_white,
        names=names,
        prediction=prediction,
        residual_std=float(np.sqrt(s2)),
        modes_response=modes_response,
    )


def _central(f: Callable[[float], np.ndarray], x: float, h: float) -> np.ndarray:
    return (f(x + h) - f(x - h)) / (2.0 * h)
