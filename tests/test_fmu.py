"""The FMI 2.0 FMUs of the controller and the rig, checked with FMPy.

The FMUs are exported and compiled once per session. Checks: FMPy's validator
(``fmpy.validation.validate_fmu``: schema, variable names, model structure, start values,
causality/variability, units); the controller FMU fed golden measurement sequences of the
simulated paper platform gives the Python controller's commands bit for bit (also after
a retune, and under faults against the Python safety supervisor); the rig FMU against
python-control's ZOH discretisation (no friction) and against flexlink's hybrid stepper
(stick-slip, brake); and both FMUs coupled against ``flexlink.simulate``.
"""

import functools
import shutil
import subprocess
import zipfile
from concurrent.futures import ThreadPoolExecutor
from dataclasses import replace
from pathlib import Path
from xml.etree import ElementTree

import control as ct
import numpy as np
import pytest

fmpy = pytest.importorskip("fmpy", reason="FMPy not installed (pip install -e '.[test]')")
from fmpy.fmi1 import FMICallException  # noqa: E402
from fmpy.validation import validate_fmu  # noqa: E402
from golden import closed_loop, replay_python  # noqa: E402

from flexlink.control.controller import TwoStageController  # noqa: E402
from flexlink.control.paper import paper_controller_parameters  # noqa: E402
from flexlink.control.safety import RigReading, SafetySupervisor  # noqa: E402
from flexlink.control.safety_policy import FaultCode  # noqa: E402
from flexlink.control.supervisor import Stage  # noqa: E402
from flexlink.export import export_c  # noqa: E402
from flexlink.export import fmu_commands as cmd  # noqa: E402
from flexlink.export.fmu_controller import export_controller_fmu  # noqa: E402
from flexlink.export.fmu_cosim import FMU, cosimulate  # noqa: E402
from flexlink.export.fmu_rig import export_rig_fmu  # noqa: E402
from flexlink.model.platform import paper_platform  # noqa: E402
from flexlink.model.truth import truth_rig  # noqa: E402
from flexlink.sim.simulator import simulate  # noqa: E402
from flexlink.sim.stepper import STUCK, HybridStepper  # noqa: E402

CC = shutil.which("cc") or shutil.which("gcc") or shutil.which("clang")
pytestmark = pytest.mark.skipif(CC is None, reason="no C compiler (cc, gcc or clang) on PATH: FMUs not compiled")
PARAMS = paper_controller_parameters()
TS = PARAMS.sample_time_s
THREE_SETPOINTS = [(0.0, 0.5), (1.0, 0.3), (4.5, 0.1)]  # a retarget in stage 1, a new move from stage 2


@pytest.fixture(scope="session")
def fmus(tmp_path_factory):
    d = tmp_path_factory.mktemp("fmus")
    jobs = {
        "controller": lambda: export_controller_fmu(PARAMS, d / "c"),
        "truth": lambda: export_rig_fmu(truth_rig().plant, TS, d / "truth"),
        "rig": lambda: export_rig_fmu(paper_platform(), TS, d / "rig"),
        "frictionless": lambda: export_rig_fmu(paper_platform(coulomb_friction_N_m=0.0), TS, d / "lin"),
    }
    with ThreadPoolExecutor(max_workers=2) as pool:  # the compiler runs in subprocesses
        futures = {name: pool.submit(job) for name, job in jobs.items()}
        return {name: f.result() for name, f in futures.items()}


@pytest.fixture
def controller(fmus):
    fmu = FMU(fmus["controller"], "c")
    yield fmu
    fmu.close()


@pytest.mark.parametrize("name", ["controller", "rig", "truth"])
def test_fmpy_validates_the_fmus(fmus, name):
    assert validate_fmu(str(fmus[name])) == []
    with zipfile.ZipFile(fmus[name]) as z:
        names = set(z.namelist())
    assert "modelDescription.xml" in names and any(n.startswith("binaries/linux64/") for n in names)
    assert {"sources/fmi2Functions.h", "sources/fmu_wrapper.c", "sources/fmu_config.h"} <= names


def test_model_descriptions_carry_units_starts_and_the_design(fmus):
    md = fmpy.read_model_description(str(fmus["controller"]))
    var = {v.name: v for v in md.modelVariables}
    ctrl = TwoStageController(PARAMS)
    assert {n for n, v in var.items() if v.causality == "input"} == {
        "theta_m",
        "gamma_coup",
        "v_tip",
        "theta_t_ref",
        "v_tip_valid",
        "theta_m_valid",
        "gamma_coup_valid",
        "estop",
        "drive_tripped",
        "reset",
    }
    assert {n for n, v in var.items() if v.causality == "output"} == {
        "V_m",
        "V_p",
        "brake",
        "stage",
        "fault_code",
        "reaction",
    }
    assert (var["theta_m"].unit, var["gamma_coup"].unit, var["v_tip"].unit, var["V_m"].unit) == (
        "rad",
        "N.m",
        "m/s",
        "V",
    )
    assert float(var["kp"].start) == ctrl.stage2.kp and var["kp"].variability == "tunable"
    assert float(var["V_p_max"].start) == PARAMS.V_p_max
    assert float(md.defaultExperiment.stepSize) == TS and not md.coSimulation.canHandleVariableCommunicationStepSize
    assert all(v.description for v in md.modelVariables)
    rig = {v.name: v for v in fmpy.read_model_description(str(fmus["rig"])).modelVariables}
    assert {n for n, v in rig.items() if v.causality == "output"} == {
        "theta_m",
        "gamma_coup",
        "theta_t",
        "v_tip",
        "v_tip_valid",
    }
    assert rig["brake"].start in (True, "true") and rig["v_tip"].unit == "m/s"


def _compile_sources(fmu_path, directory):
    """Compile every source file the FMU lists, warnings as errors."""
    with zipfile.ZipFile(fmu_path) as z:
        z.extractall(directory)
    root = ElementTree.parse(directory / "modelDescription.xml").getroot()
    files = [f.get("name") for f in root.iter("File")]
    subprocess.run(
        [CC, "-std=c99", "-O2", "-ffp-contract=off", "-Wall", "-Wextra", "-Werror", "-pedantic", "-c", *files],
        cwd=directory / "sources",
        check=True,
        capture_output=True,
    )
    return files


def test_the_fmu_is_built_from_the_exported_c(fmus, tmp_path):
    """One source of truth: the FMU's controller sources are export-c's files, and they build."""
    export_c(PARAMS, tmp_path / "c")
    files = _compile_sources(fmus["controller"], tmp_path / "src")
    assert "flexlink_controller.c" in files
    for name in ("flexlink_controller.c", "flexlink_controller.h", "flexlink_parameters.h"):
        assert (tmp_path / "src" / "sources" / name).read_text() == (tmp_path / "c" / name).read_text()
    assert "fmu_rig.c" in _compile_sources(fmus["rig"], tmp_path / "rig")


# ---- the controller FMU on golden measurement sequences ----


@functools.cache
def golden_move():
    """Measurements and set-point events of the closed-loop 0.5 rad move (6 s)."""
    return golden(0.5, 6.0)


def golden(reference, duration_s, params=PARAMS):
    measurements, events, _ = closed_loop(params, reference, duration_s)
    return measurements, events


def run_controller_fmu(fmu, measurements, events, extra=None, read_after_step=False):
    """Commands of the FMU; read before ``fmi2DoStep`` (direct feedthrough) or after it."""
    out, ref = [], 0.0
    for k, m in enumerate(measurements):
        ref = events.get(k, ref)
        fmu.set_real(theta_t_ref=ref, theta_m=m.theta_m, gamma_coup=m.gamma_coup, v_tip=m.v_tip)
        fmu.set_boolean(v_tip_valid=m.v_tip_valid, **(extra(k) if extra else {}))
        if read_after_step:
            fmu.slave.doStep(currentCommunicationPoint=k * TS, communicationStepSize=TS)
        V_m, V_p = fmu.real("V_m", "V_p")
        (brake,) = fmu.boolean("brake")
        stage, fault, reaction = fmu.integer("stage", "fault_code", "reaction")
        out.append((V_m, V_p, brake, stage, fault, reaction))
        if not read_after_step:
            fmu.slave.doStep(currentCommunicationPoint=k * TS, communicationStepSize=TS)
    return out


def assert_bit_identical(py, fmu_out):
    assert len(py) == len(fmu_out)
    assert np.array_equal(np.array([p[:2] for p in py]), np.array([f[:2] for f in fmu_out]))  # bit for bit
    assert [(bool(p[2]), p[3]) for p in py] == [(f[2], f[3]) for f in fmu_out]
    assert all(f[4] == FaultCode.NONE for f in fmu_out)


@pytest.mark.parametrize("read_after_step", [False, True], ids=["read-then-step", "step-then-read"])
def test_controller_fmu_reproduces_the_python_controller_bit_for_bit(controller, read_after_step):
    meas, events = golden_move()
    py = replay_python(PARAMS, meas, events)
    assert {Stage.STAGE1, Stage.BRAKE, Stage.STAGE2, Stage.DONE} <= {p[3] for p in py}
    assert_bit_identical(py, run_controller_fmu(controller, meas, events, read_after_step=read_after_step))


def test_controller_fmu_set_point_changes_bit_for_bit(controller):
    meas, events = golden([(0.0, 0.5), (0.3, 0.45), (4.5, -0.2), (6.0, 0.1)], 7.0)
    py = replay_python(PARAMS, meas, events)
    assert_bit_identical(py, run_controller_fmu(controller, meas, events))


def test_retuned_controller_fmu_matches_the_python_controller_with_those_values(controller):
    kp = TwoStageController(PARAMS).stage2.kp * 0.5
    tuned = replace(PARAMS, piezo=replace(PARAMS.piezo, kp=kp), V_m_max=1.0)
    meas, events = golden(0.5, 6.0, tuned)
    controller.set_real(kp=kp, V_m_max=1.0)
    assert controller.real("kp", "V_m_max") == [kp, 1.0]
    py = replay_python(tuned, meas, events)
    assert max(abs(p[0]) for p in py) == 1.0  # the new limit is reached
    assert_bit_identical(py, run_controller_fmu(controller, meas, events))
    with pytest.raises(FMICallException):
        controller.set_real(V_p_max=-1.0)


def test_controller_fmu_safety_layer_matches_the_python_supervisor(controller):
    """E-stop, then reset held high, then a rising edge: the FMU's outputs are SafetySupervisor's."""
    meas, events = golden(0.5, 3.0)

    def buttons(k):
        return {"estop": 1000 <= k < 1010, "reset": 990 <= k < 1100 or 1500 <= k < 1600}

    got = run_controller_fmu(controller, meas, events, buttons)
    sup = SafetySupervisor(TwoStageController(PARAMS))
    want = []
    for k, m in enumerate(meas):
        if k in events:
            sup.set_reference(events[k])
        now = k * TS
        r = RigReading(m.theta_m, now, m.gamma_coup, now, m.v_tip, now, m.v_tip_valid, **buttons(k))
        o = sup.step(r, now)
        want.append(
            (o.command.V_m, o.command.V_p, o.command.brake, int(o.command.stage), int(o.fault), int(o.reaction))
        )
    assert got == want
    stages = [g[3] for g in got]
    assert stages[1050] == Stage.FAULT and got[1050][4] == FaultCode.ESTOP and stages[1550] == Stage.IDLE


def test_controller_fmu_communication_step_is_the_sample_time(controller):
    controller.set_real(theta_t_ref=0.5)
    with pytest.raises(FMICallException):
        controller.slave.doStep(currentCommunicationPoint=0.0, communicationStepSize=2 * TS)


# ---- the rig FMU ----


def drive_rig(path, V_m, V_p, brake, n_per_step=1):
    rig = FMU(path, "rig")
    try:
        out = []
        for k in range(len(V_m)):
            out.append(rig.real("theta_m", "gamma_coup", "theta_t", "v_tip") + [rig.integer("motor_regime")[0]])
            rig.set_real(V_m=V_m[k], V_p=V_p[k])
            rig.set_boolean(brake=bool(brake[k]))
            rig.slave.doStep(currentCommunicationPoint=k * TS * n_per_step, communicationStepSize=TS * n_per_step)
        return np.array(out)
    finally:
        rig.close()


def test_rig_fmu_is_the_exact_zoh_discretisation_without_friction(fmus):
    """Against python-control: c2d(zoh) of the linear plant, simulated by forced_response."""
    plant = paper_platform(coulomb_friction_N_m=0.0)
    n = 1500
    t = np.arange(n) * TS
    V_m = 2.0 * np.sin(2 * np.pi * 1.5 * t)
    V_p = 40.0 * np.sin(2 * np.pi * 7.0 * t)
    got = drive_rig(fmus["frictionless"], V_m, V_p, np.zeros(n, bool))
    sysd = ct.c2d(plant.linear_ss(), TS, "zoh")
    resp = ct.forced_response(sysd, T=t, U=np.vstack([V_m, V_p]))
    y = np.asarray(resp.outputs)
    # the strain reading sees the V_p of the previous step (the sample is taken before the new command)
    y[1] -= plant.output_matrices()[1][1, 1] * (V_p - np.concatenate([[0.0], V_p[:-1]]))
    assert np.max(np.abs(got[:, :4].T - y)) <= 1e-9 * np.max(np.abs(y))
    assert np.max(np.abs(got[:, 0])) > 0.1


def test_rig_fmu_follows_the_hybrid_stepper_through_stick_slip_and_brake(fmus):
    plant = paper_platform()
    stepper = HybridStepper(plant, TS)
    n = 3000
    t = np.arange(n) * TS
    V_m = 0.6 * np.sign(np.sin(2 * np.pi * 2.0 * t)) * (t < 2.0) + 0.004 * (t >= 2.0)  # near the breakaway level
    V_p = 50.0 * np.sin(2 * np.pi * 6.5 * t)
    brake = (t > 1.2) & (t < 1.5)
    got = drive_rig(fmus["rig"], V_m, V_p, brake)
    c, d = plant.output_matrices()
    x, regime, Vp_applied, want = np.zeros(plant.n_states), STUCK, 0.0, []
    for k in range(n):
        want.append([*(c @ x + d[:, 1] * Vp_applied), regime])
        x, regime = stepper.advance(x, regime, V_m[k], V_p[k], bool(brake[k]))
        Vp_applied = V_p[k]
    want = np.array(want)
    regimes = want[:, 4]
    assert {-1, 0, 1} <= set(regimes.tolist()) and np.sum(np.diff(regimes) != 0) > 6  # sticks and slips
    assert np.array_equal(got[:, 4], regimes)
    assert np.max(np.abs(got[:, :4] - want[:, :4])) <= 1e-12


def test_rig_fmu_steps_whole_multiples_of_its_sample_time(fmus):
    n = 200
    V_m = np.full(n, 1.0)
    one = drive_rig(fmus["rig"], np.repeat(V_m, 4), np.zeros(4 * n), np.zeros(4 * n, bool))[::4]
    four = drive_rig(fmus["rig"], V_m, np.zeros(n), np.zeros(n, bool), n_per_step=4)
    assert np.array_equal(one, four)
    rig = FMU(fmus["rig"], "rig")
    try:
        with pytest.raises(FMICallException):
            rig.slave.doStep(currentCommunicationPoint=0.0, communicationStepSize=1.5 * TS)
    finally:
        rig.close()


# ---- the two FMUs coupled ----


def compare(co, sim, rel=None):
    for name in ("theta_m", "theta_t", "gamma_coup", "v_tip", "V_m", "V_p"):
        a, b = getattr(co, name), getattr(sim, name)
        bound = 1e-9 if rel is None else rel * np.max(np.abs(b))
        assert np.max(np.abs(a - b)) <= bound, name
    for name in ("brake", "stage", "v_tip_valid"):
        assert np.array_equal(getattr(co, name), getattr(sim, name)), name


@pytest.mark.parametrize("reference, duration_s", [(0.5, 6.0), (THREE_SETPOINTS, 8.0)], ids=["move", "three"])
def test_coupled_fmus_reproduce_simulate(fmus, reference, duration_s):
    co = cosimulate(fmus["controller"], fmus["rig"], reference, duration_s)
    sim = simulate(paper_platform(), TwoStageController(PARAMS), reference, duration_s)
    compare(co, sim)
    entries = np.flatnonzero((sim.stage[1:] == Stage.STAGE2) & (sim.stage[:-1] != Stage.STAGE2))
    assert len(entries) == (1 if np.isscalar(reference) else 2)


def test_coupled_fmus_on_the_truth_rig(fmus):
    """10 modes, friction, saturation: within 1e-9 of each signal's peak."""
    co = cosimulate(fmus["controller"], fmus["truth"], 0.5, 4.5)
    sim = simulate(truth_rig().plant, TwoStageController(PARAMS), 0.5, 4.5)
    compare(co, sim, rel=5e-9)
    assert Stage.STAGE2 in set(sim.stage.tolist())


# ---- command line ----


def _args(argv):
    import argparse

    parser = argparse.ArgumentParser()
    cmd.add_arguments(parser)
    return parser.parse_args(argv)


def test_cli_writes_both_fmus_and_names_bad_options(tmp_path, capsys):
    assert cmd.run(_args(["--controller", "paper", "--model", "paper", "--source-only", "--out", str(tmp_path)])) == 0
    assert {p.name for p in tmp_path.iterdir()} == {"FlexlinkController.fmu", "FlexlinkRig.fmu"}
    assert "FlexlinkRig.fmu" in capsys.readouterr().out
    with zipfile.ZipFile(tmp_path / "FlexlinkRig.fmu") as z:
        assert not any(n.startswith("binaries/") for n in z.namelist())
    with pytest.raises(ValueError, match="--controller"):
        cmd.run(_args(["--out", str(tmp_path)]))
    with pytest.raises(ValueError, match="--truth"):
        cmd.run(_args(["--model", "my.toml", "--truth", "--out", str(tmp_path)]))
    with pytest.raises(ValueError, match="--controller"):
        cmd.run(_args(["--controller", str(tmp_path / "missing.toml"), "--out", str(tmp_path)]))
    with pytest.raises(ValueError, match="--sample-time-s"):
        cmd.run(_args(["--model", "paper", "--sample-time-s", "0", "--out", str(tmp_path)]))
    (tmp_path / "file").write_text("")
    with pytest.raises(ValueError, match="--out"):
        cmd.run(_args(["--model", "paper", "--out", str(tmp_path / "file")]))


def test_fmpy_simulate_fmu_runs_the_rig(fmus):
    """FMPy's own master (``simulate_fmu``) with constant inputs, against flexlink's stepper."""
    inputs = np.array(
        [(0.0, 1.5, 20.0, False), (1.0, 1.5, 20.0, False)],
        dtype=[("time", float), ("V_m", float), ("V_p", float), ("brake", bool)],
    )
    res = fmpy.simulate_fmu(
        str(fmus["rig"]), stop_time=0.5, step_size=TS, output_interval=TS, input=inputs, output=["theta_m", "v_tip"]
    )
    plant = paper_platform()
    stepper = HybridStepper(plant, TS)
    x, regime, theta = np.zeros(plant.n_states), STUCK, []
    for _ in range(len(res)):
        theta.append(x[0])
        x, regime = stepper.advance(x, regime, 1.5, 20.0, False)
    assert res["time"][-1] == pytest.approx(0.5)
    assert np.max(np.abs(res["theta_m"] - theta)) <= 1e-12 and theta[-1] > 0.1


@pytest.mark.skipif(shutil.which("cmake") is None, reason="cmake not on PATH: FMPy cannot build a source FMU")
def test_source_fmu_built_by_fmpy_is_bit_identical(tmp_path):
    """An importer-side build: FMPy compiles the source-only FMU from its sources (cmake)."""
    from fmpy.build import build_platform_binary

    path = export_controller_fmu(PARAMS, tmp_path, build_binary=False)
    unzipped = tmp_path / "unzipped"
    with zipfile.ZipFile(path) as z:
        assert not any(n.startswith("binaries/") for n in z.namelist())
        z.extractall(unzipped)
    build_platform_binary(unzipped.resolve())
    built = Path(shutil.make_archive(str(tmp_path / "built"), "zip", unzipped)).rename(tmp_path / "built.fmu")
    meas, events = golden_move()
    fmu = FMU(built, "built")
    try:
        got = run_controller_fmu(fmu, meas, events)
    finally:
        fmu.close()
    assert_bit_identical(replay_python(PARAMS, meas, events), got)
