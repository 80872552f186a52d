"""The studio's computations against independent ones (python-control, scipy, constructed signals)."""

from __future__ import annotations

import math
from dataclasses import replace
from types import SimpleNamespace

import control as ct
import numpy as np
import pytest
from scipy import signal

import flexlink as fl
from flexlink.config.controller_file import load_controller_parameters
from flexlink.control.paper import paper_controller_parameters
from flexlink.design.piezo import bandpass
from flexlink.model.calibrate import paper_physical_parameters
from flexlink.sim.result import SimulationResult
from flexlink.studio.files import save_controller
from flexlink.studio.live import LiveDesigner
from flexlink.studio.moves import move_metrics, parse_setpoints
from flexlink.studio.server import _authorised


@pytest.fixture(scope="module")
def designer() -> LiveDesigner:
    return LiveDesigner(
        fl.paper_identified_link(),
        fl.paper_platform(),
        paper_controller_parameters(),
        physical=paper_physical_parameters(),
        name="paper",
    )


def _sorted(p: np.ndarray) -> np.ndarray:
    p = np.asarray(p)
    return p[np.lexsort((np.round(p.imag, 6), np.round(p.real, 6)))]


def test_default_knobs_give_back_the_controller_exactly(designer) -> None:
    assert designer.parameters(designer.default_knobs()) == paper_controller_parameters()


def test_stage2_poles_match_a_python_control_loop(designer) -> None:
    knobs = replace(designer.default_knobs(), kp=120.0, bandwidth_factor=0.8)
    params = designer.parameters(knobs)
    locus = designer.locus(knobs, params)
    ident = fl.paper_identified_link()
    s = ct.tf("s")
    plant = sum((m.piezo_gain * s * ct.tf([1.0], list(m.piezo_den)) for m in ident.modes), ct.tf(0, 1))
    bank = sum((ct.tf(list(num), list(den)) for num, den in params.piezo.filters), ct.tf(0, 1))
    closed = ct.feedback(ct.ss(plant), ct.ss(120.0 * bank), sign=-1)
    expected = np.linalg.eigvals(closed.A)
    assert expected.size == locus.at_kp.size
    np.testing.assert_allclose(_sorted(locus.at_kp), _sorted(expected), rtol=1e-6, atol=1e-6)


def test_stage1_poles_match_the_python_control_interconnection(designer) -> None:
    from flexlink.analysis.loops import hidden_origin_mode_removed, stage1_closed_loop_identified

    knobs = replace(designer.default_knobs(), outer_Kc=0.5, outer_lambda=2.0, servo_dominant_pole_rad_s=12.0)
    params = designer.parameters(knobs)
    poles, first = designer.stage1(params)
    sys = stage1_closed_loop_identified(fl.paper_identified_link(), params.servo, params.outer)
    expected = hidden_origin_mode_removed(np.linalg.eigvals(sys.A))
    np.testing.assert_allclose(_sorted(poles), _sorted(expected), rtol=1e-6, atol=1e-6)
    assert first.sum() == 4  # the first mode and the servo's slow pair (Fig. 3)


@pytest.mark.parametrize("factor", [0.5, 1.0, 1.7])
def test_bandwidth_factor_sets_the_half_power_bandwidth(factor: float) -> None:
    w = 43.0
    num, den = bandpass(w, -1.0, factor)
    freqs = np.linspace(1e-3, 5 * w, 400_001)
    _, resp = signal.freqs(num, den, worN=freqs)
    mag = np.abs(resp)
    assert mag.max() == pytest.approx(1.0, abs=1e-6)  # unit gain at the centre (eq. 19)
    band = freqs[mag >= 1 / math.sqrt(2)]
    assert band[-1] - band[0] == pytest.approx(factor * w / math.sqrt(2), rel=1e-3)
    assert np.sign(resp[np.argmax(mag)].real) == -1.0


def _result(t, theta_t, v_tip, stage, v_m=None) -> SimulationResult:
    n = t.size
    zeros = np.zeros(n)
    return SimulationResult(
        t=t,
        theta_m=theta_t,
        theta_t=theta_t,
        gamma_coup=zeros,
        v_tip=v_tip,
        v_tip_valid=np.ones(n, dtype=bool),
        V_m=zeros if v_m is None else v_m,
        V_p=zeros,
        brake=np.zeros(n, dtype=bool),
        stage=stage,
        reference=zeros,
        sample_time_s=float(t[1] - t[0]),
    )


def test_move_metrics_on_constructed_signals() -> None:
    t = np.arange(0, 10.0, 0.001)
    theta = np.where(t < 2.0, 0.5 * t / 2.0, 0.5)  # ramp to 0.5 rad at 2 s
    theta = np.where(t >= 5.0, 0.2, theta)  # second move: jumps at 5 s, on target at once
    v_tip = np.where((t > 2.0) & (t < 3.25), 1e-3, 0.0)  # vibrates until 3.25 s
    stage = np.where(t < 1.5, 1, 3).astype(np.int8)
    stage[(t >= 1.5) & (t < 1.501)] = 2
    stage[(t >= 5.0) & (t < 6.0)] = 1
    stage[(t >= 6.0) & (t < 6.001)] = 2
    v_m = np.where(t < 1.0, 3.0, 0.0)
    moves = move_metrics(_result(t, theta, v_tip, stage, v_m), [(0.0, 0.5), (5.0, 0.2)])
    assert moves[0].switch_time_s == pytest.approx(1.5, abs=1e-9)
    assert moves[0].settling_time_s == pytest.approx(3.25, abs=1.5e-3)
    assert moves[0].peak_V_m == 3.0
    assert moves[1].switch_time_s == pytest.approx(1.0, abs=1e-9)
    assert moves[1].settling_time_s == pytest.approx(0.0, abs=1e-9)
    # a move that never settles
    drift = move_metrics(_result(t, 0.5 + 1e-4 * t**2, np.zeros_like(t), stage), [(0.0, 0.5)])
    assert math.isnan(drift[0].settling_time_s)


@pytest.mark.parametrize(
    ("text", "message"),
    [
        ("", "empty"),
        ("0:0.5, 0:0.2", "appears twice"),
        ("2:0.5, 1:0.2", "comes after"),
        ("0:abc", "not a number"),
        ("0:1e9", "outside"),
        ("0:0.5, 12:0.1", "raise the duration"),
    ],
)
def test_setpoint_text_is_checked(text: str, message: str) -> None:
    with pytest.raises(ValueError, match=message.replace("[", r"\[").replace(")", r"\)")):
        parse_setpoints(text, 10.0)


def test_setpoint_text_reads_a_bare_angle_and_negative_values() -> None:
    assert parse_setpoints("0.5", 10.0) == [(0.0, 0.5)]
    assert parse_setpoints("0:-0.3, 4:0.2", 10.0) == [(0.0, -0.3), (4.0, 0.2)]


@pytest.mark.parametrize(
    ("field", "value"),
    [("kp", -1.0), ("outer_Kc", 0.0), ("rule", "fast"), ("N", 0), ("truth_modes", 99), ("move_time_s", -0.1)],
)
def test_bad_knobs_name_the_control(designer, field: str, value: object) -> None:
    with pytest.raises(ValueError, match=field):
        replace(designer.default_knobs(), **{field: value})


def test_band_brackets_the_reference_simulation(designer) -> None:
    knobs = replace(designer.default_knobs(), kp=140.0, duration_s=6.0)
    band = designer.band(knobs, scales=(0.5, 1.0, 2.0))
    params = designer.parameters(knobs)
    # the pure-Python reference path, independent of the compiled batch
    ref = fl.simulate(fl.paper_platform(), fl.TwoStageController(params), [(0.0, 0.5)], 6.0)
    assert band.t.size == ref.t.size
    assert np.all(band.lower <= ref.theta_t + 1e-9)
    assert np.all(ref.theta_t <= band.upper + 1e-9)
    assert np.max(band.upper - band.lower) > 1e-3  # the payloads do differ
    assert band.truth is not None and band.truth.truth_modes == 12


def test_evaluate_matches_the_reference_simulation(designer) -> None:
    knobs = replace(designer.default_knobs(), outer_Kc=0.6, setpoints="0:0.5, 5:0.2")
    live = designer.evaluate(knobs)
    params = designer.parameters(knobs)
    ref = fl.simulate(fl.paper_platform(), fl.TwoStageController(params), [(0.0, 0.5), (5.0, 0.2)], 10.0)
    np.testing.assert_array_equal(live.response.theta_t, ref.theta_t)
    assert len(live.moves) == 2


def test_saved_controller_loads_back_exactly(designer, tmp_path) -> None:
    knobs = replace(designer.default_knobs(), kp=99.5, rule="paper", servo_dominant_pole_rad_s=11.0, move_time_s=0.4)
    assert designer.parameters(knobs).reference.move_time_s == 0.4
    path = save_controller(designer, knobs, tmp_path / "sub" / "c.toml")
    assert load_controller_parameters(path) == designer.parameters(knobs)


def test_a_remote_page_needs_the_token() -> None:
    def doc(args):
        return SimpleNamespace(session_context=SimpleNamespace(request=SimpleNamespace(arguments=args)))

    assert _authorised(doc({}), None)
    assert not _authorised(doc({}), "abc")
    assert not _authorised(doc({"token": [b"abd"]}), "abc")
    assert _authorised(doc({"token": [b"abc"]}), "abc")
