"""Model files: gains scaled with their denominators, plausibility warnings, fingerprints,
and controllers that know (and check) the model they were designed for."""

from __future__ import annotations

import math
import subprocess
import sys
import warnings

import control as ct
import numpy as np
import pytest

from flexlink.cli import main
from flexlink.config.controller_file import load_controller_model, save_controller_parameters
from flexlink.config.fingerprint import model_fingerprint, model_tag
from flexlink.config.model_file import builtin_model_path, load_model, resolve_model
from flexlink.control.paper import paper_controller_parameters
from flexlink.design.margins import frequency_grid, frequency_response
from flexlink.model.identified import IdentifiedMode
from flexlink.validation import FlexlinkWarning

PAPER = builtin_model_path("paper").read_text()

ONE_MODE = """name = "{name}"
[motor]
gain = 39.26
pole = 4.24
[[mode]]
coupling_gain = {k}
coupling_den = {cden}
piezo_gain = {n}
piezo_den = {pden}
"""


def _one_mode(tmp_path, name="one", k=3.0, cden="[2, 0.36, 162]", n=-0.04, pden="[2, 0.36, 162]"):
    path = tmp_path / f"{name}.toml"
    path.write_text(ONE_MODE.format(name=name, k=k, cden=cden, n=n, pden=pden))
    return path


def test_scaled_denominators_keep_the_transfer_function(tmp_path):
    ident, _ = load_model(_one_mode(tmp_path))
    written_coupling = ct.tf([3.0, 0, 0], [2, 0.36, 162])
    written_piezo = ct.tf([-0.04, 0], [2, 0.36, 162])
    s = 1j * np.array([0.5, 3.0, 9.0, 9.2, 40.0])
    np.testing.assert_allclose(ident.coupling_tf()(s), written_coupling(s), rtol=1e-12)
    np.testing.assert_allclose(ident.piezo_tf()(s), written_piezo(s), rtol=1e-12)
    assert ident.modes[0].coupling_den == (1.0, 0.18, 81.0)


def test_mode_normalisation_divides_gain_by_leading_coefficient():
    m = IdentifiedMode(coupling_gain=6.0, coupling_den=(4.0, 0.4, 100.0), piezo_gain=0.2, piezo_den=(0.5, 0.05, 12.5))
    assert m.coupling_gain == pytest.approx(1.5) and m.piezo_gain == pytest.approx(0.4)


def _warnings_of(path) -> list[str]:
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        load_model(path)
    return [str(w.message) for w in caught if issubclass(w.category, FlexlinkWarning)]


def test_paper_model_gives_no_warning():
    assert _warnings_of(builtin_model_path("paper")) == []


def test_hz_instead_of_rad_s_is_flagged(tmp_path):
    w = 9.0  # rad/s; piezo_den written in Hz: (w / 2 pi)^2
    f2 = (w / (2 * math.pi)) ** 2
    path = _one_mode(tmp_path, cden=f"[1, 0.18, {w * w}]", pden=f"[1, 0.0286, {f2}]")
    messages = _warnings_of(path)
    assert any("one.toml: [[mode]] 1: coupling_den gives w = 9 rad/s" in m and "Hz" in m for m in messages)


def test_w_instead_of_w_squared_is_flagged(tmp_path):
    # mode 2 at w = 6.27 * 12 = 75 rad/s (w^2 = 5660), written as [1, 0.3, 75.2]: sqrt(75.2) / 12 = 0.72
    path = _one_mode(tmp_path, name="two", cden="[1, 0.1, 144]", pden="[1, 0.1, 144]")
    mode2 = (
        "[[mode]]\ncoupling_gain = 2.0\ncoupling_den = [1, 0.3, 75.2]\npiezo_gain = 0.05\npiezo_den = [1, 0.3, 75.2]\n"
    )
    path.write_text(path.read_text().replace("[motor]", "[motor]") + mode2)
    with pytest.raises(ValueError, match="ordered by increasing frequency"):
        load_model(path)  # 8.7 rad/s after 12 rad/s: refused outright
    path.write_text(path.read_text().replace("75.2", "300.0"))  # sqrt(300) / 12 = 1.44 < 6.27
    messages = _warnings_of(path)
    assert any("[[mode]] 2 is only 1.44 times the frequency of mode 1" in m and "w^2" in m for m in messages)


def test_first_mode_below_the_servo_is_flagged(tmp_path):
    # w_1 = 2 rad/s; the default servo (0.1 V_m_max kick on a 0.5 rad step) has b = sqrt(39.26 * 1 / 0.5) = 8.86
    messages = _warnings_of(_one_mode(tmp_path, cden="[1, 0.02, 4]", pden="[1, 0.02, 4]"))
    assert any("[[mode]] 1 (w = 2 rad/s) is below half the servo's dominant pole b = 8.861" in m for m in messages)


def test_fingerprint_is_stable_across_processes_and_tracks_numbers(tmp_path):
    ident, extras = resolve_model("paper")
    here = model_fingerprint(ident, extras)
    code = (
        "from flexlink.config.model_file import resolve_model; from flexlink.config.fingerprint import "
        "model_fingerprint; print(model_fingerprint(*resolve_model('paper')))"
    )
    other = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout.strip()
    assert other == here and len(here) == 16
    renamed = tmp_path / "renamed.toml"
    renamed.write_text(PAPER.replace('name = "paper"', 'name = "renamed"'))
    assert model_fingerprint(*load_model(renamed)) == here  # the name is a label, not a parameter
    changed = tmp_path / "changed.toml"
    changed.write_text(PAPER.replace("pole = 4.24", "pole = 4.2400001"))
    assert model_fingerprint(*load_model(changed)) != here


def _controller_for_paper(tmp_path):
    path = tmp_path / "controller.toml"
    save_controller_parameters(paper_controller_parameters(), path, model=model_tag(*resolve_model("paper")))
    return path


def test_controller_file_records_its_model(tmp_path):
    tag = load_controller_model(_controller_for_paper(tmp_path))
    assert tag is not None and tag.name == "paper"
    assert tag.fingerprint == model_fingerprint(*resolve_model("paper"))


def test_simulate_warns_and_strict_refuses_another_model(tmp_path, capsys):
    ctrl = str(_controller_for_paper(tmp_path))
    other = tmp_path / "heavier.toml"
    other.write_text(PAPER.replace("gain = 39.26", "gain = 30.0").replace('name = "paper"', 'name = "heavier"'))
    base = ["simulate", "--model", str(other), "--controller", ctrl, "--duration", "0.5", "--no-figures"]
    assert main([*base, "--out", str(tmp_path / "a")]) == 0
    err = capsys.readouterr().err
    assert "warning: --controller" in err and "designed for model 'paper'" in err and "'heavier'" in err
    assert main([*base, "--strict", "--out", str(tmp_path / "b")]) == 2
    err = capsys.readouterr().err
    assert "error:" in err and "leave out --strict" in err
    assert not (tmp_path / "b").exists()
    assert main(["simulate", "--model", "paper", "--controller", ctrl, "--duration", "0.5", "--no-figures",
                 "--strict", "--out", str(tmp_path / "c")]) == 0  # fmt: skip
    assert "warning" not in capsys.readouterr().err


def test_export_c_checks_the_model(tmp_path, capsys):
    ctrl = str(_controller_for_paper(tmp_path))
    other = tmp_path / "other.toml"
    other.write_text(PAPER.replace("pole = 4.24", "pole = 5.0"))
    assert (
        main(["export-c", "--controller", ctrl, "--model", str(other), "--strict", "--out", str(tmp_path / "c")]) == 2
    )
    assert "not for model" in capsys.readouterr().err
    assert main(["export-c", "--controller", ctrl, "--out", str(tmp_path / "c")]) == 0
    assert "designed for model 'paper'" in capsys.readouterr().out


def test_undamped_mode_frequency_response_matches_python_control():
    # loop k / (s^2 + 81): a pole on the imaginary axis at 9 rad/s (zero damping is allowed)
    sys_ = ct.ss(ct.tf([2.0], [1.0, 0.0, 81.0]))
    loop = (sys_.A, sys_.B, sys_.C, sys_.D)
    w = frequency_grid(loop)
    assert np.all(np.abs(w - 9.0) > 0)
    np.testing.assert_allclose(frequency_response(loop, w), 2.0 / (81.0 - w**2), rtol=1e-9)


def test_design_with_zero_damping(tmp_path, capsys):
    model = _one_mode(tmp_path, name="undamped", k=5.0, cden="[1, 0, 81]", n=-0.02, pden="[1, 0, 81]")
    assert main(["design", "--model", str(model), "--no-figures", "--out", str(tmp_path / "d")]) == 0
    assert (tmp_path / "d" / "controller.toml").is_file()
    assert "Singular" not in capsys.readouterr().err


def test_run_checks_the_model(tmp_path, capsys):
    ctrl = str(_controller_for_paper(tmp_path))
    other = tmp_path / "stiffer.toml"
    other.write_text(PAPER.replace("pole = 4.24", "pole = 5.0"))
    base = ["run", "--rig", "sim", "--fast", "--duration", "0.2", "--controller", ctrl, "--model", str(other)]
    assert main([*base, "--strict"]) == 2
    err = capsys.readouterr().err
    # the other file keeps the name "paper" but not its numbers
    assert "error:" in err and "(same name, different parameters)" in err
    assert main(base) == 0
    assert "warning:" in capsys.readouterr().err
