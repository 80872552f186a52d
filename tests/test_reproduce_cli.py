"""`flexlink reproduce` output, and CLI errors as one-line messages."""

import json
import subprocess
import sys

import pytest

from flexlink.cli import main


@pytest.fixture(scope="module")
def report(tmp_path_factory):
    out = tmp_path_factory.mktemp("reproduce")
    assert main(["reproduce", "--out", str(out)]) == 0
    return out, json.loads((out / "report.json").read_text())


def _is_pole_list(value) -> bool:
    return all(isinstance(p, list) and len(p) == 2 and p[1] >= 0 for p in value) and len(value) > 0


def test_report_json_has_the_documented_fields(report):
    out, rep = report
    assert rep["sample_time_s"] == 0.001
    s1, s2 = rep["stage1"], rep["stage2"]
    assert _is_pole_list(s1["closed_loop_poles"]) and _is_pole_list(s2["closed_loop_poles"])
    assert _is_pole_list(s2["open_loop_poles"])
    assert set(s1["theta_m_at"]) == {"0.5", "1.0", "2.0", "3.0"}
    assert abs(s1["theta_m_at"]["3.0"] - 0.5) < 1e-3
    assert s1["switch_time_s"] > 2.0 > 1.0 > s1["switch_time_paper_rule_s"]
    assert len(s2["filters"]) == 4 and all(set(f) == {"num", "den"} for f in s2["filters"])
    assert s2["kp"] == 153.0
    lo, hi = s2["stable_kp_range"]
    assert lo < 153.0 < hi
    assert s2["min_damping_closed"] > s2["min_damping_open"]
    tip = rep["tip_speed_peak_after_switch"]
    assert tip["without_stage2"] > 10 * tip["with_stage2"]
    for name, file in rep["figures"].items():
        assert (out / file).stat().st_size > 10_000, name
    md = (out / "report.md").read_text()
    assert "| claim | paper | computed | holds |" in md


def test_cli_errors_are_one_line_without_traceback(tmp_path):
    bad = tmp_path / "bad.toml"
    bad.write_text("[motor]\ngain = -1.0\npole = 4.24\n")
    for args in (["simulate", "--model", str(tmp_path / "missing.toml")], ["simulate", "--model", str(bad)]):
        proc = subprocess.run([sys.executable, "-m", "flexlink.cli", *args], capture_output=True, text=True)
        assert proc.returncode != 0
        assert "Traceback" not in proc.stderr
        assert proc.stderr.strip().count("\n") == 0 and "error" in proc.stderr
