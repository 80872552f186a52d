"""Baselines of ``bench/run.py``: python-control's ``input_output_response`` and a plain C loop.

Both run the same 10 s paper maneuver as the compiled kernel, so their times are
comparable in one run.
"""

from __future__ import annotations

import json
import shutil
import subprocess
import tempfile
import time
from pathlib import Path

import numpy as np

from flexlink.control.controller import Measurement
from flexlink.control.paper import paper_controller
from flexlink.model.platform import paper_platform
from flexlink.sim import kernel as K
from flexlink.sim.batch import compile_case, simulate_compiled
from flexlink.sim.metrics import RESIDUAL_WINDOW_S, SETTLING_TOL_RAD

HERE = Path(__file__).resolve().parent
STEP_RAD = 0.5
DURATION_S = 10.0
METRICS = ("switch_time_s", "settling_time_s", "residual_v_tip_m_s", "final_error_rad", "peak_V_m", "peak_V_p")


def bench_python_control(horizon_s: float) -> dict:
    """The loop as a python-control user writes it: ``input_output_response`` once per sample.

    python-control cannot interconnect a continuous plant with a discrete (dt = Ts)
    controller (incompatible timebases), so the sampled-data loop is a hand loop: the
    rig is a continuous ``NonlinearIOSystem`` with inputs (V_m, V_p, brake), Coulomb
    friction smoothed as ``Gamma_c tanh(omega_m / 1e-3 rad/s)`` (exact stick-slip, and
    static > Coulomb friction, are not expressible as an ODE right-hand side), the motor
    locked while braked; the controller is flexlink's pure-Python ``step``.
    """
    import control as ct

    plant = paper_platform()
    controller = paper_controller()
    a_slip, b_slip = plant.matrices(locked=False)
    a_lock, b_lock = plant.matrices(locked=True)
    c_out, d_out = plant.output_matrices()
    fc = plant.motor.coulomb_friction_N_m
    vm_max, vp_max = plant.motor.V_m_max, plant.V_p_max
    omega_smooth = 1e-3

    def rig_rhs(t, x, u, params):
        V_m = min(max(u[0], -vm_max), vm_max)
        V_p = min(max(u[1], -vp_max), vp_max)
        if u[2] > 0.5:
            return a_lock @ x + b_lock @ np.array([V_m, V_p, 0.0])
        return a_slip @ x + b_slip @ np.array([V_m, V_p, fc * np.tanh(x[1] / omega_smooth)])

    def rig_out(t, x, u, params):
        return c_out @ x + d_out @ u[:2]

    rig = ct.nlsys(rig_rhs, rig_out, inputs=["V_m", "V_p", "brake"], outputs=4, states=plant.n_states, name="rig")
    ts = controller.sample_time_s
    n = round(horizon_s / ts) + 1
    x = np.zeros(plant.n_states)
    V_p_applied = 0.0
    theta_t_log = np.zeros(n)
    controller.set_reference(STEP_RAD)
    t0 = time.perf_counter()
    for k in range(n):
        theta_m, gamma_coup, theta_t, v_tip = c_out @ x + d_out[:, 1] * V_p_applied
        ok = abs(theta_t - STEP_RAD) <= plant.vibrometer_window_rad
        cmd = controller.step(Measurement(theta_m, gamma_coup, v_tip if ok else 0.0, ok))
        theta_t_log[k] = theta_t
        if cmd.brake:
            x[1] = 0.0
        u = np.array([[cmd.V_m] * 2, [cmd.V_p] * 2, [float(cmd.brake)] * 2])
        x = ct.input_output_response(rig, [k * ts, (k + 1) * ts], u, x).states[:, -1]
        V_p_applied = cmd.V_p
    wall = time.perf_counter() - t0
    kernel = simulate_compiled(plant, paper_controller(), STEP_RAD, horizon_s)
    return {
        "horizon_s": horizon_s,
        "wall_s": wall,
        "scaled_to_10s_s": wall * DURATION_S / horizon_s,
        "max_abs_theta_t_diff_vs_kernel_rad": float(np.max(np.abs(theta_t_log - kernel.theta_t))),
        "formulation": "hand loop, input_output_response per sample (RK45 defaults), tanh friction 1e-3 rad/s",
    }


# ----------------------------------------------------------------------------- 3. C


def _c_array(name: str, values: np.ndarray) -> str:
    dims = "".join(f"[{d}]" for d in values.shape)

    def body(a: np.ndarray) -> str:
        if a.ndim == 1:
            return "{" + ", ".join(float(v).hex() for v in a) + "}"
        return "{" + ",\n".join(body(s) for s in a) + "}"

    return f"static const double {name}{dims} = {body(values)};\n"


def c_source(repeats: int, plant=None, controller=None, duration_s: float = DURATION_S) -> str:
    """``c_loop.c`` with the numbers of one maneuver filled in (default: the paper's, 0.5 rad, 10 s)."""
    plant = paper_platform() if plant is None else plant
    controller = paper_controller() if controller is None else controller
    case = compile_case(plant, controller, STEP_RAD, duration_s)
    phis_t, gams, c_out, d_vp, coupling, plant_f = case.plant
    phis = np.ascontiguousarray(phis_t.transpose(0, 1, 3, 2))  # the kernel keeps Phi transposed; C uses rows
    sos, ctrl_f, ctrl_i = case.ctrl
    sp_t, sp_v = case.schedule
    ints = {
        "N_STATES": plant.n_states,
        "N_MODES": plant.link.n_modes,
        "LEVELS": phis.shape[1] - 1,
        "N_FILTERS": int(ctrl_i[K.K_NF]),
        "WIN_N": int(ctrl_i[K.K_N]),
        "N_SAMPLES": case.n_samples,
        "N_SP": sp_t.shape[0],
        "REPEATS": repeats,
        "FRICTIONLESS": int(plant_f[K.P_FC] == 0.0 and plant_f[K.P_FS] == 0.0),
        "GUARDED": int(ctrl_i[K.K_GUARDED]),
        "HOLD": int(ctrl_i[K.K_HOLD]),
        "BRAKE_N": int(ctrl_i[K.K_BRAKE]),
        "DONE_HOLD": int(ctrl_i[K.K_DONE_HOLD]),
        "TIMEOUT": int(ctrl_i[K.K_TIMEOUT]),
        "STAGE2_ON": int(ctrl_i[K.K_STAGE2]),
    }
    doubles = {
        "NKM": plant_f[K.P_NKM],
        "HUB_PEA": plant_f[K.P_HUB_PEA],
        "FC": plant_f[K.P_FC],
        "FS": plant_f[K.P_FS],
        "VM_MAX_PLANT": plant_f[K.P_VM_MAX],
        "VP_MAX_PLANT": plant_f[K.P_VP_MAX],
        "WINDOW_RAD": plant_f[K.P_WINDOW],
        "DECOUPLING": ctrl_f[K.C_DECOUPLING],
        "KP": ctrl_f[K.C_KP],
        "VM_MAX": ctrl_f[K.C_VM_MAX],
        "VP_MAX": ctrl_f[K.C_VP_MAX],
        "MU_N": ctrl_f[K.C_MU_N],
        "POS_TOL": ctrl_f[K.C_POS_TOL],
        "DONE_V": ctrl_f[K.C_DONE_V],
        "TS": ctrl_f[K.C_TS],
        "SETTLING_TOL": SETTLING_TOL_RAD,
        "RESIDUAL_WINDOW": RESIDUAL_WINDOW_S,
    }
    lines = [f"#define {k} {v}\n" for k, v in ints.items()]
    lines += [f"static const double {k} = {float(v).hex()};\n" for k, v in doubles.items()]
    for name, arr in (
        ("PHI", phis),
        ("GAM", gams),
        ("C_OUT", c_out),
        ("D_VP", d_vp),
        ("COUPLING", coupling),
        ("SOS", sos),
        ("SP_T", sp_t),
        ("SP_V", sp_v),
    ):
        lines.append(_c_array(name, np.asarray(arr)))
    template = (HERE / "c_loop.c").read_text()
    return template.replace("/*@CONSTANTS@*/", "".join(lines))


def bench_c(repeats: int, plant=None, controller=None, duration_s: float = DURATION_S) -> dict:
    """The plain C loop of one maneuver, compiled now and timed ``repeats`` times (median, min)."""
    cc = shutil.which("cc")
    if cc is None:
        return {"error": "no C compiler (cc) on PATH"}
    with tempfile.TemporaryDirectory(prefix="flexlink-bench-") as tmp:
        src = Path(tmp) / "loop.c"
        exe = Path(tmp) / "loop"
        src.write_text(c_source(repeats, plant, controller, duration_s))
        subprocess.run([cc, "-O2", "-o", str(exe), str(src), "-lm"], check=True)
        out = json.loads(subprocess.run([str(exe)], check=True, capture_output=True, text=True).stdout)
    out["compiler"] = subprocess.run([cc, "--version"], capture_output=True, text=True).stdout.splitlines()[0]
    out["flags"] = "-O2"
    return out


# ----------------------------------------------------------------------------- 4. batch
