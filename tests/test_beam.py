"""Tests of the pseudo-clamped Euler-Bernoulli link model (paper eqs. 3-9)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.linalg import eigh

from flexlink.model.beam import (
    BeamModes,
    BeamParameters,
    beam_modes,
    fit_tip_mass_ratio,
    frequency_parameters,
    tip_participations,
)

MU_ROBUST = [0.0, 0.01, 0.1, 1.0, 10.0, 100.0]


def frequency_function(b: np.ndarray, mu: float, j: float = 0.0) -> np.ndarray:
    """Frequency equation divided by cosh b (1 + mu b + j b^3 + mu j b^4), written here
    independently of the module."""
    c, s, th = np.cos(b), np.sin(b), np.tanh(b)
    sech = 1.0 / np.cosh(np.minimum(b, 700.0))
    f = sech + c + mu * b * (c * th - s) - j * b**3 * (s + c * th) + mu * j * b**4 * (sech - c)
    return f / (1.0 + mu * b + j * b**3 + mu * j * b**4)


def boundary_determinant(b: float, mu: float, j: float) -> float:
    """det of the 4x4 boundary matrix for phi = A cosh + B sinh + C cos + D sin (u = b x/L)."""
    ch, sh, c, s = math.cosh(b), math.sinh(b), math.cos(b), math.sin(b)
    # rows: phi(0), phi'(0), phi''(L) - j b^3 phi'(L), phi'''(L) + mu b phi(L)
    d1 = np.array([sh, ch, -s, c])
    d2 = np.array([ch, sh, -c, -s])
    d0 = np.array([ch, sh, c, s])
    d3 = np.array([sh, ch, s, -c])
    mat = np.array([[1.0, 0.0, 1.0, 0.0], [0.0, 1.0, 0.0, 1.0], d2 - j * b**3 * d1, d3 + mu * b * d0])
    return float(np.linalg.det(mat))


def bisect_roots(fun, b_max: float, step: float = 1e-3) -> np.ndarray:
    """All sign changes of fun on (0, b_max], refined by plain bisection to 1e-13."""
    grid = np.arange(step, b_max, step)
    vals = np.array([fun(b) for b in grid])
    roots = []
    for k in np.flatnonzero(vals[:-1] * vals[1:] < 0):
        lo, hi, flo = grid[k], grid[k + 1], vals[k]
        while hi - lo > 1e-13:
            mid = 0.5 * (lo + hi)
            fm = fun(mid)
            lo, hi, flo = (mid, hi, fm) if fm * flo > 0 else (lo, mid, flo)
        roots.append(0.5 * (lo + hi))
    return np.array(roots)


def fe_model(mu: float, j: float = 0.0, n_el: int = 40):
    """Hermite-cubic FE cantilever (rho = EI = L = 1), consistent mass, payload at the tip.

    Returns (b_i, gamma_i, phi_i(L)) with b_i = sqrt(w_i), signs such that gamma_i > 0."""
    h = 1.0 / n_el
    ke = (
        np.array(
            [
                [12, 6 * h, -12, 6 * h],
                [6 * h, 4 * h**2, -6 * h, 2 * h**2],
                [-12, -6 * h, 12, -6 * h],
                [6 * h, 2 * h**2, -6 * h, 4 * h**2],
            ]
        )
        / h**3
    )
    me = (
        np.array(
            [
                [156, 22 * h, 54, -13 * h],
                [22 * h, 4 * h**2, 13 * h, -3 * h**2],
                [54, 13 * h, 156, -22 * h],
                [-13 * h, -3 * h**2, -22 * h, 4 * h**2],
            ]
        )
        * h
        / 420
    )
    ndof = 2 * (n_el + 1)
    K, M = np.zeros((ndof, ndof)), np.zeros((ndof, ndof))
    for e in range(n_el):
        sl = slice(2 * e, 2 * e + 4)
        K[sl, sl] += ke
        M[sl, sl] += me
    M[-2, -2] += mu
    M[-1, -1] += j
    K, M = K[2:, 2:], M[2:, 2:]
    lam, vec = eigh(K, M)  # vectors are M-normalised
    rigid = np.column_stack((np.linspace(h, 1.0, n_el), np.ones(n_el))).ravel()
    gamma = vec.T @ M @ rigid
    sign = np.sign(gamma)
    return np.sqrt(np.sqrt(lam)), gamma * sign, vec[-2] * sign


def gauss_rule(L: float, panels: int = 200, order: int = 10) -> tuple[np.ndarray, np.ndarray]:
    """Composite Gauss-Legendre rule on [0, L]."""
    x, w = np.polynomial.legendre.leggauss(order)
    edges = np.linspace(0.0, L, panels + 1)
    mid, half = 0.5 * (edges[1:] + edges[:-1]), 0.5 * np.diff(edges)
    return (mid[:, None] + half[:, None] * x).ravel(), (half[:, None] * w).ravel()


# ---------------------------------------------------------------- frequency equation


def test_clamped_free_roots_match_published_values():
    b = frequency_parameters(0.0, 4)
    np.testing.assert_allclose(b, [1.8751040687, 4.6940911330, 7.8547574382, 10.995540735], rtol=0, atol=1e-8)


@pytest.mark.parametrize("mu", [0.02, 0.1, 0.5, 1.0, 10.0])
@pytest.mark.parametrize("j", [0.0, 0.3])
def test_roots_agree_with_4x4_boundary_determinant(mu, j):
    b = frequency_parameters(mu, 4, j)
    ref = bisect_roots(lambda x: boundary_determinant(x, mu, j), b[-1] + 0.5)[:4]
    np.testing.assert_allclose(b, ref, rtol=1e-10)  # observed <= 3e-13


def test_blevins_unit_mass_ratio():
    # Blevins, Formulas for natural frequency and mode shape, cantilever with tip mass m = rho L
    np.testing.assert_allclose(frequency_parameters(1.0, 3), [1.24792, 4.03114, 7.13413], atol=1e-5)


def test_notes_roots_at_mu_002():
    np.testing.assert_allclose(frequency_parameters(0.02, 4), [1.8393, 4.6100, 7.7218, 10.8195], atol=5e-5)


@pytest.mark.parametrize("mu", MU_ROBUST)
def test_root_robustness_30_modes(mu):
    b = frequency_parameters(mu, 30)
    assert b.shape == (30,)
    assert np.all(np.diff(b) > 2.5)
    assert np.max(np.abs(frequency_function(b, mu))) < 1e-9
    i = np.arange(1, 31)
    # mass can only lower a root: between the clamped-pinned (shifted) and clamped-free ones
    assert np.all(b <= frequency_parameters(0.0, 30) + 1e-12)
    assert np.all(b[1:] > (4 * i[1:] - 3) * math.pi / 4)
    if mu == 0.0:
        np.testing.assert_allclose(b[19:], (2 * i[19:] - 1) * math.pi / 2, atol=1e-12)
    else:
        # for large b: tan b = 1 + 1/(mu b), i.e. roots -> (4i - 3) pi / 4 from above
        asym = (i - 1) * math.pi + np.arctan(1.0 + 1.0 / (mu * b))
        np.testing.assert_allclose(b[19:], asym[19:], atol=1e-10)
        dev = b - (4 * i - 3) * math.pi / 4
        assert np.all(np.diff(dev[9:]) < 0)


@pytest.mark.parametrize("mu", [0.0, 1.0, 100.0])
@pytest.mark.parametrize("j", [0.01, 1.0, 10.0])
def test_root_robustness_with_rotary_inertia(mu, j):
    b = frequency_parameters(mu, 30, j)
    assert np.all(np.diff(b) > 0.4)
    assert np.max(np.abs(frequency_function(b, mu, j))) < 1e-9
    grid = np.linspace(1e-4, b[-1] + 1e-9, 200_001)  # independent fine scan
    vals = frequency_function(grid, mu, j)
    assert np.count_nonzero(vals[:-1] * vals[1:] < 0) == 30


def test_rotary_inertia_limits():
    # j -> inf: tip slope held (clamped-sliding roots tan b + tanh b = 0) plus one mode -> 0
    b = frequency_parameters(0.0, 4, 1e8)
    np.testing.assert_allclose(b[1:], [2.3650204, 5.4978039, 8.6393798], atol=1e-6)
    # mu, j -> inf: clamped-clamped roots plus two modes -> 0
    b = frequency_parameters(1e8, 5, 1e8)
    np.testing.assert_allclose(b[2:], [4.7300408, 7.8532046, 10.9956078], atol=1e-6)
    np.testing.assert_array_equal(frequency_parameters(0.3, 5, 0.0), frequency_parameters(0.3, 5))


# ---------------------------------------------------------------- FE cross-check


@pytest.mark.parametrize(("mu", "j"), [(0.0, 0.0), (0.02, 0.0), (1.0, 0.0), (0.5, 0.1)])
def test_finite_element_model_agrees(mu, j):
    b_fe, gamma_fe, tip_fe = fe_model(mu, j)
    params = BeamParameters(
        rho_kg_per_m=2.0, EI_N_m2=3.0, length_m=1.5, tip_mass_kg=mu * 2.0 * 1.5, tip_inertia_kg_m2=j * 2.0 * 1.5**3
    )
    modes = beam_modes(params, 5)
    w_fe = b_fe[:5] ** 2 * math.sqrt(3.0 / (2.0 * 1.5**4))
    np.testing.assert_allclose(modes.omega_rad_s, w_fe, rtol=5e-3)
    # observed with 40 elements: 1e-5 at mode 5, falling as h^4 (FE is an upper bound)
    np.testing.assert_allclose(modes.omega_rad_s, w_fe, rtol=2e-5)
    # dimensionless participations are invariant; gamma scales with sqrt(rho) L^(3/2)
    np.testing.assert_allclose(modes.tip_participation, tip_fe[:5] * gamma_fe[:5], atol=5e-6)
    np.testing.assert_allclose(modes.gamma / (math.sqrt(2.0) * 1.5**1.5), gamma_fe[:5], rtol=2e-4)


# ---------------------------------------------------------------- modes


@pytest.mark.parametrize(("mu", "j"), [(0.0, 0.0), (0.02, 0.0), (100.0, 0.0), (1.0, 10.0)])
def test_mass_normalisation_and_orthogonality(mu, j):
    rho, EI, L = 0.7, 2.5, 1.3
    p = BeamParameters(rho, EI, L, mu * rho * L, j * rho * L**3)
    modes = beam_modes(p, 30)
    x, w = gauss_rule(L)
    phi = modes.shape(x)
    gram = (
        rho * (phi * w) @ phi.T
        + p.tip_mass_kg * np.outer(modes.phi_tip, modes.phi_tip)
        + p.tip_inertia_kg_m2 * np.outer(modes.dphi_tip, modes.dphi_tip)
    )
    np.testing.assert_allclose(gram, np.eye(30), atol=1e-8)
    gamma = rho * phi @ (w * x) + p.tip_mass_kg * L * modes.phi_tip + p.tip_inertia_kg_m2 * modes.dphi_tip
    np.testing.assert_allclose(gamma, modes.gamma, rtol=1e-9)
    assert np.all(modes.gamma > 0)
    # boundary values and derivatives consistent with the shape functions
    np.testing.assert_allclose(modes.shape(np.array([0.0, L]))[:, 1], modes.phi_tip, atol=1e-12)
    np.testing.assert_allclose(modes.shape(np.array([0.0]))[:, 0], 0.0, atol=1e-12)
    dx = 1e-6
    fd = (modes.shape(np.array([0.4 + dx])) - modes.shape(np.array([0.4 - dx])))[:5, 0] / (2 * dx)
    np.testing.assert_allclose(fd, modes.slope(np.array([0.4]))[:5, 0], rtol=1e-6)


@pytest.mark.parametrize(("mu", "j"), [(0.0, 0.0), (0.02, 0.0), (1.0, 0.0), (100.0, 0.0), (0.5, 0.1), (1.0, 10.0)])
def test_root_curvature_identity(mu, j):
    # EI phi_i''(0) = w_i^2 gamma_i, hence k_i = -c_i gamma_i = w_i^2 gamma_i^2
    rho, EI, L = 1.9, 0.8, 0.9
    modes = beam_modes(BeamParameters(rho, EI, L, mu * rho * L, j * rho * L**3), 30)
    lhs = EI * modes.curvature_root
    rhs = modes.omega_rad_s**2 * modes.gamma
    np.testing.assert_allclose(lhs, rhs, rtol=1e-8)
    np.testing.assert_allclose(modes.curvature(np.array([0.0]))[:, 0], modes.curvature_root, rtol=1e-13)
    np.testing.assert_allclose(-modes.coupling_gain * modes.gamma, rhs * modes.gamma, rtol=1e-8)


@pytest.mark.parametrize(
    ("mu", "j", "tol_p"), [(0.0, 0.0, 5e-4), (0.02, 0.0, 1e-4), (1.0, 0.0, 1e-5), (0.5, 0.1, 1e-4)]
)
def test_completeness_relations(mu, j, tol_p):
    # Expanding the rigid rotation x in modes: sum phi_i(L) gamma_i = L, sum gamma_i^2 = I_hub.
    # Observed truncation error 1 - sum_{i<=N} p_i: mu = 0 decays as N^-2 (2.0e-3 at N = 10,
    # 2.2e-4 at N = 30); a tip mass speeds it up (mu = 0.02: 1.2e-3, 6.6e-5). The sum of
    # gamma^2 converges faster (relative tail ~1.5e-6 at N = 30).
    rho, EI, L = 1.2, 5.0, 0.8
    m, J = mu * rho * L, j * rho * L**3
    modes = beam_modes(BeamParameters(rho, EI, L, m, J), 30)
    assert abs(1.0 - modes.tip_participation.sum()) < tol_p
    np.testing.assert_allclose(modes.tip_participation, modes.phi_tip * modes.gamma / L)
    inertia = rho * L**3 / 3 + m * L**2 + J
    assert abs(1.0 - np.sum(modes.gamma**2) / inertia) < 5e-6
    # the truncation error decreases with the number of modes
    p = modes.tip_participation
    errs = [abs(1.0 - p[:n].sum()) for n in (5, 10, 20, 30)]
    assert errs == sorted(errs, reverse=True)


def test_tip_participations_notes_values():
    p = tip_participations(0.02, 4)
    # docs/paper-notes.md, to the digits given
    assert np.all(np.abs(p - [1.13, -0.169, 0.057, -0.027]) <= [5e-3, 5e-4, 5e-4, 5e-4])
    scaled = beam_modes(BeamParameters(3.0, 40.0, 1.7, 0.02 * 3.0 * 1.7), 4)
    np.testing.assert_allclose(scaled.tip_participation, p, rtol=1e-10)


def test_pea_gains():
    modes = beam_modes(BeamParameters(1.0, 2.0, 1.0, 0.02), 4)
    b = modes.pea_gains(0.0, 0.1, 0.5)
    slope = modes.slope(np.array([0.0, 0.1]))
    np.testing.assert_allclose(b, 0.5 * (slope[:, 1] - slope[:, 0]))
    np.testing.assert_allclose(slope[:, 0], 0.0, atol=1e-12)
    assert isinstance(modes, BeamModes)


def test_fit_tip_mass_ratio():
    mu = fit_tip_mass_ratio((6.29, 17.59, 34.61))
    assert abs(mu - 0.02) < 0.005
    b = frequency_parameters(0.37, 4)
    assert abs(fit_tip_mass_ratio((b[1:] / b[0]) ** 2) - 0.37) < 1e-6


# ---------------------------------------------------------------- validation


@pytest.mark.parametrize(
    ("kwargs", "field"),
    [
        ({"length_m": -1.0}, "length_m"),
        ({"EI_N_m2": 0.0}, "EI_N_m2"),
        ({"rho_kg_per_m": float("nan")}, "rho_kg_per_m"),
        ({"tip_mass_kg": -0.1}, "tip_mass_kg"),
        ({"tip_inertia_kg_m2": float("inf")}, "tip_inertia_kg_m2"),
    ],
)
def test_bad_parameters_name_the_field(kwargs, field):
    args = {"rho_kg_per_m": 1.0, "EI_N_m2": 1.0, "length_m": 1.0} | kwargs
    with pytest.raises(ValueError, match=f"BeamParameters.{field}"):
        BeamParameters(**args)


def test_length_message_is_explicit():
    with pytest.raises(ValueError) as err:
        BeamParameters(1.0, 1.0, -1.0)
    assert str(err.value) == ("BeamParameters.length_m must be a positive finite number of metres, got -1.0")


def test_bad_arguments_raise():
    modes = beam_modes(BeamParameters(1.0, 1.0, 1.0), 3)
    with pytest.raises(ValueError, match="x2_m"):
        modes.pea_gains(0.0, 1.5, 1.0)
    with pytest.raises(ValueError, match="x1_m"):
        modes.pea_gains(-0.1, 0.5, 1.0)
    with pytest.raises(ValueError, match="x1_m"):
        modes.pea_gains(0.5, 0.5, 1.0)
    with pytest.raises(ValueError, match="moment_per_volt"):
        modes.pea_gains(0.0, 0.5, float("nan"))
    with pytest.raises(ValueError, match="x_m"):
        modes.shape(np.array([1.2]))
    for bad in (0, -2, 1.5, True):
        with pytest.raises(ValueError, match="n_modes"):
            frequency_parameters(0.0, bad)
    with pytest.raises(ValueError, match="n_modes"):
        beam_modes(BeamParameters(1.0, 1.0, 1.0), 0)
    with pytest.raises(ValueError, match="tip_mass_ratio"):
        frequency_parameters(-1.0, 3)
    with pytest.raises(ValueError, match="rotary_inertia_ratio"):
        frequency_parameters(0.0, 3, float("nan"))
    with pytest.raises(ValueError, match="tip_mass_ratio"):
        tip_participations(float("nan"), 3)
    with pytest.raises(ValueError, match="frequency_ratios"):
        fit_tip_mass_ratio([0.5, 3.0])
    with pytest.raises(ValueError, match="frequency_ratios"):
        fit_tip_mass_ratio([])
