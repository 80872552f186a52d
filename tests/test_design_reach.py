"""A stiff link (fourth mode at 710.6 rad/s, optionally a fifth at 1100) designed at Ts = 1 ms by every method.

The loops are rebuilt from ``design.json`` alone (identified model and the discrete
blocks it lists) with python-control: ZOH plant, discrete controller transfer
functions, ``interconnect``; both stages must be stable and the filter centres
within 1 % of the design, measured with ``scipy.signal.freqz``.
"""

from __future__ import annotations

import functools
import json
import math

import control as ct
import numpy as np
import pytest
from scipy import signal

from flexlink.design.design import design_controller
from flexlink.design.report import report_dict
from flexlink.design.spec import DesignSpec
from flexlink.model.beam import BeamParameters, beam_modes, fit_tip_mass_ratio
from flexlink.model.identified import IdentifiedLink, IdentifiedMode

STIFF = (17.6, 125.7, 357.8, 710.6)
TS = 1e-3
METHODS = ("tustin", "zoh", "matched")


def stiff_link(freqs: tuple[float, ...] = STIFF, zeta: float = 0.003) -> IdentifiedLink:
    """Beam-theory gains (PEA on the first tenth, tip mass fitted to the ratios) at the given frequencies."""
    w = np.asarray(freqs, dtype=float)
    mu = fit_tip_mass_ratio(w[1:4] / w[0])
    unit = beam_modes(BeamParameters(0.336, 1.0, 1.0, mu * 0.336), w.size)
    modes = beam_modes(BeamParameters(0.336, (w[0] / unit.omega_rad_s[0]) ** 2, 1.0, mu * 0.336), w.size)
    pea = modes.pea_gains(0.0, 0.1, 0.00418)
    out = []
    for wi, g, phi, b in zip(w, modes.gamma, modes.phi_tip, pea, strict=True):
        den = (1.0, 2.0 * zeta * wi, wi * wi)
        out.append(IdentifiedMode(coupling_gain=wi * wi * g * g, coupling_den=den, piezo_gain=phi * b, piezo_den=den))
    return IdentifiedLink(motor_gain=39.26, motor_pole=4.24, modes=tuple(out))


@functools.cache
def design_json(freqs: tuple[float, ...], method: str) -> dict:
    # the discretisation's reach on its own (the spillover constraint is tested in test_spillover.py)
    spec = DesignSpec(sample_time_s=TS, method=method, spillover="off")
    rep = design_controller(stiff_link(freqs), spec=spec, with_switching=False)
    return json.loads(json.dumps(report_dict(rep)))


def sos_tf(block: dict, ts: float) -> ct.TransferFunction:
    return ct.tf([block["b0"], block["b1"], block["b2"]], [1.0, block["a1"], block["a2"]], ts)


def rebuilt_spectra(data: dict) -> tuple[np.ndarray, np.ndarray]:
    """Closed-loop eigenvalues (z) of both sampled stages, from the JSON only."""
    ts, model, blocks = data["sample_time_s"], data["identified_model"], data["discrete_blocks"]
    k, p = model["motor_gain"], model["motor_pole"]
    motor = ct.ss(ct.tf([k], [1.0, p, 0.0]), inputs="V_c", outputs="theta_m", name="motor")
    coupling = sum(ct.tf([m["coupling_gain"], 0.0, 0.0], m["coupling_den"]) for m in model["modes"])
    link = ct.ss(coupling, inputs="theta_m", outputs="gamma", name="link")
    rig1 = ct.interconnect([motor, link], inputs="V_c", outputs=["theta_m", "gamma"])
    rig1 = ct.c2d(rig1, ts, "zoh")
    rig1 = ct.ss(rig1.A, rig1.B, rig1.C, rig1.D, ts, inputs="V_c", outputs=["theta_m", "gamma"], name="rig")
    c = ct.ss(sos_tf(blocks["outer"], ts), inputs="gamma", outputs="corr", name="C")
    c1 = ct.ss(sos_tf(blocks["c1"], ts), inputs="e", outputs="u1", name="C1")
    c2 = ct.ss(sos_tf(blocks["c2"], ts), inputs="theta_m", outputs="u2", name="C2")
    err = ct.summing_junction(inputs=["r", "-corr", "-theta_m"], output="e", dt=ts, name="err")
    vc = ct.summing_junction(inputs=["u1", "-u2"], output="V_c", dt=ts, name="vc")
    stage1 = ct.interconnect([rig1, c, c1, c2, err, vc], inputs="r", outputs="theta_m", dt=ts)
    z1 = np.linalg.eigvals(stage1.A)
    # the integration constant of C (Gamma's s^2 zeros cancel its pole at z = 1) is not a loop mode
    z1 = np.delete(z1, np.argmin(np.abs(z1 - 1.0)))
    piezo = sum(ct.tf([m["piezo_gain"], 0.0], m["piezo_den"]) for m in model["modes"])
    rig2 = ct.c2d(ct.ss(piezo), ts, "zoh")
    bank = None
    for f in blocks["filters"]:
        bank = ct.ss(sos_tf(f, ts)) if bank is None else ct.parallel(bank, ct.ss(sos_tf(f, ts)))
    stage2 = ct.feedback(rig2, data["piezo"]["kp"] * bank, sign=-1)
    return z1, np.linalg.eigvals(stage2.A)


CASES = [(STIFF, m) for m in METHODS] + [((*STIFF, 1100.0), m) for m in METHODS]


@pytest.mark.parametrize("freqs,method", CASES)
def test_stiff_link_designed_and_stable_when_rebuilt_from_design_json(freqs, method):
    data = design_json(freqs, method)
    assert data["method"] == method and data["sample_time_s"] == TS
    z1, z2 = rebuilt_spectra(data)
    assert np.max(np.abs(z1)) < 1.0 and np.max(np.abs(z2)) < 1.0
    # the design's own sampled-loop check agrees with the rebuild
    assert data["sampled_loops"]["stage 2"]["spectral_radius"] == pytest.approx(np.max(np.abs(z2)), abs=1e-9)


@pytest.mark.parametrize("freqs,method", CASES)
def test_discrete_filter_centres_within_1_percent(freqs, method):
    data = design_json(freqs, method)
    grid = np.linspace(1.0, math.pi / TS * (1 - 1e-9), 200_001)
    for f, cont in zip(data["discrete_blocks"]["filters"], data["piezo"]["filters"], strict=True):
        _, h = signal.freqz([f["b0"], f["b1"], f["b2"]], [1.0, f["a1"], f["a2"]], worN=grid * TS)
        mag = np.abs(h)
        centre = grid[np.argmax(mag)]
        band = grid[mag >= mag.max() / math.sqrt(2.0)]
        assert centre == pytest.approx(math.sqrt(cont["den"][2]), rel=1e-2)
        assert band[-1] - band[0] == pytest.approx(cont["den"][1], rel=1e-2)


def test_stage2_damps_the_710_rad_s_mode_at_1_ms():
    data = design_json(STIFF, "tustin")
    md = {m["mode"]: m for m in data["mode_damping"]}
    assert md[4]["stage2"] > 10 * md[4]["open_loop"]
