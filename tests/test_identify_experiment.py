"""Identification experiments on the Rig protocol: commands, delay, guard, log contents."""

import numpy as np
import pytest

from flexlink.identify.experiment import DelayedRig, ExcitationController, ExperimentSpec, run_experiment
from flexlink.identify.logs import check_log, read_experiment_log
from flexlink.model.platform import paper_platform
from flexlink.runtime.log import read_log
from flexlink.runtime.sim_rig import SimRig
from flexlink.runtime.timing import VirtualClock


class _Recorder:
    sample_time_s = 1e-3

    def __init__(self):
        self.writes = []

    def write(self, V_m, V_p, brake):
        self.writes.append((V_m, V_p, brake))


def test_delayed_rig_applies_each_command_the_given_samples_late():
    rec = _Recorder()
    rig = DelayedRig(rec, 2)
    for k in range(5):
        rig.write(float(k), 0.0, False)
    assert [w[0] for w in rec.writes] == [0.0, 0.0, 0.0, 1.0, 2.0]
    assert rec.writes[0][2] is True  # the safe command until the first one arrives


def test_spec_refuses_an_amplitude_above_the_drive_limit():
    with pytest.raises(ValueError, match="exceeds the piezo drive limit"):
        ExperimentSpec.defaults("piezo", amplitude_V=150.0)
    with pytest.raises(ValueError, match="at least two multisine periods"):
        ExperimentSpec.defaults("motor", duration_s=10.0)


def test_motor_log_holds_the_decoupled_command_and_piezo_log_the_braked_motor(tmp_path):
    plant = paper_platform()
    spec = ExperimentSpec.defaults("motor", duration_s=4.0, period_s=2.0, decoupling_V_per_N_m=0.3)
    out = run_experiment(SimRig(plant), spec, str(tmp_path / "m.arrow"), VirtualClock())
    assert out.fault == "none" and out.rows == 4000
    raw = read_log(tmp_path / "m.arrow")
    data = check_log(read_experiment_log(tmp_path / "m.arrow"), "motor")
    ctrl = ExcitationController(spec, 1e-3)
    u = np.array([ctrl.excitation(k) for k in range(4000)])
    theta = raw["theta_m_rad"].to_numpy()
    expected_vc = 2.0 * (theta[0] - theta) + u
    assert np.allclose(data.V_m, expected_vc, atol=1e-12)
    assert np.allclose(raw["V_m"].to_numpy(), expected_vc + 0.3 * raw["gamma_coup_N_m"].to_numpy(), atol=1e-12)

    spec_p = ExperimentSpec.defaults("piezo", duration_s=4.0, period_s=2.0)
    run_experiment(SimRig(plant), spec_p, str(tmp_path / "p.arrow"), VirtualClock())
    p = read_log(tmp_path / "p.arrow")
    assert p["brake"].all() and (p["V_m"] == 0).all()
    assert np.isclose(np.max(np.abs(p["V_p"])), 10.0, rtol=0.02)


def test_leaving_the_angle_envelope_latches_the_safe_state(tmp_path):
    spec = ExperimentSpec.defaults("motor", duration_s=4.0, period_s=2.0, angle_range_rad=1e-3, amplitude_V=3.0)
    out = run_experiment(SimRig(paper_platform()), spec, str(tmp_path / "m.arrow"), VirtualClock())
    assert out.fault == "out_of_envelope"
    log = read_log(tmp_path / "m.arrow")
    first = int(np.argmax(log["fault"].to_numpy() != 0))
    after = log.iloc[first:]
    assert (after["V_m"] == 0).all() and after["brake"].all() and (after["V_p"] == 0).all()
    with pytest.raises(ValueError, match="safety fault"):
        read_experiment_log(tmp_path / "m.arrow")
