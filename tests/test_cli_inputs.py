"""What a new user meets at the command line: one-line errors checked before any work starts.

Every test drives ``flexlink.cli.main`` and asserts on the exit code and on the message
(which names the file, table, key or option, says what is wrong and what to do).
"""

from __future__ import annotations

import socket
import sys
from pathlib import Path

import pytest

from flexlink.cli import main
from flexlink.config.model_file import builtin_model_path

PAPER = builtin_model_path("paper").read_text()


def _error(capsys) -> str:
    err = capsys.readouterr().err.strip()
    assert "Traceback" not in err
    return err


def test_version(capsys):
    with pytest.raises(SystemExit) as info:
        main(["--version"])
    assert info.value.code == 0
    assert capsys.readouterr().out.startswith("flexlink ")


@pytest.mark.parametrize(
    "argv",
    [
        ["design", "--model", "paper"],
        ["simulate", "--model", "paper"],
        ["reproduce"],
        ["export-c"],
    ],
)
@pytest.mark.parametrize("under", [False, True])
def test_out_that_is_a_file_is_refused_before_the_work(argv, under, tmp_path, capsys):
    blocker = tmp_path / "taken"
    blocker.write_text("x")
    out = blocker / "sub" if under else blocker
    assert main([*argv, "--out", str(out)]) == 2
    err = _error(capsys)
    assert f"--out {out}:" in err and "choose" in err
    assert ("is a file, so no directory" in err) if under else ("is a file, not a directory" in err)


def test_sweep_out_that_is_a_file(tmp_path, capsys):
    blocker = tmp_path / "taken"
    blocker.write_text("x")
    spec = tmp_path / "s.toml"
    spec.write_text("[grid.controller]\nkp = [100.0, 150.0]\n")
    assert main(["sweep", str(spec), "--out", str(blocker)]) == 2
    assert "--out" in _error(capsys)


def test_empty_sweep_spec_is_refused(tmp_path, capsys):
    spec = tmp_path / "empty.toml"
    spec.write_text('[sweep]\nname = "nothing"\n')
    assert main(["sweep", str(spec), "--out", str(tmp_path / "o")]) == 2
    err = _error(capsys)
    assert "empty.toml" in err and "nothing to sweep" in err and "[grid]" in err
    assert not (tmp_path / "o").exists()


def test_binary_model_file(tmp_path, capsys):
    blob = tmp_path / "photo.toml"
    blob.write_bytes(b"\x89PNG\r\n\x1a\n\x00\xff\xfe")
    assert main(["simulate", "--model", str(blob), "--out", str(tmp_path / "o")]) == 2
    err = _error(capsys)
    assert "photo.toml: not a text file" in err and "codec" not in err


def test_model_file_given_as_controller(tmp_path, capsys):
    model = str(builtin_model_path("paper"))
    assert main(["simulate", "--model", "paper", "--controller", model, "--out", str(tmp_path)]) == 2
    err = _error(capsys)
    assert "paper.toml: this is a model file" in err and "--model" in err


def test_huge_motor_gain(tmp_path, capsys):
    model = tmp_path / "big.toml"
    model.write_text(PAPER.replace("gain = 39.26", "gain = 1e300"))
    assert main(["design", "--model", str(model), "--out", str(tmp_path / "o")]) == 2
    err = _error(capsys)
    assert "big.toml: [motor] .gain: 1e+300" in err and "implausible" in err and "b = " not in err


def test_physical_file_errors_name_table_and_key(tmp_path, capsys):
    src = Path(__file__).resolve().parents[1] / "examples" / "my_link.toml"
    bad = tmp_path / "link.toml"
    bad.write_text(
        "\n".join("x2_m = 5.0" if line.startswith("x2_m") else line for line in src.read_text().splitlines())
    )
    assert main(["simulate", "--model", str(bad), "--out", str(tmp_path / "o")]) == 2
    err = _error(capsys)
    assert "link.toml: [pea] x2_m = 5.0 m" in err and "PhysicalParameters" not in err


def test_options_are_named_as_options(tmp_path, capsys):
    assert main(["design", "--model", "paper", "--sample-time", "0", "--out", str(tmp_path)]) == 2
    err = _error(capsys)
    assert "--sample-time" in err and "design.sample_time_s" not in err


def test_emulate_on_a_busy_port(capsys):
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as sock:
        sock.bind(("127.0.0.1", 0))
        port = sock.getsockname()[1]
        assert main(["emulate", "--port", str(port), "--duration", "0.1"]) == 2
    err = _error(capsys)
    assert f"--port {port}: cannot listen on 127.0.0.1" in err and "--port 0" in err


def test_negative_setpoints_on_the_command_line(tmp_path, capsys):
    assert main(["simulate", "--model", "paper", "--setpoints", "-1:0.5", "--out", str(tmp_path)]) == 2
    assert "time -1 s is negative" in _error(capsys)
    assert main(["simulate", "--model", "paper", "--setpoints", "0:0.5,0:0.2", "--out", str(tmp_path)]) == 2
    assert "appears twice" in _error(capsys)


def test_setpoints_outside_the_models_range(tmp_path, capsys):
    model = tmp_path / "narrow.toml"
    text = PAPER.replace("[limits]", "[limits]\ntheta_max_rad = 0.4", 1).replace('name = "paper"', 'name = "narrow"')
    model.write_text(text)
    assert main(["simulate", "--model", str(model), "--setpoints", "0.5", "--out", str(tmp_path / "o")]) == 2
    err = _error(capsys)
    assert "outside +/-0.4 rad" in err and "model 'narrow'" in err and "theta_max_rad" in err


def test_scheduler_without_dask_names_the_extra(monkeypatch):
    from flexlink.sweep.runner import DaskExecutor

    monkeypatch.setitem(sys.modules, "distributed", None)  # import distributed -> ImportError
    with pytest.raises(ValueError, match=r"--scheduler needs Dask: pip install 'flexlink\[dask\]'"):
        list(DaskExecutor("tcp://127.0.0.1:1").run(lambda chunk: chunk, [[1]]))


def test_export_without_controller_says_which_it_uses(tmp_path, capsys):
    assert main(["export-c", "--out", str(tmp_path / "c")]) == 0
    assert "exporting the paper's controller (eqs. 22-27)" in capsys.readouterr().out


def test_emulate_sample_time_is_named_as_the_option(capsys):
    assert main(["emulate", "--sample-time", "0", "--duration", "0.1"]) == 2
    err = _error(capsys)
    assert "--sample-time must be a positive number of seconds" in err and "sample_time_s" not in err


def test_run_without_controller_says_which_it_uses(capsys):
    assert main(["run", "--rig", "sim", "--fast", "--duration", "0.2", "--setpoints=-0.1"]) == 0
    assert "using the paper's controller (eqs. 22-27)" in capsys.readouterr().out


def test_run_refuses_setpoints_beyond_the_models_range(tmp_path, capsys):
    model = tmp_path / "short.toml"
    model.write_text(PAPER.replace("[limits]", "[limits]\ntheta_max_rad = 0.2", 1))
    assert main(["run", "--rig", "sim", "--fast", "--model", str(model), "--setpoints", "0:0.1,1:0.3"]) == 2
    err = _error(capsys)
    assert "--setpoints: angle 0.3 rad (at 1 s) is outside +/-0.2 rad" in err
