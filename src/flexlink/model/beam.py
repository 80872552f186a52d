"""Pseudo-clamped Euler-Bernoulli link with a tip payload (paper eqs. 3-9).

In the frame rotating with the hub the deflection ``w(x, t)`` obeys eq. (3),
``rho (x theta_m'' + w_tt) + EI w'''' = M_p''``, is clamped at the hub, eqs. (4)-(5)
``w(0) = w'(0) = 0``, and carries at the tip a payload of mass ``m`` and rotary inertia
``J_tip`` (eqs. 6-7, which have ``J_tip = 0``)::

    EI w''(L) = -J_tip (theta_m'' + w_tt'(L)),    EI w'''(L) = m (L theta_m'' + w_tt(L)).

Free vibration ``w = phi(x) exp(i w t)`` with ``beta^4 = rho w^2 / EI``, ``b = beta L``,
``mu = m / (rho L)`` and ``j = J_tip / (rho L^3)`` gives the frequency equation::

    1 + cos b cosh b + mu b (cos b sinh b - sin b cosh b)
      - j b^3 (sin b cosh b + cos b sinh b) + mu j b^4 (1 - cos b cosh b) = 0

(``j = 0``: the equation of the notes). Modes are mass normalised,
``int rho phi_i phi_k dx + m phi_i(L) phi_k(L) + J_tip phi_i'(L) phi_k'(L) = delta_ik``,
and each mode's sign is chosen so that its base-rotation participation
``gamma_i = int rho x phi_i dx + m L phi_i(L) + J_tip phi_i'(L)`` is positive (then
``phi_i''(0) > 0`` and ``c_i < 0``). With ``w(x, t) = sum_i phi_i(x) q_i(t)`` and a
piezo patch on ``[x1, x2]`` with moment ``M_p = k_p V_p`` the modal equations are::

    q_i'' + 2 z_i w_i q_i' + w_i^2 q_i = -gamma_i theta_m'' + b_i V_p,
    b_i = k_p (phi_i'(x2) - phi_i'(x1)),
    Gamma_coup = -EI w''(0, t) = sum_i c_i q_i,  c_i = -EI phi_i''(0)        (eq. 2)
    theta_t = theta_m + sum_i phi_i(L) q_i / L,   v_t = sum_i phi_i(L) q_i'  (eqs. 8-9)

Beam theory gives ``EI phi_i''(0) = w_i^2 gamma_i``, so the residues of
``Gamma_coup / theta_m = sum_i k_i s^2 / (s^2 + 2 z_i w_i s + w_i^2)`` (eq. 24) are
``k_i = -c_i gamma_i = w_i^2 gamma_i^2``. Expanding the rigid rotation ``x`` in modes
gives ``sum_i phi_i(L) gamma_i = L`` (``sum_i p_i = 1`` for the tip participations
``p_i = phi_i(L) gamma_i / L``) and ``sum_i gamma_i^2 = int rho x^2 dx + m L^2 + J_tip``.

Numerics: roots by a sign-change scan of the frequency equation divided by
``cosh b (1 + mu b + j b^3 + mu j b^4)`` and ``brentq``; the number of roots found is
checked against the Wittrick-Williams count. Shapes use the bounded basis
``cos(beta x), sin(beta x), exp(-beta x), exp(-beta (L - x))`` so high modes stay accurate.
"""

from __future__ import annotations

import math
import operator
from collections.abc import Sequence
from dataclasses import dataclass
from functools import lru_cache

import numpy as np
from scipy.optimize import brentq, minimize_scalar

_SCAN_STEP = 0.01  # grid step in b; roots are >= 0.44 apart for mu <= 100, j <= 10


def _finite(name: str, value: float, *, positive: bool, what: str) -> float:
    try:
        x = float(value)
    except (TypeError, ValueError):
        x = math.nan
    if not math.isfinite(x) or x < 0.0 or (positive and x == 0.0):
        kind = "positive" if positive else "non-negative"
        raise ValueError(f"{name} must be a {kind} finite number{what}, got {value!r}")
    return x


def _n_modes(n_modes: int) -> int:
    try:
        n = operator.index(n_modes)
    except TypeError:
        n = 0
    if isinstance(n_modes, bool) or n < 1:
        raise ValueError(f"n_modes must be an integer >= 1, got {n_modes!r}")
    return n


def _trig(b: np.ndarray) -> tuple[np.ndarray, ...]:
    """cos b, sin b, tanh b, 1/cosh b without overflow."""
    e = np.exp(-2.0 * b)
    return np.cos(b), np.sin(b), np.tanh(b), 2.0 * np.sqrt(e) / (1.0 + e)


def _scaled_equation(b: np.ndarray | float, mu: float, j: float) -> np.ndarray:
    """Frequency equation (module docstring) divided by cosh b (1 + mu b + j b^3 + mu j b^4)."""
    b = np.asarray(b, dtype=float)
    c, s, th, sech = _trig(b)
    f = sech + c + mu * b * (c * th - s) - j * b**3 * (s + c * th) - mu * j * b**4 * (c - sech)
    return f / (1.0 + mu * b + j * b**3 + mu * j * b**4)


def _count_below(b: float, mu: float, j: float) -> int:
    """Wittrick-Williams count of roots below ``b``: clamped-clamped count + sign count of
    the tip dynamic stiffness (units EI/L^3, rotation scaled by L) minus the payload."""
    c, s, th, sech = (float(v) for v in _trig(np.asarray(b)))
    d = sech - c  # (1 - cos b cosh b) / cosh b
    i = math.floor(b / math.pi)
    j0 = i - (1 - (-1) ** i * int(np.sign(d))) // 2
    k11 = b**3 * (c * th + s) / d - mu * b**4
    k12 = b**2 * s * th / d
    k22 = b * (s - c * th) / d - j * b**4
    det = k11 * k22 - k12**2
    return j0 + (1 if det < 0.0 else (2 if k11 < 0.0 else 0))


def frequency_parameters(tip_mass_ratio: float, n_modes: int, rotary_inertia_ratio: float = 0.0) -> np.ndarray:
    """Roots ``beta_i L`` of the clamped / tip-payload frequency equation (eqs. 3-7).

    Parameters
    ----------
    tip_mass_ratio : float
        ``mu = m / (rho L) >= 0``.
    n_modes : int
        Number of roots, ``>= 1``.
    rotary_inertia_ratio : float, optional
        ``j = J_tip / (rho L^3) >= 0`` (0 in the paper).

    Returns
    -------
    numpy.ndarray
        The first ``n_modes`` positive roots, ascending (``w_i = (beta_i L)^2 sqrt(EI/(rho L^4))``).
    """
    mu = _finite("tip_mass_ratio", tip_mass_ratio, positive=False, what="")
    j = _finite("rotary_inertia_ratio", rotary_inertia_ratio, positive=False, what="")
    n = _n_modes(n_modes)
    # Extra mass lowers every root, so root n lies below the clamped-free root n.
    b_max = (2 * n - 1) * math.pi / 2 + 1.0
    expected = _count_below(b_max, mu, j)
    # Very heavy payloads push the two lowest roots towards 0 (their ratio stays > 1.9):
    # a geometric grid near 0 keeps them apart; the uniform grid is refined if needed.
    near_zero = np.geomspace(1e-6, 1.0, 200)
    for refine in range(4):
        uniform = np.linspace(0.0, b_max, math.ceil(b_max / _SCAN_STEP * 4**refine) + 1)
        grid = np.unique(np.concatenate((near_zero, uniform)))
        g = _scaled_equation(grid, mu, j)
        idx = np.flatnonzero(g[:-1] * g[1:] < 0.0)
        if idx.size == expected:
            break
    else:  # pragma: no cover - never observed
        raise RuntimeError(f"root scan failed for mu={mu}, j={j}: {idx.size} != {expected}")

    def fun(b: float) -> float:
        return float(_scaled_equation(b, mu, j))

    roots = [brentq(fun, grid[k], grid[k + 1], xtol=1e-14, rtol=4 * np.finfo(float).eps) for k in idx[:n]]
    return np.array(roots)


@dataclass(frozen=True)
class BeamParameters:
    """Physical data of the link (Section II): ``rho`` [kg/m], ``EI`` [N m^2], ``L`` [m],
    tip payload mass [kg] and rotary inertia [kg m^2] (the paper neglects the latter)."""

    rho_kg_per_m: float
    EI_N_m2: float
    length_m: float
    tip_mass_kg: float = 0.0
    tip_inertia_kg_m2: float = 0.0

    def __post_init__(self) -> None:
        checks = (
            ("rho_kg_per_m", True, " of kilograms per metre"),
            ("EI_N_m2", True, " of newton square metres"),
            ("length_m", True, " of metres"),
            ("tip_mass_kg", False, " of kilograms"),
            ("tip_inertia_kg_m2", False, " of kilogram square metres"),
        )
        for name, positive, what in checks:
            value = _finite(f"BeamParameters.{name}", getattr(self, name), positive=positive, what=what)
            object.__setattr__(self, name, value)


@dataclass(frozen=True)
class BeamModes:
    """Mass-normalised modes of the link (eqs. 3-7); see the module docstring.

    ``shape_coefficients[i]`` multiply ``cos(beta_i x), sin(beta_i x), exp(-beta_i x),
    exp(-beta_i (L - x))``; ``beta_i = beta_L[i] / length_m``.
    """

    beta_L: np.ndarray
    omega_rad_s: np.ndarray
    gamma: np.ndarray
    phi_tip: np.ndarray
    dphi_tip: np.ndarray
    curvature_root: np.ndarray
    coupling_gain: np.ndarray
    tip_participation: np.ndarray
    length_m: float
    shape_coefficients: np.ndarray

    def _derivative(self, x_m: np.ndarray, order: int) -> np.ndarray:
        x = np.atleast_1d(np.asarray(x_m, dtype=float))
        L = self.length_m
        if not np.all(np.isfinite(x)) or np.any(x < -1e-12 * L) or np.any(x > L * (1 + 1e-12)):
            raise ValueError(f"x_m must lie in [0, length_m] = [0, {L}] m")
        beta = self.beta_L[:, None] / L
        u, v = beta * x[None, :], beta * (x[None, :] - L)
        P, Q, R, S = (self.shape_coefficients[:, k, None] for k in range(4))
        shift = order * math.pi / 2
        val = P * np.cos(u + shift) + Q * np.sin(u + shift) + (-1) ** order * R * np.exp(-u) + S * np.exp(v)
        return beta**order * val

    def shape(self, x_m: np.ndarray) -> np.ndarray:
        """Mode shapes ``phi_i(x)`` [m per unit modal coordinate], shape (n_modes, len(x))."""
        return self._derivative(x_m, 0)

    def slope(self, x_m: np.ndarray) -> np.ndarray:
        """Slopes ``phi_i'(x)``, shape (n_modes, len(x))."""
        return self._derivative(x_m, 1)

    def curvature(self, x_m: np.ndarray) -> np.ndarray:
        """Curvatures ``phi_i''(x)``, shape (n_modes, len(x)); ``-EI phi_i''(0) = c_i`` (eq. 2)."""
        return self._derivative(x_m, 2)

    def pea_gains(self, x1_m: float, x2_m: float, moment_per_volt_N_m_per_V: float) -> np.ndarray:
        """Modal input gains of a piezo patch on ``[x1, x2]`` (right side of eq. 3).

        With ``M_p = k_p V_p`` on the patch, ``b_i = k_p (phi_i'(x2) - phi_i'(x1))``
        [1/(V s^2) per unit modal coordinate].
        """
        L = self.length_m
        x1 = _finite("x1_m", x1_m, positive=False, what=" of metres")
        x2 = _finite("x2_m", x2_m, positive=True, what=" of metres")
        if x2 > L:
            raise ValueError(f"x2_m must not exceed the link length {L} m, got {x2_m!r}")
        if x1 >= x2:
            raise ValueError(f"x1_m must be smaller than x2_m = {x2} m, got {x1_m!r}")
        try:
            kp = float(moment_per_volt_N_m_per_V)
        except (TypeError, ValueError):
            kp = math.nan
        if not math.isfinite(kp):
            raise ValueError(
                f"moment_per_volt_N_m_per_V must be a finite number of N m per V, got {moment_per_volt_N_m_per_V!r}"
            )
        slopes = self.slope(np.array([x1, x2]))
        return kp * (slopes[:, 1] - slopes[:, 0])


def _mode(b: float, mu: float, j: float) -> tuple[np.ndarray, float, float]:
    """Coefficients (P, Q, R, S) of a mode in the bounded basis satisfying eqs. (4)-(7),
    and its tip deflection and slope ``d phi / d(beta x)`` at ``x = L``."""
    c, s, e, jb, mb = math.cos(b), math.sin(b), math.exp(-b), j * b**3, mu * b
    rows = np.array(
        [
            [1.0, 0.0, 1.0, e],  # phi(0) = 0
            [0.0, 1.0, -1.0, e],  # phi'(0) = 0
            [-c + jb * s, -s - jb * c, e * (1 + jb), 1 - jb],  # phi'' - j b^3 phi' = 0 at tip
            [s + mb * c, -c + mb * s, e * (mb - 1), 1 + mb],  # phi''' + mu b phi = 0 at tip
        ]
    )
    # b is known to ~1 ulp, so only three conditions can hold exactly: keep the tip one
    # whose violation would weigh more (its row scales as 1 + j b^3, resp. b (1 + mu b)).
    keep_moment = 1 + jb > b * (1 + mb)
    sub = rows[[0, 1, 2 if keep_moment else 3]]
    coef = np.linalg.svd(sub / np.linalg.norm(sub, axis=1, keepdims=True))[2][-1]
    P, Q, R, S = coef
    tip, slope = P * c + Q * s + R * e + S, -P * s + Q * c - R * e + S
    # A heavy payload makes the tip deflection (slope) small: take it from the exactly
    # enforced boundary condition instead of the cancelling sum.
    if keep_moment and jb > 1.0:
        slope = (-P * c - Q * s + R * e + S) / jb
    elif not keep_moment and mb > 1.0:
        tip = -(P * s - Q * c - R * e + S) / mb
    return coef, tip, slope


@lru_cache(maxsize=64)
def _gauss_legendre(n: int) -> tuple[np.ndarray, np.ndarray]:
    """Quadrature nodes and weights on [-1, 1] (cached: never mutated)."""
    return np.polynomial.legendre.leggauss(n)


def beam_modes(params: BeamParameters, n_modes: int) -> BeamModes:
    """Natural frequencies and mass-normalised modes of the link (eqs. 3-7).

    Parameters
    ----------
    params : BeamParameters
        Link data.
    n_modes : int
        Number of modes, ``>= 1``.

    Returns
    -------
    BeamModes
        Modes signed so that ``gamma_i > 0``; integrals by Gauss-Legendre quadrature.
    """
    n = _n_modes(n_modes)
    rho, EI, L = params.rho_kg_per_m, params.EI_N_m2, params.length_m
    m, J = params.tip_mass_kg, params.tip_inertia_kg_m2
    mu, jr = m / (rho * L), J / (rho * L**3)
    bL = frequency_parameters(mu, n, jr)
    omega = bL**2 * math.sqrt(EI / (rho * L**4))
    parts = [_mode(b, mu, jr) for b in bL]
    coef = np.array([p[0] for p in parts])
    tip = np.array([p[1] for p in parts])
    dtip = np.array([p[2] for p in parts]) * bL / L
    xq, wq = _gauss_legendre(64 + int(1.5 * bL[-1]))
    xq, wq = 0.5 * L * (xq + 1.0), 0.5 * L * wq
    zeros = np.zeros(n)
    phi_q = BeamModes(bL, omega, zeros, zeros, zeros, zeros, zeros, zeros, L, coef).shape(xq)
    scale = 1.0 / np.sqrt(rho * (phi_q**2) @ wq + m * tip**2 + J * dtip**2)
    gamma = scale * (rho * phi_q @ (wq * xq) + m * L * tip + J * dtip)
    scale = np.where(gamma < 0.0, -scale, scale)  # sign convention: gamma_i > 0
    coef, tip, dtip, gamma = coef * scale[:, None], tip * scale, dtip * scale, np.abs(gamma)
    curv0 = (bL / L) ** 2 * (-coef[:, 0] + coef[:, 2] + coef[:, 3] * np.exp(-bL))
    return BeamModes(bL, omega, gamma, tip, dtip, curv0, -EI * curv0, tip * gamma / L, L, coef)


def tip_participations(tip_mass_ratio: float, n_modes: int) -> np.ndarray:
    """Dimensionless tip participations ``p_i = phi_i(L) gamma_i / L`` (eq. 8).

    They depend only on ``mu = m / (rho L)``; ``sum_i p_i -> 1``.
    """
    mu = _finite("tip_mass_ratio", tip_mass_ratio, positive=False, what="")
    return beam_modes(BeamParameters(1.0, 1.0, 1.0, mu), n_modes).tip_participation


def fit_tip_mass_ratio(frequency_ratios: Sequence[float]) -> float:
    """Tip-mass ratio ``mu`` in [0, 100] whose ratios ``w_i / w_1`` (i = 2, 3, ...) best
    match ``frequency_ratios`` in the least-squares sense on ``log`` (cf. eqs. 24, 26)."""
    r = np.asarray(frequency_ratios, dtype=float)
    if r.ndim != 1 or r.size < 1 or not np.all(np.isfinite(r)) or np.any(r <= 1.0):
        raise ValueError(
            "frequency_ratios must be a non-empty sequence of finite ratios "
            f"w_i/w_1 > 1 for i = 2, 3, ..., got {frequency_ratios!r}"
        )
    target = np.log(r)

    def cost(mu: float) -> float:
        b = frequency_parameters(max(mu, 0.0), r.size + 1)
        return float(np.sum((2.0 * np.log(b[1:] / b[0]) - target) ** 2))

    grid = np.concatenate(([0.0], np.logspace(-4.0, 2.0, 49)))
    costs = [cost(mu) for mu in grid]
    k = int(np.argmin(costs))
    lo, hi = grid[max(k - 1, 0)], grid[min(k + 1, grid.size - 1)]
    res = minimize_scalar(cost, bounds=(lo, hi), method="bounded", options={"xatol": 1e-9})
    return float(res.x) if res.fun <= costs[k] else float(grid[k])
