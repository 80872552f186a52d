"""The experiment log: an append-only Arrow IPC stream, readable up to its last flush after SIGKILL."""

import os
import signal
import subprocess
import sys
import time

import numpy as np
import pyarrow as pa
import pytest

from flexlink.runtime.log import ExperimentLog, read_log, read_log_summary

COLUMNS = [("row", np.int64), ("x", np.float64), ("ok", np.bool_), ("stage", np.int8)]


def _rows(n, start=0):
    return [(i, 0.5 * i, i % 3 == 0, i % 5) for i in range(start, start + n)]


def test_rows_summary_and_metadata_round_trip(tmp_path):
    path = tmp_path / "log.arrow"
    with ExperimentLog(path, COLUMNS, capacity=7, metadata={"rig": "sim"}) as log:
        for r in _rows(30):
            log.append(r)  # capacity 7: flushes by itself when full
        log.close({"p99_us": 12.5})
    table = pa.ipc.open_stream(path).read_all()  # plain pyarrow reads the closed stream
    assert table.schema.metadata[b"rig"] == b"sim"
    df = read_log(path)
    assert df["row"].tolist() == list(range(30))
    assert df["x"].tolist() == [0.5 * i for i in range(30)]
    assert df["ok"].tolist() == [i % 3 == 0 for i in range(30)]
    assert df["stage"].dtype == np.int8
    assert read_log_summary(path) == {"p99_us": 12.5}


def test_flush_interval_is_bounded():
    log_times = []

    class Spy(ExperimentLog):
        def flush(self, summary=None):
            log_times.append(now)
            super().flush(summary)

    log = Spy(os.devnull, COLUMNS, flush_interval_s=0.1)
    for k in range(1000):
        now = k * 1e-3
        log.append((k, 0.0, True, 1))
        log.maybe_flush(now)
    gaps = np.diff(log_times)
    assert gaps.max() <= 0.1 + 1e-9 and gaps.min() >= 0.1 - 1e-9
    assert log.rows_buffered <= 100


def test_a_torn_last_batch_is_dropped_and_the_rest_kept(tmp_path):
    path = tmp_path / "log.arrow"
    log = ExperimentLog(path, COLUMNS)
    sizes = []
    for b in range(3):
        for r in _rows(10, 10 * b):
            log.append(r)
        log.flush()
        sizes.append(os.path.getsize(path))
    data = path.read_bytes()  # no end-of-stream marker: as left by a crash
    for cut in range(sizes[1], sizes[2], 97):
        torn = tmp_path / "torn.arrow"
        torn.write_bytes(data[:cut])
        expected = 20 if cut < sizes[2] else 30
        assert read_log(torn)["row"].tolist() == list(range(expected))
    assert read_log(path)["row"].tolist() == list(range(30))
    assert read_log_summary(path) is None


def _wait_for_rows(path, n, timeout_s, proc):
    give_up = time.monotonic() + timeout_s
    while time.monotonic() < give_up:
        if proc.poll() is not None:
            pytest.fail(f"the run exited early: {proc.communicate()}")
        if path.exists() and len(read_log(path)) >= n:
            return
        time.sleep(0.05)
    pytest.fail(f"the log did not reach {n} rows in {timeout_s} s")


# The real-time loop against SimRig, logging; it must still be running when it is killed, so
# a loaded machine's overruns and lost samples are tolerated and a fault does not end it.
RUN_SCRIPT = """
import sys
from flexlink.control.controller import TwoStageController
from flexlink.control.paper import paper_controller_parameters
from flexlink.control.safety import SafetyConfig
from flexlink.model.platform import paper_platform
from flexlink.runtime.adapters import SafetyController
from flexlink.runtime.log import ExperimentLog
from flexlink.runtime.loop import LOG_COLUMNS, run_loop
from flexlink.runtime.sim_rig import SimRig
from flexlink.runtime.timing import RealTimeClock

config = SafetyConfig(max_lost=10**9, max_overruns=10**9)
controller = SafetyController(TwoStageController(paper_controller_parameters()), config)
log = ExperimentLog(sys.argv[1], LOG_COLUMNS, flush_interval_s=0.05)
run_loop(SimRig(paper_platform()), controller, 0.5, 60.0, RealTimeClock(), log=log, fault_hold_s=1e9)
"""


def test_sigkill_leaves_everything_up_to_the_last_flush_readable(tmp_path):
    path = tmp_path / "run.arrow"
    proc = subprocess.Popen(
        [sys.executable, "-c", RUN_SCRIPT, str(path)], stdout=subprocess.PIPE, stderr=subprocess.PIPE
    )
    try:
        _wait_for_rows(path, 200, 60.0, proc)
        snapshot = path.read_bytes()
        time.sleep(0.3)  # a few more flushes, then kill in the middle of the run
        proc.send_signal(signal.SIGKILL)
        proc.wait(timeout=10)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
        proc.stdout.close()
        proc.stderr.close()
    assert proc.returncode == -signal.SIGKILL
    data = path.read_bytes()
    assert data.startswith(snapshot)  # append-only: what was flushed is never rewritten
    df = read_log(path)
    n_snapshot = len(read_log(_write(tmp_path / "snap.arrow", snapshot)))
    assert len(df) >= n_snapshot >= 200
    assert read_log_summary(path) is None  # the run never closed its log
    # complete, consistent rows: contiguous row numbers, increasing cycles and rig samples
    assert df["row"].tolist() == list(range(len(df)))
    assert np.all(np.diff(df["cycle"]) >= 1)
    assert np.all(np.diff(df["rig_seq"]) >= 0)
    np.testing.assert_allclose(df["t_s"], df["cycle"] * 1e-3, rtol=0, atol=1e-9)
    assert not df.isna().any().any()
    assert set(df["stage"]) <= {0, 1, 2, 3, 4, 5}
    assert df["reference_rad"].eq(0.5).all()
    assert np.all(np.abs(df["V_m"]) <= 10.0)


def _write(path, data):
    path.write_bytes(data)
    return path
