"""Every injected fault in every stage, on the simulated plant (issue 6, part 4).

The documented reaction (``POLICY`` of each expected code, ``SCENARIOS``) must happen
within 2 samples of the moment its condition holds, computed here from the recorded
readings and commands with plain numpy; no non-finite or out-of-limit value may reach
an actuator; the actuator commands must match the reaction (a HOLD that does not step
the controller repeats the last command, SAFE_STOP and FAULT are motor off, brake on,
PEA off); the switch to stage 2
never happens without a usable vibrometer; faults of sensors a stage does not use
leave its commands exactly as in the fault-free run.
"""

from pathlib import Path

import numpy as np
import pytest

from flexlink.control.safety import POLICY, POLICY_STAGES, FaultCode, Reaction
from flexlink.control.supervisor import Stage
from flexlink.runtime import fault_matrix as fm
from flexlink.runtime.faults import Fault

DOC = Path(__file__).resolve().parents[1] / "docs" / "faults.md"
NOMINAL = fm.Scenario("no fault", lambda k, ts: [Fault(start=k)])


@pytest.fixture(scope="module")
def runs():
    return fm.run_matrix()


@pytest.fixture(scope="module")
def traces(runs):
    return {id(run): Trace(run) for run in runs}


@pytest.fixture(scope="module")
def nominal():
    return {stage: fm.run_scenario(NOMINAL, stage) for stage in POLICY_STAGES} | {
        "late": fm.run_scenario(fm.Scenario("no fault", NOMINAL.make, late_stage1=True), Stage.STAGE1)
    }


class Trace:
    """The run's records as arrays."""

    def __init__(self, run):
        rec = run.records
        self.run, self.lim = run, run.limits
        self.now = np.array([r.now_s for r in rec])
        for name in ("theta_m", "gamma_coup", "v_tip"):
            setattr(self, name, np.array([getattr(r.reading, name) for r in rec]))
            setattr(self, name + "_t", np.array([getattr(r.reading, name + "_t_s") for r in rec]))
            setattr(self, name + "_valid", np.array([getattr(r.reading, name + "_valid") for r in rec]))
        for name in ("estop", "packet_lost", "overrun"):
            setattr(self, name, np.array([getattr(r.reading, name) for r in rec]))
        self.cmd = [r.output.command for r in rec]
        self.raw = [r.output.controller_command for r in rec]
        self.reaction = np.array([r.output.reaction for r in rec])
        self.policy_stage = np.array([r.output.policy_stage for r in rec])
        self.active = [r.output.active for r in rec]

    def invalid(self, name, rng):
        x = getattr(self, name)
        with np.errstate(invalid="ignore"):
            return ~getattr(self, name + "_valid") | ~np.isfinite(x) | (np.abs(x) > rng)

    def stale(self, name, max_age):
        age = self.now - getattr(self, name + "_t")
        return ~((age <= max_age) & (age >= -self.lim.clock_tolerance_s))

    def window_count(self, events, window):
        c = np.cumsum(events.astype(int))
        return c - np.concatenate([np.zeros(window, int), c[:-window]])[: c.size]

    def condition(self, code):
        """Per sample: does the documented condition of ``code`` hold?"""
        lim, C = self.lim, FaultCode
        th_bad = self.invalid("theta_m", lim.theta_m_range_rad)
        ga_bad = self.invalid("gamma_coup", lim.gamma_coup_range_N_m)
        vt_bad = self.v_tip_valid & self.invalid("v_tip", lim.v_tip_range_m_s)
        simple = {
            C.ESTOP: self.estop,
            C.PACKET_LOST: self.packet_lost,
            C.OVERRUN: self.overrun,
            C.PACKETS_LOST: self.window_count(self.packet_lost, lim.lost_window) > lim.max_lost,
            C.OVERRUNS: self.window_count(self.overrun, lim.overrun_window) > lim.max_overruns,
            C.THETA_M_INVALID: th_bad,
            C.THETA_M_STALE: ~th_bad & self.stale("theta_m", lim.theta_m_max_age_s),
            C.GAMMA_COUP_INVALID: ga_bad,
            C.GAMMA_COUP_STALE: ~ga_bad & self.stale("gamma_coup", lim.gamma_coup_max_age_s),
            C.V_TIP_INVALID: vt_bad,
            C.V_TIP_STALE: self.v_tip_valid & ~vt_bad & self.stale("v_tip", lim.v_tip_max_age_s),
        }
        if code in simple:
            return simple[code]
        if code == C.OUT_OF_ENVELOPE:  # the move: 0 -> MOVE_RAD from rest, aborted by a safe stop
            aborted = np.maximum.accumulate(self.reaction >= Reaction.SAFE_STOP)
            usable = ~th_bad & ~self.stale("theta_m", lim.theta_m_max_age_s)
            lo, hi = -lim.envelope_margin_rad, fm.MOVE_RAD + lim.envelope_margin_rad
            with np.errstate(invalid="ignore"):
                outside = (self.theta_m < lo) | (self.theta_m > hi)
            return usable & outside & ~np.concatenate([[False], aborted[:-1]])
        if code == C.MOTOR_STALL:
            return self.stall()
        raise AssertionError(f"no independent condition for {code!r}")

    def stall(self):
        """Stage-1 samples with abs(V_m) >= stall_V, stall_samples in a row (held samples skipped), theta flat."""
        lim, out = self.lim, np.zeros(self.now.size, bool)
        thetas = []
        for i, raw in enumerate(self.raw):
            if raw is None:
                if self.reaction[i] >= Reaction.SAFE_STOP:
                    thetas = []
                continue
            if self.policy_stage[i] == Stage.STAGE1 and raw.stage == Stage.STAGE1 and abs(raw.V_m) >= lim.stall_V:
                thetas.append(self.theta_m[i])
                last = thetas[-lim.stall_samples :]
                out[i] = len(last) == lim.stall_samples and max(last) - min(last) <= lim.stall_tol_rad
            else:
                thetas = []
        return out


def _first(mask, start):
    hits = np.flatnonzero(mask[start:])
    return int(hits[0]) + start if hits.size else None


def test_matrix_covers_every_fault_kind_in_every_stage(runs):
    names = {sc.name for sc in fm.SCENARIOS}
    for sensor in ("theta_m", "gamma_coup", "v_tip"):
        for kind in ("off", "stuck", "NaN", "garbage", "noise burst", "delayed 10", "intermittent", "offset", "drift"):
            assert f"{sensor} {kind}" in names
    assert {"V_m stuck", "V_p stuck", "V_m saturated at 0.3 V", "V_p saturated at 0.05 V"} <= names
    assert {(r.scenario.name, r.stage) for r in runs} == {(n, s) for n in names for s in POLICY_STAGES}


def test_no_non_finite_or_out_of_limit_value_reaches_an_actuator(runs):
    for run in runs:
        lim = run.limits
        for rec in run.records:
            for c in (rec.output.command, rec.applied):
                assert np.isfinite(c.V_m) and np.isfinite(c.V_p), (run.scenario.name, run.stage)
                assert isinstance(c.brake, bool)
            c = rec.output.command
            assert abs(c.V_m) <= lim.V_m_max and abs(c.V_p) <= lim.V_p_max


def test_actuator_commands_match_the_reported_reaction(runs):
    for run in runs:
        lim = run.limits
        prev = None
        for rec in run.records:
            out, c = rec.output, rec.output.command
            where = (run.scenario.name, run.stage, out)
            if out.reaction == Reaction.FAULT:
                assert (c.V_m, c.V_p, c.brake, c.stage) == (0.0, 0.0, True, Stage.FAULT), where
            elif out.reaction == Reaction.SAFE_STOP:
                assert (c.V_m, c.V_p, c.brake, c.stage) == (0.0, 0.0, True, Stage.IDLE), where
                assert out.controller_command is None
            elif out.reaction == Reaction.HOLD and out.controller_command is None:
                assert c == prev, where  # at a move's start or in the brake
            else:  # stepped (a HOLD on held readings)
                raw = out.controller_command
                assert raw is not None, where
                expected = (
                    float(np.clip(raw.V_m, -lim.V_m_max, lim.V_m_max)),
                    float(np.clip(raw.V_p, -lim.V_p_max, lim.V_p_max)),
                )
                assert (c.V_m, c.V_p, c.brake, c.stage) == (*expected, raw.brake, raw.stage), where
            prev = c


def test_documented_reaction_within_two_samples_of_the_condition(runs, traces):
    for run in runs:
        trace = traces[id(run)]
        for code in run.scenario.expected(run.stage):
            where = (run.scenario.name, run.stage, code.name)
            cond = _first(trace.condition(code), run.onset)
            assert cond is not None, f"{where}: the condition never held in the run"
            hits = [i for i in range(cond, min(cond + 3, len(run.records))) if trace.active[i] >> code & 1]
            assert hits, f"{where}: not detected within 2 samples of sample {cond - run.onset} after onset"
            det = hits[0]
            assert _first(np.array([a >> code & 1 for a in trace.active], bool), run.onset) >= cond, (
                f"{where}: reported before its condition held"
            )
            documented = POLICY[code][int(trace.policy_stage[det])]
            assert trace.reaction[det] >= documented, where


def test_nothing_worse_than_documented(runs, traces):
    for run in runs:
        trace = traces[id(run)]
        allowed = Reaction.TOLERATE
        for code in run.scenario.expected(run.stage):
            for stage in set(trace.policy_stage[run.onset :].tolist()):
                allowed = max(allowed, POLICY[code][stage])
        if allowed == Reaction.HOLD:
            allowed = Reaction.SAFE_STOP  # a hold that lasts is escalated
        worst = trace.reaction[run.onset :].max()
        assert worst <= allowed, (run.scenario.name, run.stage, Reaction(worst).name)
        assert trace.reaction[: run.onset].max() <= Reaction.TOLERATE  # the pre-roll is fault-free


def test_a_fault_stays_latched(runs, traces):
    for run in runs:
        reaction = traces[id(run)].reaction
        fault = np.flatnonzero(reaction == Reaction.FAULT)
        if fault.size:
            assert np.all(reaction[fault[0] :] == Reaction.FAULT), run.scenario.name


def test_hold_escalates_to_safe_stop_after_hold_max(runs, traces):
    for run in runs:
        reaction = traces[id(run)].reaction
        held = 0
        for r in reaction:
            if r == Reaction.HOLD:
                held += 1
                assert held <= run.limits.hold_max_samples, run.scenario.name
            else:
                held = 0


def test_switch_to_stage2_only_with_a_usable_vibrometer(runs, traces, nominal):
    for run in [*runs, *nominal.values()]:
        t = traces.get(id(run)) or Trace(run)
        usable = t.v_tip_valid & ~t.invalid("v_tip", t.lim.v_tip_range_m_s) & ~t.stale("v_tip", t.lim.v_tip_max_age_s)
        for i, c in enumerate(t.cmd):
            if t.policy_stage[i] == Stage.STAGE1 and c.stage == Stage.BRAKE:
                assert usable[i], (run.scenario.name, run.stage, i)
            if t.policy_stage[i] == Stage.BRAKE and c.stage == Stage.STAGE2:
                assert usable[i], (run.scenario.name, run.stage, i)
    late = Trace(nominal["late"])
    assert any(c.stage == Stage.BRAKE for c in late.cmd[late.run.onset :])  # nominally it switches in the horizon
    for run in runs:
        if (
            run.stage == Stage.STAGE1
            and run.scenario.name.split()[0] == "v_tip"
            and run.scenario.expected(Stage.STAGE1)
        ):
            assert not any(c.stage == Stage.BRAKE for c in traces[id(run)].cmd), run.scenario.name


def test_faults_of_unused_sensors_change_nothing(runs, nominal):
    """theta_m and gamma_coup are not used from the brake on, nor at rest: commands as without the fault."""
    for run in runs:
        sensor = run.scenario.name.split()[0]
        if sensor not in ("theta_m", "gamma_coup") or run.stage not in (Stage.IDLE, Stage.BRAKE, Stage.STAGE2):
            continue
        if (
            run.scenario.expected(run.stage)
            and max(POLICY[c][run.stage] for c in run.scenario.expected(run.stage)) > Reaction.TOLERATE
        ):
            continue
        ref = nominal[run.stage]
        n = len(run.records)
        got = [(r.output.command.V_m, r.output.command.V_p, r.output.command.brake) for r in run.records]
        want = [(r.output.command.V_m, r.output.command.V_p, r.output.command.brake) for r in ref.records[:n]]
        assert got == want, (run.scenario.name, run.stage)


def test_doc_tables_are_generated_from_these_definitions(runs):
    text = DOC.read_text()
    assert fm.policy_table() in text, "docs/faults.md is stale: run python docs/gen_faults.py"
    assert fm.matrix_table(runs) in text, "docs/faults.md is stale: run python docs/gen_faults.py"
