"""The real-time loop with SimRig: reproduces simulate(), overrun policies, faults, status and CLI."""

import io

import numpy as np
import pytest

from flexlink.control.controller import TwoStageController
from flexlink.control.paper import paper_controller, paper_controller_parameters
from flexlink.control.safety import FaultCode
from flexlink.control.supervisor import Stage
from flexlink.model.platform import paper_platform
from flexlink.runtime.adapters import CycleOutput, SafetyController
from flexlink.runtime.commands import main, parse_setpoints
from flexlink.runtime.log import ExperimentLog, read_log, read_log_summary
from flexlink.runtime.loop import LOG_COLUMNS, run_loop
from flexlink.runtime.sim_rig import SimRig
from flexlink.runtime.status import StatusLine
from flexlink.runtime.timing import RealTimeClock, VirtualClock
from flexlink.sim.simulator import simulate
from flexlink.sim.stepper import HybridStepper

TS = 1e-3


@pytest.fixture(scope="module")
def plant():
    return paper_platform()


@pytest.fixture(scope="module")
def stepper(plant):
    return HybridStepper(plant, TS)


def _rig(plant, stepper):
    return SimRig(plant, stepper=stepper)


def _safety():
    return SafetyController(TwoStageController(paper_controller_parameters()))


def test_sim_rig_as_fast_as_possible_reproduces_simulate(plant, stepper, tmp_path):
    path = tmp_path / "run.arrow"
    report = run_loop(_rig(plant, stepper), _safety(), 0.5, 3.6, VirtualClock(), log=ExperimentLog(path, LOG_COLUMNS))
    expected = simulate(plant, paper_controller(), 0.5, 3.6, stepper=stepper)
    df = read_log(path)
    n = len(df)
    assert n == 3600 and report.stats.cycles == 3600
    assert list(report.stages) == [Stage.STAGE1, Stage.BRAKE, Stage.STAGE2]
    assert report.switch_time_s == pytest.approx(expected.switch_time_s, abs=1e-12)
    np.testing.assert_allclose(df["theta_m_rad"], expected.theta_m[:n], rtol=0, atol=1e-12)
    np.testing.assert_allclose(df["gamma_coup_N_m"], expected.gamma_coup[:n], rtol=0, atol=1e-12)
    np.testing.assert_allclose(df["V_m"], expected.V_m[:n], rtol=0, atol=1e-12)
    np.testing.assert_allclose(df["V_p"], expected.V_p[:n], rtol=0, atol=1e-12)
    assert (df["stage"].to_numpy() == expected.stage[:n]).all()
    assert (df["brake"].to_numpy() == expected.brake[:n]).all()
    assert df["fresh"].all() and (df["lost"] == 0).all()
    assert read_log_summary(path)["stages"] == ["STAGE1", "BRAKE", "STAGE2"]


class SlowAt:
    """A controller stub that takes ``cost`` samples of (virtual) time at cycle ``slow``."""

    sample_time_s = TS

    def __init__(self, clock, slow, cost):
        self.clock, self.slow, self.cost = clock, slow, cost
        self.calls = []
        self.missed = []
        self.tripped = False

    def set_reference(self, theta):
        pass

    def advance_missed(self, n):
        self.missed.append(n)

    def trip(self):
        self.tripped = True

    def fault_name(self, code):
        return "external"

    def step(self, sample, now_s, overrun):
        self.calls.append((round((now_s - self.clock.t0) / TS, 6), sample.seq, sample.fresh, sample.lost, overrun))
        if len(self.calls) - 1 == self.slow:
            self.clock.t_s += self.cost * TS
        stage = Stage.FAULT if self.tripped else Stage.STAGE1
        return CycleOutput(0.0, 0.0, True, int(stage), 3 if self.tripped else 0, 0)


class StartClock(VirtualClock):
    t0 = TS  # SimRig.start puts the first deadline one sample after 0


@pytest.mark.parametrize(
    ("policy", "expected"),
    [
        # (wake-up time in samples after t0, rig sample, fresh, lost, overrun flag); cycle 10 ends at 12.5
        (
            "skip",
            [(9, 9, True, 0, False), (10, 10, True, 0, False), (12.5, 12, True, 1, True), (13, 13, True, 0, False)],
        ),
        (
            "catch-up",
            [(10, 10, True, 0, False), (12.5, 12, True, 1, True), (12.5, 12, False, 0, True), (13, 13, True, 0, False)],
        ),
    ],
)
def test_overrun_policies(plant, stepper, policy, expected):
    clock = StartClock()
    ctrl = SlowAt(clock, slow=10, cost=2.5)
    report = run_loop(_rig(plant, stepper), ctrl, 0.5, 0.02, clock, policy=policy)
    first = 9 if policy == "skip" else 10
    assert ctrl.calls[first : first + 4] == expected
    # catch-up: cycle 11, run at 12.5, also wrote its command after the deadline of cycle 12
    assert report.stats.overruns == (1 if policy == "skip" else 2)
    assert report.stats.skipped == (1 if policy == "skip" else 0)
    # the controller's discrete time still covers the skipped deadline
    assert sum(ctrl.missed) == report.stats.skipped
    assert report.stats.cycles == 20 - report.stats.skipped


def test_fault_policy_latches_the_controller_and_ends_the_run(plant, stepper):
    clock = StartClock()
    ctrl = SlowAt(clock, slow=10, cost=1.5)
    report = run_loop(_rig(plant, stepper), ctrl, 0.5, 1.0, clock, policy="fault", fault_hold_s=0.01)
    assert ctrl.tripped and report.fault == 3 and report.fault_name == "external"
    assert report.stats.cycles == 11 + 10  # 11 cycles, then 10 ms in the safe state


class EstopAt(SimRig):
    def __init__(self, plant, stepper, cycle):
        super().__init__(plant, stepper=stepper)
        self.cycle, self.reads, self.writes, self.closed = cycle, 0, [], False

    def read(self, now_s):
        self.reads += 1
        if self.reads == self.cycle:
            self.emergency_stop()
        return super().read(now_s)

    def write(self, V_m, V_p, brake):
        self.writes.append((V_m, V_p, brake))
        super().write(V_m, V_p, brake)

    def close(self):
        self.closed = True
        super().close()


def test_estop_faults_into_the_safe_state_and_ends_the_run(plant, stepper, tmp_path):
    rig = EstopAt(plant, stepper, cycle=300)
    path = tmp_path / "run.arrow"
    report = run_loop(rig, _safety(), 0.5, 5.0, VirtualClock(), log=ExperimentLog(path, LOG_COLUMNS))
    assert report.fault == FaultCode.ESTOP and report.fault_name == "estop"
    df = read_log(path)
    assert len(df) == 299 + 100  # fault_hold_s = 0.1 s of safe commands
    after = df.iloc[299:]
    assert (after["stage"] == Stage.FAULT).all() and after["brake"].all()
    assert (after["V_m"] == 0).all() and (after["V_p"] == 0).all()
    assert abs(df["V_m"].iloc[298]) > 0  # it was moving before
    assert rig.writes[-1] == (0.0, 0.0, True) and rig.closed


class InterruptAt(EstopAt):
    def read(self, now_s):
        self.reads += 1
        if self.reads == self.cycle:
            raise KeyboardInterrupt
        return SimRig.read(self, now_s)


def test_ctrl_c_leaves_the_rig_safe(plant, stepper):
    rig = InterruptAt(plant, stepper, cycle=50)
    report = run_loop(rig, _safety(), 0.5, 5.0, VirtualClock())
    assert report.interrupted and report.stats.cycles == 49
    assert rig.writes[-1] == (0.0, 0.0, True) and rig.closed


def test_real_time_sim_rig_keeps_plant_and_loop_on_one_time_grid(plant, stepper, tmp_path):
    path = tmp_path / "rt.arrow"
    rig = _rig(plant, stepper)
    report = run_loop(rig, _safety(), 0.5, 0.3, RealTimeClock(), log=ExperimentLog(path, LOG_COLUMNS))
    df = read_log(path)
    assert len(df) == report.stats.cycles > 0
    assert report.stats.cycles + report.stats.skipped <= 300
    assert (df["lateness_s"] >= 0).all() and (df["exec_s"] > 0).all()
    # the plant sample read in each cycle is the last one at or before the wake-up time
    assert (df["rig_seq"] >= df["cycle"]).all()
    assert (df["rig_seq"] <= np.floor(df["cycle"] + df["lateness_s"] / TS + 1e-6)).all()
    assert rig.rig_plant.k == df["rig_seq"].iloc[-1]


def test_status_line_shows_stage_tip_speed_and_lateness(plant, stepper):
    out = io.StringIO()
    run_loop(_rig(plant, stepper), _safety(), 0.5, 0.5, VirtualClock(), status=StatusLine(out, interval_s=0.1))
    lines = [s for s in out.getvalue().split("\r") if s]
    assert 4 <= len(lines) <= 6
    assert all("STAGE1" in s and "v_tip" in s and "late" in s for s in lines)
    assert out.getvalue().endswith("\n")
    assert not StatusLine.wanted(None, io.StringIO()) and StatusLine.wanted(True, io.StringIO())


def test_parse_setpoints():
    assert parse_setpoints("0.5") == 0.5
    assert parse_setpoints("0:0.5,10:-0.25") == [(0.0, 0.5), (10.0, -0.25)]
    for bad in ("abc", "nan", "0:1:2", "1:x"):
        with pytest.raises(ValueError, match="--setpoints"):
            parse_setpoints(bad)


def test_cli_run_sim_fast_prints_the_statistics(capsys, tmp_path):
    path = tmp_path / "cli.arrow"
    assert main(["run", "--rig", "sim", "--fast", "--duration", "0.5", "--log", str(path)]) == 0
    out = capsys.readouterr().out
    assert "timing over 500 cycles" in out and "p99" in out and "overruns 0" in out
    assert len(read_log(path)) == 500


@pytest.mark.parametrize(
    ("argv", "message"),
    [
        (["run", "--rig", "udp://10.1.2.3:5005"], "not a loopback address"),
        (["run", "--rig", "udp://127.0.0.1"], "needs a port"),
        (["run", "--rig", "tcp://127.0.0.1:5"], "--rig must be"),
        (["run", "--rig", "sim", "--duration", "-1"], "--duration"),
        (["run", "--rig", "udp://127.0.0.1:5005", "--fast"], "--fast"),
        (["emulate", "--port", "70000"], "--port"),
        (["emulate", "--truth", "--model", "other.toml"], "other.toml: no such file"),
    ],
)
def test_cli_errors_are_one_line_messages(argv, message, capsys):
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert message in err and "Traceback" not in err
