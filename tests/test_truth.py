"""Tests of the truth rig: sensors (flexlink.model.sensors) and configuration (flexlink.model.truth)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from flexlink.control.controller import TwoStageController
from flexlink.control.paper import paper_controller_parameters
from flexlink.model.calibrate import paper_physical_parameters
from flexlink.model.physical import physical_platform
from flexlink.model.sensors import SensorParameters, TruthSensors
from flexlink.model.truth import UNLIMITED_V, TruthRig, truth_rig
from flexlink.sim.simulator import simulate


def test_encoder_quantisation():
    s = TruthSensors(SensorParameters(encoder_counts_per_rev=1000, strain_noise_N_m=0.0, vibrometer_noise_m_s=0.0))
    step = 2 * math.pi / 1000
    for k, th in enumerate(np.linspace(-1.0, 1.0, 501)):
        m = s.measure(k, th, 0.0, 0.0, 0.0, 0.0)
        assert abs(m.theta_m - th) <= step / 2 + 1e-15
        assert abs(m.theta_m / step - round(m.theta_m / step)) < 1e-9


def test_strain_noise_and_offset_statistics():
    s = TruthSensors(SensorParameters(strain_noise_N_m=0.01, strain_offset_N_m=0.05, seed=3))
    g = np.array([s.measure(k, 0.0, 1.0, 0.0, 0.0, 0.0).gamma_coup for k in range(20000)])
    assert np.mean(g) == pytest.approx(1.05, abs=5 * 0.01 / math.sqrt(20000))
    assert np.std(g) == pytest.approx(0.01, rel=0.03)


def test_vibrometer_field_of_view_range_and_noise():
    p = SensorParameters(vibrometer_noise_m_s=0.0, vibrometer_range_m_s=0.2, vibrometer_window_rad=0.01)
    s = TruthSensors(p)
    inside = s.measure(0, 0.5, 0.0, 0.505, 0.1, 0.5)
    outside = s.measure(1, 0.5, 0.0, 0.52, 0.1, 0.5)
    clipped = s.measure(2, 0.5, 0.0, 0.5, 0.7, 0.5)
    assert inside.v_tip_valid and inside.v_tip == 0.1
    assert not outside.v_tip_valid and outside.v_tip == 0.0
    assert clipped.v_tip == 0.2
    noisy = TruthSensors(SensorParameters(vibrometer_noise_m_s=1e-3, seed=1))
    v = np.array([noisy.measure(k, 0.0, 0.0, 0.0, 0.0, 0.0).v_tip for k in range(5000)])
    assert np.std(v) == pytest.approx(1e-3, rel=0.05)


def test_noise_repeats_from_k0_and_depends_on_seed():
    def run(seed):
        s = TruthSensors(SensorParameters(seed=seed))
        return [s.measure(k, 0.0, 0.0, 0.0, 0.0, 0.0).gamma_coup for k in range(5000)]

    s = TruthSensors(SensorParameters(seed=7))
    first = [s.measure(k, 0.0, 0.0, 0.0, 0.0, 0.0).gamma_coup for k in range(5000)]
    again = [s.measure(k, 0.0, 0.0, 0.0, 0.0, 0.0).gamma_coup for k in range(5000)]
    assert first == again == run(7)
    assert first != run(8)


def test_ideal_sensors_are_exact():
    s = TruthSensors(SensorParameters.ideal())
    m = s.measure(0, 0.123456789, -0.3, 0.1234, 0.02, 0.1234)
    assert (m.theta_m, m.gamma_coup, m.v_tip, m.v_tip_valid) == (0.123456789, -0.3, 0.02, True)


@pytest.mark.parametrize(
    ("kwargs", "field"),
    [
        ({"encoder_counts_per_rev": 0}, "encoder_counts_per_rev"),
        ({"encoder_counts_per_rev": 10.5}, "encoder_counts_per_rev"),
        ({"strain_noise_N_m": -1.0}, "strain_noise_N_m"),
        ({"strain_offset_N_m": float("nan")}, "strain_offset_N_m"),
        ({"vibrometer_range_m_s": float("inf")}, "vibrometer_range_m_s"),
        ({"seed": -1}, "seed"),
    ],
)
def test_bad_sensor_parameters(kwargs, field):
    with pytest.raises(ValueError, match=f"SensorParameters.{field}"):
        SensorParameters(**kwargs)


def test_truth_rig_defaults_and_switches():
    rig = truth_rig()
    assert rig.plant.link.n_modes == 10 and rig.command_delay_samples == 1
    base = paper_physical_parameters()
    assert rig.plant.motor.V_m_max == base.V_m_max and rig.plant.motor.coulomb_friction_N_m == base.coulomb_friction_N_m
    heavy = truth_rig(TruthRig(tip_mass_ratio=1.0))
    assert heavy.plant.notes["tip_mass_ratio"] == pytest.approx(1.0)
    assert heavy.plant.link.omega_rad_s[0] < rig.plant.link.omega_rad_s[0]
    off = truth_rig(TruthRig.ideal(n_modes=12))
    assert off.plant.link.n_modes == 12 and off.command_delay_samples == 0
    assert off.plant.motor.V_m_max == UNLIMITED_V and off.plant.V_p_max == UNLIMITED_V
    assert off.plant.motor.coulomb_friction_N_m == 0.0
    assert off.plant.notes["strain_distortion_N_m_per_V"] == 0.0
    assert rig.plant.notes["strain_distortion_N_m_per_V"] == pytest.approx(-base.pea_moment_N_m_per_V)
    assert truth_rig(n_modes=5).plant.link.n_modes == 5
    with pytest.raises(ValueError, match="no field"):
        truth_rig(modes=5)


@pytest.mark.parametrize(
    ("kwargs", "field"),
    [
        ({"n_modes": 0}, "n_modes"),
        ({"tip_mass_ratio": -0.5}, "tip_mass_ratio"),
        ({"command_delay_samples": -1}, "command_delay_samples"),
        ({"saturation": "yes"}, "saturation"),
    ],
)
def test_bad_truth_rig(kwargs, field):
    with pytest.raises(ValueError, match=f"TruthRig.{field}"):
        TruthRig(**kwargs)


def test_ideal_four_mode_truth_rig_is_the_physical_platform():
    params = paper_controller_parameters()
    rig = truth_rig(TruthRig.ideal(n_modes=4, friction=True, saturation=True, strain_distortion=True))
    a = rig.simulate(TwoStageController(params), 0.5, 1.0)
    b = simulate(physical_platform(paper_physical_parameters()), TwoStageController(params), 0.5, 1.0)
    np.testing.assert_allclose(a.theta_t, b.theta_t, atol=1e-12)


def test_command_delay_shifts_the_first_command():
    params = paper_controller_parameters()
    rig = truth_rig(TruthRig.ideal(n_modes=4, command_delay_samples=1))
    r = rig.simulate(TwoStageController(params), 0.5, 0.01)
    r0 = truth_rig(TruthRig.ideal(n_modes=4)).simulate(TwoStageController(params), 0.5, 0.01)
    # the command of sample 0 reaches the rig one sample later: the motor starts one sample late
    assert r0.theta_m[1] > 0 and r.theta_m[1] == 0.0 and r.theta_m[2] > 0
    np.testing.assert_allclose(r.theta_m[2], r0.theta_m[1], rtol=1e-12)


def test_realistic_rig_completes_a_move():
    params = paper_controller_parameters()
    r = truth_rig(TruthRig(n_modes=4)).simulate(TwoStageController(params), 0.5, 6.0)
    assert 3.0 < r.switch_time_s < 5.5
    assert abs(r.theta_t[-1] - 0.5) < 2e-3


def test_number_of_modes_has_one_source():
    from flexlink.model.calibrate import paper_physical_parameters as ppp

    six = ppp().replace(n_modes=6)
    assert truth_rig(TruthRig(physical=six)).plant.link.n_modes == 6  # the link's own number
    assert truth_rig(TruthRig()).plant.link.n_modes == 10  # the paper's link: the documented default
    assert truth_rig(TruthRig(physical=six, n_modes=6)).plant.link.n_modes == 6
    with pytest.raises(ValueError, match="TruthRig.n_modes = 8 conflicts with physical.n_modes = 6"):
        TruthRig(physical=six, n_modes=8)
    # an explicit keyword to truth_rig changes the link's number of modes (used by mode sweeps)
    assert truth_rig(TruthRig(physical=six), n_modes=3).plant.link.n_modes == 3
