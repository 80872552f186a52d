"""Bad experiment logs give one-line errors naming the file and the problem (CLI and API)."""

import numpy as np
import pytest

from flexlink.cli import main
from flexlink.identify.logs import CSV_COLUMNS, ExperimentData, check_log, read_experiment_log, write_csv

N = 3000
TS = 1e-3


def _data(kind: str, path: str = "mem") -> ExperimentData:
    t = np.arange(N) * TS
    rng = np.random.default_rng(0)
    u = np.sin(2 * np.pi * 3 * t) + 0.3 * rng.standard_normal(N)
    motor = kind == "motor"
    return ExperimentData(
        path=path,
        t=t,
        V_m=u if motor else np.zeros(N),
        V_p=np.zeros(N) if motor else 10 * u,
        brake=np.zeros(N) if motor else np.ones(N),
        theta_m=0.01 * np.sin(2 * np.pi * 3 * t - 1) if motor else np.zeros(N),
        gamma_coup=0.1 * np.cos(2 * np.pi * 3 * t) + 1e-4 * rng.standard_normal(N),
        v_tip=np.zeros(N) if motor else 0.05 * np.cos(2 * np.pi * 3 * t) + 1e-5 * rng.standard_normal(N),
        v_tip_valid=np.ones(N, bool),
    )


def _write(tmp_path, name, data, drop=None):
    path = tmp_path / name
    write_csv(data, path)
    if drop:
        lines = path.read_text().splitlines()
        cols = lines[0].split(",")
        i = cols.index(drop)
        path.write_text("\n".join(",".join(c for j, c in enumerate(line.split(",")) if j != i) for line in lines))
    return str(path)


def test_a_good_csv_log_reads_back_exactly(tmp_path):
    data = _data("motor")
    back = check_log(read_experiment_log(_write(tmp_path, "m.csv", data)), "motor")
    assert back.n == N and np.isclose(back.sample_time_s, TS)
    assert np.array_equal(back.V_m, data.V_m) and np.array_equal(back.theta_m, data.theta_m)


def _bad_cases(tmp_path):
    d = _data("motor")
    nan = d.theta_m.copy()
    nan[1234] = np.nan
    t = d.t.copy()
    t[2000:] += 0.5e-3
    clipped = np.clip(d.V_m, -0.8, 0.8)
    brake = d.brake.copy()
    brake[100:200] = 1
    return {
        "missing column": (_write(tmp_path, "a.csv", d, drop="gamma_coup"), "motor", "missing column(s) gamma_coup"),
        "NaN row": (_write(tmp_path, "b.csv", _replace(d, theta_m=nan)), "motor", "NaN or missing theta_m"),
        "non-uniform time": (_write(tmp_path, "c.csv", _replace(d, t=t)), "motor", "non-uniform time"),
        "brake on": (_write(tmp_path, "d.csv", _replace(d, brake=brake)), "motor", "brake is on in 100 rows"),
        "no excitation": (_write(tmp_path, "e.csv", _replace(d, V_m=np.full(N, 0.2))), "motor", "no excitation"),
        "clipped": (_write(tmp_path, "f.csv", _replace(d, V_m=clipped)), "motor", "clipped or saturated"),
        "brake off piezo": (
            _write(tmp_path, "g.csv", _replace(_data("piezo"), brake=np.zeros(N))),
            "piezo",
            "brake is off",
        ),
        "too short": (_write(tmp_path, "h.csv", d.slice(0, 100)), "motor", "only 100 rows"),
    }


def _replace(d, **kw):
    from dataclasses import replace

    return replace(d, **kw)


def test_every_bad_log_is_refused_with_the_file_and_the_problem(tmp_path):
    for case, (path, kind, problem) in _bad_cases(tmp_path).items():
        with pytest.raises(ValueError) as err:
            check_log(read_experiment_log(path), kind)
        msg = str(err.value)
        assert msg.startswith(path) and problem in msg and "\n" not in msg, case


def test_identify_command_prints_one_line_for_a_bad_log(tmp_path, capsys):
    good = _write(tmp_path, "p.csv", _data("piezo"))
    bad = _bad_cases(tmp_path)["brake on"][0]
    assert main(["identify", "--motor", bad, "--piezo", good, "--out", str(tmp_path / "m.toml")]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and bad in err and "brake is on" in err
    assert not (tmp_path / "m.toml").exists()


def test_motor_and_piezo_logs_swapped_are_refused(tmp_path):
    piezo = _write(tmp_path, "p.csv", _data("piezo"))
    with pytest.raises(ValueError, match="brake is on"):
        check_log(read_experiment_log(piezo), "motor")
    assert CSV_COLUMNS[0] == "t"
