"""The rig-side loop from the exported C controller, compiled at start and loaded with ctypes.

``compile_c_rig_loop`` writes the controller and its safety supervisor with
``flexlink.export.c_export.export_c`` into a temporary directory, compiles them with
the system compiler (``cc``, ``gcc`` or ``clang``) into a shared library and loads it.
Before it is used, a self-check steps the C loop and the Python ``RigLoop`` side by
side over a closed-loop move of the emulated plant; any difference beyond 1e-9 (or a
failed compilation) raises ``RuntimeError`` with the reason, and the caller falls back
to the Python loop. ``flexlink emulate`` prints which one runs.
"""

from __future__ import annotations

import ctypes
import shutil
import subprocess
import tempfile
from collections.abc import Callable
from pathlib import Path

from flexlink.control.controller import Measurement
from flexlink.control.parameters import ControllerParameters
from flexlink.control.safety import SafetyConfig
from flexlink.control.supervisor import Stage
from flexlink.model.plant import FlexibleLinkPlant
from flexlink.runtime.adapters import CycleOutput
from flexlink.runtime.rig_loop import RigLoop

CFLAGS = ["-std=c99", "-O2", "-ffp-contract=off", "-shared", "-fPIC"]
SELF_CHECK_SAMPLES = 4000
TOL = 1e-9


class _Reading(ctypes.Structure):
    _fields_ = [
        (n, ctypes.c_double) for n in ("theta_m", "theta_m_t_s", "gamma_coup", "gamma_coup_t_s", "v_tip", "v_tip_t_s")
    ] + [
        (n, ctypes.c_int)
        for n in ("v_tip_valid", "theta_m_valid", "gamma_coup_valid", "estop", "drive_tripped", "packet_lost",
                  "overrun", "reset")
    ]  # fmt: skip


class _Command(ctypes.Structure):
    _fields_ = [("V_m", ctypes.c_double), ("V_p", ctypes.c_double), ("brake", ctypes.c_int), ("stage", ctypes.c_int)]


class _Output(ctypes.Structure):
    _fields_ = [
        ("command", _Command),
        ("fault", ctypes.c_int),
        ("reaction", ctypes.c_int),
        ("active", ctypes.c_ulong),
        ("policy_stage", ctypes.c_int),
        ("stepped", ctypes.c_int),
    ]


class CRigLoop:
    """One session's C controller and safety supervisor (same interface as ``RigLoop``)."""

    fault_stage = int(Stage.FAULT)

    def __init__(self, lib: ctypes.CDLL, name: str) -> None:
        self.lib = lib
        self.name = name
        self.state = ctypes.create_string_buffer(lib.flexlink_state_size())
        self.reading = _Reading()
        self.output = _Output()
        self._reading_p = ctypes.byref(self.reading)
        self._output_p = ctypes.byref(self.output)
        lib.flexlink_init(self.state)

    def reset(self) -> None:
        self.lib.flexlink_init(self.state)

    def set_reference(self, theta_t_ref_rad: float) -> None:
        self.lib.flexlink_set_reference(self.state, float(theta_t_ref_rad))

    def step(self, m: Measurement, t_s: float) -> CycleOutput:
        r = self.reading
        r.theta_m, r.gamma_coup, r.v_tip = m.theta_m, m.gamma_coup, m.v_tip
        r.theta_m_t_s = r.gamma_coup_t_s = r.v_tip_t_s = t_s
        r.v_tip_valid = int(bool(m.v_tip_valid))
        r.theta_m_valid = r.gamma_coup_valid = 1
        self.lib.flexlink_step(self.state, self._reading_p, t_s, self._output_p)
        o = self.output
        c = o.command
        return CycleOutput(c.V_m, c.V_p, bool(c.brake), c.stage, o.fault, o.reaction)


def _compiler() -> str:
    cc = shutil.which("cc") or shutil.which("gcc") or shutil.which("clang")
    if cc is None:
        raise RuntimeError("no C compiler (cc, gcc or clang) on PATH")
    return cc


def _load(params: ControllerParameters, config: SafetyConfig | None, directory: Path) -> ctypes.CDLL:
    from flexlink.export.c_export import export_c

    files = export_c(params, directory, config)
    lib_path = directory / "libflexlink_rig.so"
    done = subprocess.run(
        [_compiler(), *CFLAGS, files.source.name, "-o", str(lib_path)],
        cwd=directory, capture_output=True, text=True, check=False,
    )  # fmt: skip
    if done.returncode != 0:
        raise RuntimeError(f"the exported C did not compile: {done.stderr.strip().splitlines()[-1:]}")
    lib = ctypes.CDLL(str(lib_path))
    lib.flexlink_state_size.restype = ctypes.c_ulong
    lib.flexlink_set_reference.argtypes = [ctypes.c_void_p, ctypes.c_double]
    lib.flexlink_step.argtypes = [ctypes.c_void_p, ctypes.POINTER(_Reading), ctypes.c_double, ctypes.POINTER(_Output)]
    return lib


def _self_check(lib: ctypes.CDLL, params: ControllerParameters, config: SafetyConfig | None,
                plant: FlexibleLinkPlant) -> None:  # fmt: skip
    from flexlink.runtime.plant import RigPlant

    c_loop, py_loop = CRigLoop(lib, "check"), RigLoop(params, config)
    rp = RigPlant(plant, params.sample_time_s)
    rp.aim_rad = 0.3
    c_loop.set_reference(0.3)
    py_loop.set_reference(0.3)
    for k in range(SELF_CHECK_SAMPLES):
        m = rp.measure()
        t = k * params.sample_time_s
        a, b = c_loop.step(m, t), py_loop.step(m, t)
        if (
            (a.stage, a.fault, a.brake) != (b.stage, b.fault, b.brake)
            or abs(a.V_m - b.V_m) > TOL
            or abs(a.V_p - b.V_p) > TOL
        ):
            raise RuntimeError(f"the compiled C loop differs from the Python loop at sample {k}: {a} vs {b}")
        rp.advance(b.V_m, b.V_p, b.brake)


def compile_c_rig_loop(
    params: ControllerParameters, config: SafetyConfig | None, name: str, plant: FlexibleLinkPlant
) -> Callable[[], CRigLoop]:
    """A factory of ``CRigLoop`` sessions, or ``RuntimeError`` saying why the C loop cannot run."""
    directory = Path(tempfile.mkdtemp(prefix="flexlink-rig-"))
    try:
        lib = _load(params, config, directory)
        _self_check(lib, params, config, plant)
    finally:
        shutil.rmtree(directory, ignore_errors=True)  # the loaded library stays mapped
    return lambda: CRigLoop(lib, name)
