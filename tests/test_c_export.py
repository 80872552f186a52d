"""The exported C controller computes what the Python controller computes (issue 6, part 6).

The C files are compiled with the system compiler into a shared library and driven
through ctypes with golden vectors from the Python objects: closed-loop measurement
sequences of the simulated plant (a step through stage 1, the brake, stage 2 and done;
set-point changes under the paper and the guarded rule), chirps through both stages,
and fault scenarios through the safety supervisor. Outputs must agree within 1e-9.
"""

import ctypes
import math
import re
import shutil
import subprocess
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
from golden import closed_loop, replay_python

from flexlink.control.controller import Measurement, TwoStageController
from flexlink.control.paper import paper_controller_parameters
from flexlink.control.parameters import ReferenceProfile
from flexlink.control.safety import RigReading, SafetyConfig
from flexlink.control.supervisor import Stage
from flexlink.export import commands, export_c
from flexlink.runtime import fault_matrix as fm
from flexlink.runtime import faults as fl

CC = shutil.which("cc") or shutil.which("gcc") or shutil.which("clang")
pytestmark = pytest.mark.skipif(CC is None, reason="no C compiler (cc, gcc or clang) on PATH: C export not compiled")
CFLAGS = ["-std=c99", "-O2", "-ffp-contract=off", "-Wall", "-Wextra", "-Werror", "-pedantic"]
TOL = 1e-9

HARNESS = r"""
#include "flexlink_controller.h"
unsigned long harness_size(int which) {
    switch (which) {
    case 0: return sizeof(flexlink_reading);
    case 1: return sizeof(flexlink_output);
    case 2: return sizeof(flexlink_measurement);
    case 3: return sizeof(flexlink_command);
    }
    return 0;
}
"""


class CMeasurement(ctypes.Structure):
    _fields_ = [
        ("theta_m", ctypes.c_double),
        ("gamma_coup", ctypes.c_double),
        ("v_tip", ctypes.c_double),
        ("v_tip_valid", ctypes.c_int),
    ]


class CCommand(ctypes.Structure):
    _fields_ = [("V_m", ctypes.c_double), ("V_p", ctypes.c_double), ("brake", ctypes.c_int), ("stage", ctypes.c_int)]


class CReading(ctypes.Structure):
    _fields_ = [
        (n, ctypes.c_double) for n in ("theta_m", "theta_m_t_s", "gamma_coup", "gamma_coup_t_s", "v_tip", "v_tip_t_s")
    ] + [
        (n, ctypes.c_int)
        for n in (
            "v_tip_valid",
            "theta_m_valid",
            "gamma_coup_valid",
            "estop",
            "drive_tripped",
            "packet_lost",
            "overrun",
            "reset",
        )
    ]


class COutput(ctypes.Structure):
    _fields_ = [
        ("command", CCommand),
        ("fault", ctypes.c_int),
        ("reaction", ctypes.c_int),
        ("active", ctypes.c_ulong),
        ("policy_stage", ctypes.c_int),
        ("stepped", ctypes.c_int),
    ]


class CLib:
    """The exported controller compiled into a shared library."""

    def __init__(self, directory: Path):
        (directory / "harness.c").write_text(HARNESS)
        lib = directory / "libflexlink.so"
        subprocess.run(
            [CC, *CFLAGS, "-shared", "-fPIC", "flexlink_controller.c", "harness.c", "-o", str(lib)],
            cwd=directory,
            check=True,
            capture_output=True,
            text=True,
        )
        self.dir = directory
        self.lib = ctypes.CDLL(str(lib))
        for name in ("flexlink_state_size", "flexlink_controller_state_size", "harness_size"):
            getattr(self.lib, name).restype = ctypes.c_ulong
        self.lib.flexlink_set_reference.argtypes = [ctypes.c_void_p, ctypes.c_double]
        self.lib.flexlink_controller_set_reference.argtypes = [ctypes.c_void_p, ctypes.c_double]
        self.lib.flexlink_step.argtypes = [
            ctypes.c_void_p,
            ctypes.POINTER(CReading),
            ctypes.c_double,
            ctypes.POINTER(COutput),
        ]
        self.lib.flexlink_controller_step.argtypes = [
            ctypes.c_void_p,
            ctypes.POINTER(CMeasurement),
            ctypes.c_int,
            ctypes.POINTER(CCommand),
        ]

    def controller(self):
        state = ctypes.create_string_buffer(self.lib.flexlink_controller_state_size())
        self.lib.flexlink_controller_init(state)
        return state

    def safety(self):
        state = ctypes.create_string_buffer(self.lib.flexlink_state_size())
        self.lib.flexlink_init(state)
        return state


def _build(tmp_path_factory, name, params, config=None, stage2_enabled=True) -> CLib:
    directory = tmp_path_factory.mktemp(name)
    export_c(params, directory, config, stage2_enabled=stage2_enabled)
    return CLib(directory)


PAPER_RULE = replace(
    paper_controller_parameters(), switching=replace(paper_controller_parameters().switching, rule="paper")
)
SMALL_WINDOWS = SafetyConfig(
    hold_max_s=0.002,
    lost_window_s=0.02,
    max_lost=3,
    overrun_window_s=0.05,
    max_overruns=2,
    saturation_s=0.05,
    stall_s=0.02,
    envelope_margin_rad=0.05,
)


@pytest.fixture(scope="module")
def lib_matrix(tmp_path_factory):
    return _build(tmp_path_factory, "matrix", fm.matrix_controller_parameters())


@pytest.fixture(scope="module")
def lib_paper_rule(tmp_path_factory):
    return _build(tmp_path_factory, "paper_rule", PAPER_RULE, SMALL_WINDOWS)


@pytest.fixture(scope="module")
def lib_no_stage2(tmp_path_factory):
    return _build(tmp_path_factory, "no_stage2", paper_controller_parameters(), stage2_enabled=False)


# ---- golden vectors of the bare controller ----


def replay_c(clib, measurements, events):
    state, cmd, cm = clib.controller(), CCommand(), CMeasurement()
    out = []
    for k, m in enumerate(measurements):
        if k in events:
            assert clib.lib.flexlink_controller_set_reference(state, events[k]) == 0
        cm.theta_m, cm.gamma_coup, cm.v_tip, cm.v_tip_valid = m.theta_m, m.gamma_coup, m.v_tip, int(m.v_tip_valid)
        clib.lib.flexlink_controller_step(state, ctypes.byref(cm), 1, ctypes.byref(cmd))
        out.append((cmd.V_m, cmd.V_p, bool(cmd.brake), cmd.stage))
    return out


def assert_same_commands(py, c):
    assert len(py) == len(c)
    V = np.array([[p.V_m, p.V_p] for p in py])
    Vc = np.array([[x[0], x[1]] for x in c])
    assert np.max(np.abs(V - Vc)) <= TOL
    assert [(p.brake, int(p.stage)) for p in py] == [(x[2], x[3]) for x in c]


def test_step_through_both_stages(lib_matrix):
    params = fm.matrix_controller_parameters()
    meas, events, res = closed_loop(params, 0.5, 6.0)
    py = replay_python(params, meas, events)
    assert np.array_equal([p.V_m for p in py], res.V_m)  # the replay is the closed loop's controller
    assert {Stage.STAGE1, Stage.BRAKE, Stage.STAGE2, Stage.DONE} <= {p.stage for p in py}
    assert_same_commands(py, replay_c(lib_matrix, meas, events))


def test_setpoint_changes_paper_rule(lib_paper_rule):
    ref = [(0.0, 0.5), (0.3, 0.45), (1.5, -0.2), (4.0, 0.1), (4.0005, 0.1)]
    meas, events, _ = closed_loop(PAPER_RULE, ref, 8.0)
    py = replay_python(PAPER_RULE, meas, events)
    stages = [p.stage for p in py]
    assert sum(1 for a, b in zip(stages, stages[1:]) if b == Stage.BRAKE and a != Stage.BRAKE) >= 2
    assert_same_commands(py, replay_c(lib_paper_rule, meas, events))


def test_setpoint_changes_guarded_rule_without_stage2(lib_no_stage2):
    params = paper_controller_parameters()
    ref = [(0.0, 0.5), (0.2, 0.4), (5.0, 0.0)]
    meas, events, _ = closed_loop(params, ref, 9.0, stage2_enabled=False)
    py = replay_python(params, meas, events, stage2_enabled=False)
    assert Stage.STAGE2 not in {p.stage for p in py} and Stage.DONE in {p.stage for p in py}
    assert_same_commands(py, replay_c(lib_no_stage2, meas, events))


PROFILED = replace(paper_controller_parameters(), reference=ReferenceProfile(0.4175))


@pytest.fixture(scope="module")
def lib_profiled(tmp_path_factory):
    return _build(tmp_path_factory, "profiled", PROFILED)


def test_reference_profile_and_retargets_match_python(lib_profiled):
    # a retarget in the middle of the profile, a new move after the switch, one at rest
    ref = [(0.0, 0.5), (0.2, 0.3), (5.0, -0.2), (5.1, -0.2), (9.0, 0.1)]
    meas, events, res = closed_loop(PROFILED, ref, 12.0)
    py = replay_python(PROFILED, meas, events)
    assert np.array_equal([p.V_m for p in py], res.V_m)
    assert sum(1 for a, b in zip(py, py[1:]) if b.stage == Stage.BRAKE and a.stage != Stage.BRAKE) >= 2
    c = replay_c(lib_profiled, meas, events)
    assert [p.V_m for p in py] == [x[0] for x in c]  # bit for bit
    assert_same_commands(py, c)


def _chirp(n, f0, f1, ts):
    t = np.arange(n) * ts
    return np.sin(2 * np.pi * (f0 * t + (f1 - f0) * t**2 / (2 * t[-1])))


def test_chirps_through_stage1_and_stage2(lib_matrix):
    params = fm.matrix_controller_parameters()
    ts = params.sample_time_s
    n = 3000
    ramp = np.linspace(0.0, 0.2, n)
    stage1 = [
        Measurement(float(r + 0.005 * c), float(0.05 * g), 0.0, False)
        for r, c, g in zip(ramp, _chirp(n, 0.5, 100.0, ts), _chirp(n, 100.0, 0.5, ts))
    ]
    py = replay_python(params, stage1, {0: 0.2})
    assert all(p.stage == Stage.STAGE1 for p in py) and max(abs(p.V_m) for p in py) > 0.1
    assert_same_commands(py, replay_c(lib_matrix, stage1, {0: 0.2}))
    # stage 2: the closed loop up to the switch, then a tip-speed chirp 1 -> 150 Hz and rest
    meas, events, res = closed_loop(params, 0.5, 6.0)
    k2 = int(np.flatnonzero(res.stage == Stage.STAGE2)[0])
    chirp = [Measurement(meas[k2].theta_m, 0.0, float(0.02 * c), True) for c in _chirp(2000, 1.0, 150.0, ts)]
    rest = [Measurement(meas[k2].theta_m, 0.0, 0.0, True)] * 1000
    seq = meas[:k2] + chirp + rest
    py = replay_python(params, seq, events)
    assert max(abs(p.V_p) for p in py[k2:]) > 0.1 and py[-1].stage == Stage.DONE
    assert_same_commands(py, replay_c(lib_matrix, seq, events))


def test_non_finite_set_point_is_refused(lib_matrix):
    state = lib_matrix.controller()
    assert lib_matrix.lib.flexlink_controller_set_reference(state, math.nan) == -1
    assert lib_matrix.lib.flexlink_controller_set_reference(state, math.inf) == -1
    with pytest.raises(ValueError):
        TwoStageController(paper_controller_parameters()).set_reference(math.nan)


# ---- golden vectors of the safety supervisor ----


def safety_run(loop, faults, setpoints, n):
    """Closed loop with ``faults``; returns readings, now_s, set-point events and the Python outputs."""
    loop.injector = fl.FaultInjector(faults)
    events, recs = {}, []
    for k in range(n):
        if k in setpoints:
            loop.set_reference(setpoints[k])
            events[k] = setpoints[k]
        recs.append(loop.step())
    return recs, events


def compare_safety(clib, recs, events):
    state, cr, out = clib.safety(), CReading(), COutput()
    worst = 0.0
    for k, rec in enumerate(recs):
        if k in events:
            clib.lib.flexlink_set_reference(state, events[k])
        r = rec.reading
        for name in RigReading._fields:
            value = getattr(r, name)
            setattr(cr, name, int(value) if isinstance(value, bool) else value)
        clib.lib.flexlink_step(state, ctypes.byref(cr), rec.now_s, ctypes.byref(out))
        py = rec.output
        c = out.command
        worst = max(worst, abs(c.V_m - py.command.V_m), abs(c.V_p - py.command.V_p))
        got = (bool(c.brake), c.stage, out.fault, out.reaction, out.active, out.policy_stage, bool(out.stepped))
        want = (
            py.command.brake,
            int(py.command.stage),
            int(py.fault),
            int(py.reaction),
            py.active,
            int(py.policy_stage),
            py.controller_command is not None,
        )
        assert got == want, (k, got, want)
        assert math.isfinite(c.V_m) and math.isfinite(c.V_p)
    assert worst <= TOL


@pytest.mark.parametrize("index", range(len(fm.SCENARIOS)), ids=[s.name for s in fm.SCENARIOS])
def test_every_matrix_fault_from_stage1(lib_matrix, index):
    loop = fm.new_loop()
    sc = fm.SCENARIOS[index]
    recs, events = safety_run(loop, sc.make(20, loop.sample_time_s), {0: fm.MOVE_RAD}, 320)
    compare_safety(lib_matrix, recs, events)


def test_a_whole_move_with_transient_faults_estop_and_reset(lib_matrix):
    loop = fm.new_loop()
    faults = [
        fl.NotANumber(sensor="theta_m", start=100, stop=103),
        fl.PacketLoss(start=500, stop=503),
        fl.Overrun(start=700, stop=701),
        fl.Garbage(sensor="gamma_coup", start=900, stop=902, seed=5),
        fl.Intermittent(sensor="v_tip", start=3200, stop=3500, probability=0.3, seed=6),
        fl.NotANumber(sensor="v_tip", start=3600, stop=3602),
        fl.ResetButton(start=5990, stop=6100),  # held high before the e-stop: must not re-arm
        fl.EStop(start=6000, stop=6010),
        fl.ResetButton(start=6200, stop=6300),  # rising edge: re-arms
        fl.NoiseBurst(sensor="theta_m", start=6500, stop=6600, sigma=1e-4, seed=7),
    ]
    recs, events = safety_run(loop, faults, {0: 0.5, 6400: 0.2}, 11000)
    stages = [r.output.command.stage for r in recs]
    assert Stage.STAGE2 in stages[:6000] and Stage.FAULT in stages and stages[6150] == Stage.FAULT
    assert stages[6250] == Stage.IDLE and Stage.STAGE1 in stages[6400:]
    compare_safety(lib_matrix, recs, events)


def test_paper_rule_refused_switch_and_small_windows(lib_paper_rule):
    plant, _, stepper = fm._rig()
    loop = fm.SimLoop(plant, PAPER_RULE, SMALL_WINDOWS, stepper)
    faults = [
        fl.Off(sensor="v_tip", start=300, stop=1500),  # around the paper rule's early switch
        fl.PacketLoss(start=2000, stop=2002),
        fl.Overrun(start=2500, stop=2503),
    ]
    recs, events = safety_run(loop, faults, {0: 0.5, 2600: 0.3}, 4000)
    assert any(r.output.command.stage == Stage.FAULT for r in recs)
    compare_safety(lib_paper_rule, recs, events)
    loop = fm.SimLoop(plant, PAPER_RULE, SMALL_WINDOWS, stepper)
    recs, events = safety_run(loop, [fl.ActuatorStuck(channel="brake", start=50, value=True)], {0: 0.5}, 200)
    assert any(r.output.fault.name == "MOTOR_STALL" for r in recs)
    compare_safety(lib_paper_rule, recs, events)


# ---- the C code itself ----


def test_struct_layouts_match(lib_matrix):
    sizes = [lib_matrix.lib.harness_size(i) for i in range(4)]
    assert sizes == [ctypes.sizeof(t) for t in (CReading, COutput, CMeasurement, CCommand)]


def test_no_allocation_and_no_libm_beyond_fabs(lib_matrix):
    source = (lib_matrix.dir / "flexlink_controller.c").read_text()
    code = re.sub(r"/\*.*?\*/", "", source, flags=re.S)
    assert not re.search(r"\b(malloc|calloc|realloc|free|alloca)\s*\(", code)
    libm = {
        "sqrt",
        "sin",
        "cos",
        "exp",
        "log",
        "pow",
        "floor",
        "ceil",
        "fmod",
        "round",
        "isfinite",
        "isnan",
        "isinf",
        "fmax",
        "fmin",
        "tan",
        "atan",
        "atan2",
        "hypot",
    }
    called = set(re.findall(r"\b([a-z_][a-z0-9_]*)\s*\(", code))
    assert not (called & libm)
    assert re.findall(r"#include\s*<([^>]+)>", code) == ["math.h"]
    nm = shutil.which("nm")
    if nm:
        obj = lib_matrix.dir / "fc.o"
        subprocess.run([CC, *CFLAGS, "-c", "flexlink_controller.c", "-o", str(obj)], cwd=lib_matrix.dir, check=True)
        undefined = subprocess.run([nm, "-u", str(obj)], capture_output=True, text=True, check=True).stdout.split()
        assert {u for u in undefined if u != "U"} <= {"fabs"}


def test_coefficients_are_exact_doubles(lib_matrix):
    source = (lib_matrix.dir / "flexlink_parameters.h").read_text()
    ctrl = TwoStageController(fm.matrix_controller_parameters())
    c1 = re.search(r"#define FLEXLINK_C1 \{([^}]*)\}", source).group(1)
    assert [float(x.strip(" ()")) for x in c1.split(",")] == [
        ctrl.stage1.c1.b0,
        ctrl.stage1.c1.b1,
        ctrl.stage1.c1.b2,
        ctrl.stage1.c1.a1,
        ctrl.stage1.c1.a2,
    ]


def test_cli_export(tmp_path, capsys):
    import argparse

    parser = argparse.ArgumentParser()
    commands.add_arguments(parser)
    assert commands.run(parser.parse_args(["--out", str(tmp_path / "c")])) == 0
    assert {p.name for p in (tmp_path / "c").iterdir()} == {
        "flexlink_controller.h",
        "flexlink_controller.c",
        "flexlink_parameters.h",
        "README.md",
    }
    assert "flexlink_controller.c" in capsys.readouterr().out
    with pytest.raises(ValueError, match="--controller"):
        commands.run(parser.parse_args(["--controller", str(tmp_path / "missing.toml"), "--out", str(tmp_path)]))
    (tmp_path / "file").write_text("")
    with pytest.raises(ValueError, match="--out"):
        commands.run(parser.parse_args(["--out", str(tmp_path / "file")]))


def test_cli_export_from_a_controller_file(tmp_path):
    controller_file = pytest.importorskip("flexlink.config.controller_file")
    import argparse

    controller_file.save_controller_parameters(PAPER_RULE, tmp_path / "c.toml")
    parser = argparse.ArgumentParser()
    commands.add_arguments(parser)
    assert (
        commands.run(parser.parse_args(["--controller", str(tmp_path / "c.toml"), "--out", str(tmp_path / "o")])) == 0
    )
    assert "#define FLEXLINK_GUARDED 0" in (tmp_path / "o" / "flexlink_parameters.h").read_text()
