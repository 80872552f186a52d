"""Sweep execution (flexlink.sweep.runner): executors agree, failures are recorded, kills resume."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time

import numpy as np
import pandas as pd
import pyarrow.parquet as pq
import pytest

from flexlink.sweep import LocalExecutor, SerialExecutor, SweepIncomplete, load_results, parse_spec, run_sweep
from flexlink.sweep.cases import expand_cases
from flexlink.sweep.evaluate import METRICS, evaluate_chunk

# 8 cases, 2 s at 1 ms: J0 = -0.1 makes MotorParameters raise (4 failed cases)
SPEC = """
[sweep]
name = "tiny"
seed = 7
[scenario]
reference_rad = 0.3
duration_s = 2.0
sample_time_s = 1e-3
[grid.plant]
J0_kg_m2 = [0.1, -0.1]
[grid.controller]
kp = [0.0, 153.0]
[random]
draws = 2
[random.plant]
coulomb_friction_N_m = { dist = "uniform", low = 0.0, high = 0.03 }
"""


def frame(table) -> pd.DataFrame:
    return table.to_pandas()


def assert_same_table(a, b) -> None:
    pd.testing.assert_frame_equal(frame(a), frame(b), check_exact=True)


@pytest.fixture(scope="module")
def serial_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("serial") / "out"
    report = run_sweep(parse_spec(SPEC), out, executor=SerialExecutor(), chunk_size=8)
    return report, load_results(out)


def test_table_rows_columns_and_failures(serial_run):
    report, table = serial_run
    df = frame(table)
    assert report.n_cases == 8 and report.n_computed == 8 and report.n_previously_done == 0
    assert list(df["case_index"]) == list(range(8))
    assert list(df["case_id"]) == sorted(df["case_id"])
    assert {"plant.J0_kg_m2", "controller.kp", "plant.coulomb_friction_N_m", *METRICS, "ok", "error"} <= set(df)
    bad = df["plant.J0_kg_m2"] < 0
    assert report.n_failed == 4 and (~df["ok"] == bad).all()
    assert df.loc[bad, "error"].str.contains("J0_kg_m2 must be a positive").all()
    assert df.loc[bad, list(METRICS)].isna().all().all()
    good = df[~bad]
    assert good["error"].isna().all()
    assert np.isfinite(good[["residual_v_tip_m_s", "final_error_rad", "peak_V_m"]]).all().all()
    # each row is what evaluating that case alone gives
    cases = expand_cases(parse_spec(SPEC))
    (alone,) = evaluate_chunk([cases[5]])
    np.testing.assert_equal({k: df.loc[5, k] for k in METRICS}, {k: alone[k] for k in METRICS})
    summary = json.loads((report.out_dir / "summary.json").read_text())
    assert summary["n_failed"] == 4 and len(summary["failures"]) == 4
    assert summary["metrics"]["peak_V_m"]["n"] == 4
    assert summary["metrics"]["peak_V_m"]["max"] == pytest.approx(good["peak_V_m"].max(), rel=0, abs=0)
    assert "## Failures (4)" in (report.out_dir / "summary.md").read_text()


def test_local_pool_and_dask_give_identical_tables(serial_run, tmp_path):
    _, expected = serial_run
    spec = parse_spec(SPEC)
    run_sweep(spec, tmp_path / "local", executor=LocalExecutor(2), chunk_size=3)
    assert_same_table(load_results(tmp_path / "local"), expected)

    from distributed import LocalCluster

    with LocalCluster(
        n_workers=2, threads_per_worker=1, processes=True, host="127.0.0.1", dashboard_address=None
    ) as cluster:
        address = cluster.scheduler_address
        assert address.startswith("tcp://127.0.0.1:")
        report = run_sweep(spec, tmp_path / "dask", scheduler=address, chunk_size=2)
    assert report.executor == f"dask ({address})"
    assert_same_table(load_results(tmp_path / "dask"), expected)
    assert (tmp_path / "dask" / "summary.json").read_text() == (tmp_path / "local" / "summary.json").read_text()


def test_rerun_resumes_and_other_specs_are_refused(serial_run, tmp_path):
    report, expected = serial_run
    calls = []
    again = run_sweep(
        parse_spec(SPEC),
        report.out_dir,
        resume=True,
        executor=SerialExecutor(),
        progress=lambda d, t: calls.append((d, t)),
    )
    assert again.n_previously_done == 8 and again.n_computed == 0 and calls == [(8, 8)]
    assert_same_table(load_results(report.out_dir), expected)
    with pytest.raises(ValueError, match="another sweep spec"):
        run_sweep(parse_spec(SPEC.replace("seed = 7", "seed = 8")), report.out_dir, executor=SerialExecutor())
    with pytest.raises(ValueError, match="no sweep to resume"):
        run_sweep(parse_spec(SPEC), tmp_path / "fresh", resume=True, executor=SerialExecutor())
    (tmp_path / "busy").mkdir()
    (tmp_path / "busy" / "notes.txt").write_text("mine")
    with pytest.raises(ValueError, match="not a sweep directory"):
        run_sweep(parse_spec(SPEC), tmp_path / "busy", executor=SerialExecutor())


def test_executor_failure_keeps_other_chunks_and_resume_finishes(serial_run, tmp_path):
    _, expected = serial_run

    def flaky(cases):
        if any(c.index == 3 for c in cases):
            raise MemoryError("worker lost")
        return evaluate_chunk(cases)

    out = tmp_path / "out"
    with pytest.raises(SweepIncomplete, match="1 chunk\\(s\\) failed.*worker lost.*6 of 8 cases"):
        run_sweep(parse_spec(SPEC), out, executor=SerialExecutor(), chunk_size=2, evaluate=flaky)
    assert not (out / "results.parquet").exists()
    progress = []
    report = run_sweep(
        parse_spec(SPEC), out, executor=SerialExecutor(), chunk_size=2, progress=lambda d, t: progress.append(d)
    )
    assert report.n_previously_done == 6 and report.n_computed == 2 and progress == [6, 8]
    assert_same_table(load_results(out), expected)


def test_killed_sweep_resumes_to_the_same_table(serial_run, tmp_path):
    """SIGKILL the CLI (and its pool) after some chunks are written, then resume."""
    _, expected = serial_run
    spec_path = tmp_path / "tiny.toml"
    # 16 cases, 1 per chunk, on the (slower) reference simulator so that the kill lands midway
    spec_path.write_text(
        SPEC.replace("draws = 2", "draws = 4").replace("seed = 7", 'seed = 7\nsimulator = "reference"')
    )
    out = tmp_path / "out"
    cmd = [
        sys.executable,
        "-m",
        "flexlink.sweep",
        str(spec_path),
        "--out",
        str(out),
        "--chunk-size",
        "1",
        "--no-progress",
    ]
    proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, start_new_session=True)
    parts = out / "parts"
    deadline = time.monotonic() + 60
    try:
        while time.monotonic() < deadline and proc.poll() is None:
            if parts.is_dir() and len(list(parts.glob("part-*.parquet"))) >= 3:
                break
            time.sleep(0.005)
        os.killpg(proc.pid, signal.SIGKILL)  # the sweep's own process group: main process and workers
    finally:
        proc.wait(timeout=30)
        stderr = proc.stderr.read().decode()
        proc.stderr.close()
    assert proc.returncode == -signal.SIGKILL, stderr
    written = {p.name: p.stat().st_mtime_ns for p in parts.glob("part-*.parquet")}
    assert 3 <= len(written) < 16, "the sweep must be killed midway"
    assert not (out / "results.parquet").exists()

    result = subprocess.run([*cmd, "--resume"], capture_output=True, text=True, timeout=120)
    assert result.returncode == 0, result.stderr
    assert f"{len(written)} already done, {16 - len(written)} computed" in result.stdout
    # finished chunks were not recomputed
    assert all((parts / name).stat().st_mtime_ns == mtime for name, mtime in written.items())
    resumed = frame(load_results(out))
    uninterrupted = run_sweep(parse_spec(spec_path.read_text()), tmp_path / "whole", executor=SerialExecutor())
    pd.testing.assert_frame_equal(resumed, frame(load_results(uninterrupted.out_dir)), check_exact=True)
    assert len(resumed) == 16 and len(pq.ParquetFile(out / "results.parquet").schema_arrow) == len(expected.schema)
