"""The host-loop safety supervisor: a late sample repeats the last command (no doublet), an
encoder glitch is caught by the rate/acceleration check, and no random measurement sequence
makes the controller plus safety layer raise or put a non-finite or out-of-limit command out."""

import math

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from flexlink.config.model_file import plant_from_model, resolve_model
from flexlink.control.controller import TwoStageController
from flexlink.control.paper import paper_controller_parameters
from flexlink.control.safety import RigReading, SafetySupervisor
from flexlink.control.safety_host import HostSafetySupervisor
from flexlink.control.supervisor import Stage
from flexlink.runtime.plant import RigPlant

TS = 1e-3
PARAMS = paper_controller_parameters()
PLANT = plant_from_model(*resolve_model("paper"))


def closed_loop(supervisor, n, fault=None):
    """Paper plant + ``supervisor`` for ``n`` samples of a 0.5 rad move; ``fault(k, reading)`` edits readings."""
    rp = RigPlant(PLANT, TS)
    rp.aim_rad = 0.5
    supervisor.set_reference(0.5)
    V_m, stages, last = [], [], None
    for k in range(n):
        m = rp.measure()
        r = RigReading.at(k * TS, m.theta_m, m.gamma_coup, m.v_tip, bool(m.v_tip_valid))
        if fault is not None:
            r = fault(k, r, last)
        last = r
        out = supervisor.step(r, k * TS)
        c = out.command
        rp.advance(c.V_m, c.V_p, c.brake)
        V_m.append(c.V_m)
        stages.append(c.stage)
    return np.array(V_m), stages


K_FAULT = 400  # mid stage 1


def late_packet(k, r, last):
    return last._replace(packet_lost=True) if k == K_FAULT else r


def encoder_glitch(k, r, last):
    return r._replace(theta_m=r.theta_m + 0.05) if k == K_FAULT else r


def test_a_late_sample_repeats_the_last_command_instead_of_a_doublet():
    base, _ = closed_loop(HostSafetySupervisor(TwoStageController(PARAMS)), K_FAULT + 30)
    host, _ = closed_loop(HostSafetySupervisor(TwoStageController(PARAMS)), K_FAULT + 30, late_packet)
    ref, _ = closed_loop(SafetySupervisor(TwoStageController(PARAMS)), K_FAULT + 30, late_packet)
    assert host[K_FAULT] == host[K_FAULT - 1]  # held: the previous command again
    kick_ref = np.max(np.abs(ref[K_FAULT:] - base[K_FAULT:]))
    kick_host = np.max(np.abs(host[K_FAULT:] - base[K_FAULT:]))
    assert kick_ref > 2.0  # stepping C2 on the held encoder value: a volts-large doublet
    assert kick_host < 0.2 * kick_ref


def test_a_one_sample_encoder_glitch_is_held_over():
    base, _ = closed_loop(HostSafetySupervisor(TwoStageController(PARAMS)), K_FAULT + 30)
    sup = HostSafetySupervisor(TwoStageController(PARAMS))
    host, _ = closed_loop(sup, K_FAULT + 30, encoder_glitch)
    ref, _ = closed_loop(SafetySupervisor(TwoStageController(PARAMS)), K_FAULT + 30, encoder_glitch)
    assert sup.implausible == 1
    assert host[K_FAULT] == host[K_FAULT - 1]
    assert np.max(np.abs(ref[K_FAULT:] - base[K_FAULT:])) >= 9.0  # 0.05 rad through C2: the drive clips
    assert np.max(np.abs(host[K_FAULT:] - base[K_FAULT:])) < 0.5


def test_a_fault_free_move_sees_no_implausible_encoder_reading():
    sup = HostSafetySupervisor(TwoStageController(PARAMS))
    _, stages = closed_loop(sup, 6000)
    assert sup.implausible == 0 and sup.held_samples == 0
    assert {Stage.STAGE1, Stage.BRAKE, Stage.STAGE2, Stage.DONE} <= set(stages)


# ---- property test: random measurement sequences through controller + safety layer ----

LIMIT_M, LIMIT_P = PARAMS.V_m_max, PARAMS.V_p_max
SPECIALS = np.array([math.nan, math.inf, -math.inf, 1e300, -1e300, 0.0, 1e-300, 5e-324])


def _base_states():
    """Supervisor snapshots along a move (every stage), to start the random sequences from."""
    sup = HostSafetySupervisor(TwoStageController(PARAMS))
    rp = RigPlant(PLANT, TS)
    rp.aim_rad = 0.5
    sup.set_reference(0.5)
    snaps = []
    for k in range(4200):
        m = rp.measure()
        out = sup.step(RigReading.at(k * TS, m.theta_m, m.gamma_coup, m.v_tip, bool(m.v_tip_valid)), k * TS)
        rp.advance(out.command.V_m, out.command.V_p, out.command.brake)
        if k % 100 == 0 or out.command.stage in (Stage.BRAKE,):
            snaps.append((k * TS, sup.snapshot(), sup._prev))
    return sup, snaps


def _check(out):
    c = out.command
    assert math.isfinite(c.V_m) and math.isfinite(c.V_p)
    assert abs(c.V_m) <= LIMIT_M and abs(c.V_p) <= LIMIT_P


def test_1e5_random_measurement_sequences_give_finite_limited_commands():
    sup, snaps = _base_states()
    rng = np.random.default_rng(12)
    n_seq = 100_000
    starts = rng.integers(len(snaps), size=n_seq)
    lengths = rng.integers(1, 3, size=n_seq)
    values = rng.normal(0.0, rng.choice([1e-3, 1.0, 1e3], size=(n_seq, 2, 3)))
    special = rng.random((n_seq, 2, 3)) < 0.1
    values[special] = rng.choice(SPECIALS, size=int(special.sum()))
    dt = rng.choice([0.0, 1e-3, -1e-3, 0.01, 1e9, math.nan], size=(n_seq, 2), p=[0.1, 0.6, 0.05, 0.1, 0.1, 0.05])
    flags = rng.random((n_seq, 2, 7)) < np.array([0.9, 0.9, 0.5, 0.02, 0.02, 0.1, 0.05])
    for i in range(n_seq):
        t0, snap, prev = snaps[starts[i]]
        sup.restore(snap)
        sup._prev = prev
        for j in range(lengths[i]):
            t = t0 + (j + 1) * TS
            th, ga, vt = values[i, j]
            f = flags[i, j]
            r = RigReading(th, t - dt[i, j], ga, t - dt[i, j], vt, t, bool(f[2]), bool(f[0]), bool(f[1]),
                           bool(f[3]), bool(f[4]), bool(f[5]), bool(f[6]))  # fmt: skip
            _check(sup.step(r, t))


@settings(max_examples=40, deadline=None)
@given(
    st.lists(
        st.tuples(st.floats(), st.floats(), st.floats(), st.booleans(), st.floats(-1.0, 1.0)),
        min_size=1,
        max_size=10,
    ),
    st.floats(-2.0, 2.0),
)
def test_any_reading_sequence_from_rest_gives_finite_limited_commands(readings, reference):
    sup = HostSafetySupervisor(TwoStageController(PARAMS))
    sup.set_reference(reference)
    for k, (th, ga, vt, valid, lag) in enumerate(readings):
        t = k * TS
        _check(sup.step(RigReading(th, t - lag * 0.01, ga, t, vt, t, valid), t))
