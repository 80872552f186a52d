"""The truth rig's sensors in the compiled kernel: the same readings as ``TruthSensors``, to the bit."""

from dataclasses import replace

import numpy as np
import pytest

from flexlink import TwoStageController, paper_controller_parameters, simulate
from flexlink.model.sensors import SensorParameters, TruthSensors, noise_sequence
from flexlink.model.truth import TruthRig, truth_rig
from flexlink.sim.batch import simulate_batch
from flexlink.sim.simulator import IdealSensors

SETPOINTS = [(0.0, 0.5), (5.0, 0.1)]


@pytest.fixture(scope="module")
def rig():
    return truth_rig(TruthRig())


def test_noise_sequence_is_what_truth_sensors_draw():
    params = SensorParameters(strain_noise_N_m=1.0, vibrometer_noise_m_s=1.0, vibrometer_range_m_s=0.0, seed=3)
    sensors = TruthSensors(params)
    n = 9000  # more than one block of draws
    drawn = np.array([[m.gamma_coup, m.v_tip] for m in (sensors.measure(k, 0.0, 0.0, 0.0, 0.0, 0.0) for k in range(n))])
    np.testing.assert_array_equal(noise_sequence(params, n), drawn)


@pytest.mark.parametrize(
    "changes",
    [
        {},  # the truth rig's defaults
        {"encoder_counts_per_rev": 2**16, "strain_offset_N_m": 2e-3, "vibrometer_range_m_s": 0.05, "seed": 5},
        {"vibrometer_window_rad": 0.0, "encoder_counts_per_rev": None},
    ],
)
def test_compiled_truth_sensors_match_the_reference_bit_for_bit(rig, changes):
    sensors = TruthSensors(replace(rig.sensors.params, **changes))
    params = paper_controller_parameters()
    runs = [
        simulate(
            rig.plant,
            TwoStageController(params),
            SETPOINTS,
            8.0,
            sensors=sensors,
            command_delay_samples=rig.command_delay_samples,
            engine=engine,
        )
        for engine in ("compiled", "reference")
    ]
    for name in ("theta_m", "theta_t", "gamma_coup", "v_tip", "v_tip_valid", "V_m", "V_p", "brake", "stage"):
        assert np.array_equal(getattr(runs[0], name), getattr(runs[1], name)), name


def test_batch_runs_each_case_with_its_own_sensors(rig):
    params = paper_controller_parameters()
    exact_angle = TruthSensors(replace(rig.sensors.params, encoder_counts_per_rev=None))
    batch = simulate_batch(
        rig.plant,
        params,
        0.5,
        4.0,
        sensors=[None, exact_angle],
        command_delay_samples=rig.command_delay_samples,
        return_series=True,
    )
    ideal = simulate(rig.plant, TwoStageController(params), 0.5, 4.0, command_delay_samples=rig.command_delay_samples)
    noisy = simulate(
        rig.plant,
        TwoStageController(params),
        0.5,
        4.0,
        sensors=exact_angle,
        command_delay_samples=rig.command_delay_samples,
    )
    # the batch's propagators come from the kernel, equal to rounding (no quantisation to amplify it)
    np.testing.assert_allclose(batch.series[0].theta_t, ideal.theta_t, atol=1e-10)
    np.testing.assert_allclose(batch.series[1].theta_t, noisy.theta_t, atol=1e-10)
    np.testing.assert_allclose(batch.series[1].V_m, noisy.V_m, atol=1e-9)
    assert np.max(np.abs(noisy.V_m - ideal.V_m)) > 1e-5  # the noise reaches the motor command


def test_batch_refuses_sensor_models_it_cannot_run(rig):
    params = paper_controller_parameters()
    with pytest.raises(ValueError, match=r"sensors\[0\].*IdealSensors"):
        simulate_batch(rig.plant, params, 0.5, 1.0, sensors=IdealSensors(window_rad=0.5))
    with pytest.raises(ValueError, match=r"sensors must hold one entry or one per case \(3\), got 2"):
        simulate_batch(rig.plant, params, [0.5, 0.2, 0.1], 1.0, sensors=[None] * 2)
