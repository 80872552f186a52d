"""Tests of the rig model built from physical parameters (flexlink.model.physical)."""

from __future__ import annotations

import math
from pathlib import Path

import control as ct
import numpy as np
import pytest
from scipy.linalg import eigh

from flexlink.model.physical import PhysicalParameters, modal_damping, physical_modes, physical_platform
from flexlink.model.physical_file import load_physical_parameters, parameters_from_mapping, parameters_to_toml
from flexlink.model.plant import FlexibleLinkPlant

EXAMPLE = Path(__file__).resolve().parents[1] / "examples" / "my_link.toml"


def link(**kw) -> PhysicalParameters:
    base = dict(
        rho_kg_per_m=0.4,
        EI_N_m2=2.0,
        length_m=1.0,
        tip_mass_kg=0.1,
        J0_kg_m2=0.05,
        nu_N_m_s_per_rad=0.2,
        nKm_N_m_per_V=2.0,
        pea_x1_m=0.0,
        pea_x2_m=0.1,
        pea_moment_N_m_per_V=0.01,
        n_modes=4,
        zeta=(0.01,),
    )
    return PhysicalParameters(**(base | kw))


def fe_cantilever(rho, EI, L, m, x2, kp, n_el=50):
    """Hermite-cubic FE of the clamped link with a tip mass and a root patch [0, x2] (x2 on a node).

    Returns w_i, gamma_i, phi_i(L), and the modal PEA forcing b_i = phi_i^T f (f: the patch's
    moment pair, +kp at x2's rotation, the root moment goes into the clamp)."""
    h = L / n_el
    ke = (
        EI
        / h**3
        * np.array(
            [
                [12, 6 * h, -12, 6 * h],
                [6 * h, 4 * h**2, -6 * h, 2 * h**2],
                [-12, -6 * h, 12, -6 * h],
                [6 * h, 2 * h**2, -6 * h, 4 * h**2],
            ]
        )
    )
    me = (
        rho
        * h
        / 420
        * np.array(
            [
                [156, 22 * h, 54, -13 * h],
                [22 * h, 4 * h**2, 13 * h, -3 * h**2],
                [54, 13 * h, 156, -22 * h],
                [-13 * h, -3 * h**2, -22 * h, 4 * h**2],
            ]
        )
    )
    nd = 2 * (n_el + 1)
    K, M = np.zeros((nd, nd)), np.zeros((nd, nd))
    for e in range(n_el):
        s = slice(2 * e, 2 * e + 4)
        K[s, s] += ke
        M[s, s] += me
    M[-2, -2] += m
    K, M = K[2:, 2:], M[2:, 2:]
    lam, vec = eigh(K, M)
    x = np.linspace(h, L, n_el)
    rigid = np.column_stack((x, np.ones(n_el))).ravel()
    gamma = vec.T @ M @ rigid
    sign = np.sign(gamma)
    vec = vec * sign
    f = np.zeros(nd - 2)
    node = round(x2 / h)
    f[2 * node - 1] = kp  # rotation dof of node `node` (dof 0 is the first free node's deflection)
    return np.sqrt(lam), gamma * sign, vec[-2], vec.T @ f


def test_plant_type_and_modal_residues_match_finite_elements():
    p = link()
    plant = physical_platform(p)
    assert isinstance(plant, FlexibleLinkPlant)
    w, gamma, tip, b = fe_cantilever(0.4, 2.0, 1.0, 0.1, 0.1, 0.01)
    np.testing.assert_allclose(plant.link.omega_rad_s, w[:4], rtol=1e-4)
    # eq. (24): k_i = -c_i gamma_i = w_i^2 gamma_i^2; eq. (26): n_i = phi_i(L) b_i
    k = -plant.link.coupling_N_m * plant.link.gamma
    np.testing.assert_allclose(k, w[:4] ** 2 * gamma[:4] ** 2, rtol=1e-3)
    np.testing.assert_allclose(plant.link.phi_tip_m * plant.link.pea_gain_per_V, tip[:4] * b[:4], rtol=2e-3)
    np.testing.assert_allclose(plant.link.phi_tip_m * plant.link.gamma, tip[:4] * gamma[:4], rtol=1e-3)


def test_braked_tip_speed_response_is_the_modal_sum():
    p = link(zeta=(0.02, 0.01))
    plant = physical_platform(p)
    w, _, tip, b = fe_cantilever(0.4, 2.0, 1.0, 0.1, 0.1, 0.01)
    zeta = [0.02, 0.01, 0.01, 0.01]
    ss = plant.linear_ss(locked=True)
    for freq in (3.0, 40.0, 300.0):
        s = 1j * freq
        got = ct.evalfr(ss[3, 1], s)
        ref = sum(tip[i] * b[i] * s / (s**2 + 2 * zeta[i] * w[i] * s + w[i] ** 2) for i in range(4))
        assert abs(got - ref) < 3e-3 * abs(ref)


def test_hub_sees_the_whole_link_inertia_at_low_frequency():
    # rigid body: (J0 + rho L^3/3 + m L^2) theta_m'' + nu theta_m' = nKm V_m
    p = link(n_modes=8)
    ss = physical_platform(p).linear_ss()
    s = 1e-3j
    g = ct.evalfr(ss[0, 0], s)
    inertia = 0.05 + 0.4 / 3 + 0.1
    ref = 2.0 / (s * (inertia * s + 0.2))
    assert abs(g / ref - 1) < 1e-3  # sum of gamma_i^2 over 8 modes: tail ~1e-5


def test_static_strain_reading_under_the_patch():
    # V_p held, hub braked: the link's internal moment is zero, the curvature under the patch is
    # k_p V_p / EI, so the gauge reads -EI w''(0) = -k_p V_p and the hub torque is 0.
    for n in (4, 10):
        plant = physical_platform(link(n_modes=n))
        ss = plant.linear_ss(locked=True)
        keep = np.arange(2, plant.n_states)
        a, b, c, d = ss.A[np.ix_(keep, keep)], ss.B[keep, 1], ss.C[1, keep], ss.D[1, 1]
        reading = float(d - c @ np.linalg.solve(a, b))
        assert reading == pytest.approx(-0.01, rel=1e-9)
        hub = reading - plant.notes["strain_distortion_N_m_per_V"]
        assert hub == pytest.approx(0.0, abs=1e-12)
    # distortion switched off: the gauge reads the hub torque, zero in statics
    plant = physical_platform(link(strain_pea_N_m_per_V=0.0))
    ss = plant.linear_ss(locked=True)
    keep = np.arange(2, plant.n_states)
    dc = ss.D[1, 1] - ss.C[1, keep] @ np.linalg.solve(ss.A[np.ix_(keep, keep)], ss.B[keep, 1])
    assert abs(dc) < 1e-12
    # a patch away from the gauge does not distort it
    assert physical_modes(link(pea_x1_m=0.2, pea_x2_m=0.3)).strain_distortion_N_m_per_V == 0.0


def test_motor_parameters_follow_eq1():
    m = link(coulomb_friction_N_m=0.01, static_friction_N_m=0.02).motor()
    assert m.drive_gain_rad_s2_per_V == pytest.approx(2.0 / 0.05)
    assert m.viscous_per_s == pytest.approx(0.2 / 0.05)
    assert m.breakaway_N_m == 0.02


def test_corrections_scale_the_residues_mode_by_mode():
    base = physical_modes(link(n_modes=5))
    corr = physical_modes(link(n_modes=5, coupling_correction=(2.0, 0.5), pea_correction=(1.5,)))
    np.testing.assert_allclose(corr.coupling_residue / base.coupling_residue, [2.0, 0.5, 1, 1, 1])
    np.testing.assert_allclose(corr.piezo_residue / base.piezo_residue, [1.5, 1, 1, 1, 1])


def test_damping_rules():
    w = np.array([2.0, 10.0, 30.0, 60.0, 100.0])
    a, b = 0.3, 0.002
    given = tuple(a / (2 * w[:3]) + b * w[:3] / 2)
    np.testing.assert_allclose(modal_damping(given, "rayleigh", w), a / (2 * w) + b * w / 2, rtol=1e-10)
    np.testing.assert_allclose(modal_damping((0.01, 0.003), "hold", w), [0.01, 0.003, 0.003, 0.003, 0.003])
    assert physical_platform(link(n_modes=3, zeta=(0.01, 0.02, 0.03, 0.04))).link.zeta.tolist() == [0.01, 0.02, 0.03]


def test_payload_helper():
    p = link().with_tip_mass_ratio(1.0)
    assert p.tip_mass_kg == pytest.approx(0.4)
    assert p.tip_mass_ratio == pytest.approx(1.0)


@pytest.mark.parametrize(
    ("kwargs", "field"),
    [
        ({"length_m": -1.0}, "length_m"),
        ({"EI_N_m2": 0.0}, "EI_N_m2"),
        ({"rho_kg_per_m": float("nan")}, "rho_kg_per_m"),
        ({"pea_x2_m": 1.5}, "pea_x2_m"),
        ({"pea_x1_m": 0.2, "pea_x2_m": 0.1}, "pea_x1_m"),
        ({"pea_x1_m": -0.1}, "pea_x1_m"),
        ({"pea_moment_N_m_per_V": float("inf")}, "pea_moment_N_m_per_V"),
        ({"tip_mass_kg": -1.0}, "tip_mass_kg"),
        ({"nKm_N_m_per_V": 0.0}, "nKm_N_m_per_V"),
        ({"nu_N_m_s_per_rad": float("nan")}, "nu_N_m_s_per_rad"),
        ({"n_modes": 0}, "n_modes"),
        ({"n_modes": 2.5}, "n_modes"),
        ({"zeta": (0.01, -0.1)}, "zeta"),
        ({"zeta": ()}, "zeta"),
        ({"damping_rule": "magic"}, "damping_rule"),
        ({"coupling_correction": (1.0, 0.0)}, "coupling_correction"),
        ({"static_friction_N_m": 0.001, "coulomb_friction_N_m": 0.01}, "static_friction_N_m"),
        ({"strain_pea_N_m_per_V": float("nan")}, "strain_pea_N_m_per_V"),
    ],
)
def test_bad_parameters_name_the_field(kwargs, field):
    with pytest.raises(ValueError, match=f"PhysicalParameters.{field}"):
        link(**kwargs)


def test_patch_outside_message_names_the_fix():
    with pytest.raises(ValueError, match=r"outside the link \(length_m = 1.0 m\)"):
        link(pea_x2_m=1.2)


def test_toml_round_trip_and_errors():
    p = link(coupling_correction=(1.2, 0.9), static_friction_N_m=0.05, coulomb_friction_N_m=0.01)
    import tomllib

    text = parameters_to_toml(p, header=["test"])
    assert parameters_from_mapping(tomllib.loads(text)) == p
    data = tomllib.loads(text)
    data["link"]["lenght_m"] = 1.0
    with pytest.raises(ValueError, match="link.lenght_m"):
        parameters_from_mapping(data)
    data = tomllib.loads(text)
    del data["pea"]["x2_m"]
    with pytest.raises(ValueError, match="pea.x2_m"):
        parameters_from_mapping(data)
    data = tomllib.loads(text)
    data["link"]["EI_N_m2"] = -3.0
    with pytest.raises(ValueError, match="EI_N_m2"):
        parameters_from_mapping(data)


def test_example_file_loads_and_builds(tmp_path):
    p = load_physical_parameters(EXAMPLE)
    assert p.n_modes == 6 and math.isclose(p.tip_mass_ratio, 0.04 / (0.216 * 1.2))
    plant = physical_platform(p)
    assert plant.link.n_modes == 6
    with pytest.raises(ValueError, match="does not exist"):
        load_physical_parameters(tmp_path / "missing.toml")
    bad = tmp_path / "bad.toml"
    bad.write_text("[link\n")
    with pytest.raises(ValueError, match="not valid TOML"):
        load_physical_parameters(bad)
