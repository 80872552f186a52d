"""A small co-simulation master for flexlink's two FMUs (needs FMPy: ``pip install fmpy``).

``cosimulate(controller_fmu, rig_fmu, reference, duration_s)`` couples the controller FMU
and the rig FMU with the loop of ``flexlink.simulate``: at each sample ``t_k = k Ts`` the
set-points due are given to the controller (``theta_t_ref``) and the vibrometer
(``theta_t_aim``), the rig's outputs are read and passed to the controller, the
controller's command (direct feedthrough) is read, then both FMUs step over
``[t_k, t_k+1)``, the rig with that command held. It returns a
``flexlink.sim.result.SimulationResult``.
"""

from __future__ import annotations

import shutil
from pathlib import Path
from typing import Any

from flexlink.sim.result import RunRecord, SimulationResult
from flexlink.sim.simulator import SetPoints, normalise_setpoints


class FMU:
    """One instantiated co-simulation FMU, with its variables by name."""

    def __init__(self, path: str | Path, name: str):
        try:
            from fmpy import extract, read_model_description
            from fmpy.fmi2 import FMU2Slave
        except ImportError as exc:
            raise ValueError("co-simulating the FMUs needs FMPy: pip install fmpy") from exc
        self.md = read_model_description(str(path))
        self.dir = extract(str(path))
        self.vr = {v.name: v.valueReference for v in self.md.modelVariables}
        self.step_s = float(self.md.defaultExperiment.stepSize)
        self.slave: Any = FMU2Slave(
            guid=self.md.guid,
            unzipDirectory=self.dir,
            modelIdentifier=self.md.coSimulation.modelIdentifier,
            instanceName=name,
        )
        self.slave.instantiate()
        self.slave.setupExperiment(startTime=0.0)
        self.slave.enterInitializationMode()
        self.slave.exitInitializationMode()

    def real(self, *names: str) -> list[float]:
        return self.slave.getReal([self.vr[n] for n in names])

    def set_real(self, **values: float) -> None:
        self.slave.setReal([self.vr[n] for n in values], [float(v) for v in values.values()])

    def boolean(self, *names: str) -> list[bool]:
        return [bool(b) for b in self.slave.getBoolean([self.vr[n] for n in names])]

    def set_boolean(self, **values: bool) -> None:
        self.slave.setBoolean([self.vr[n] for n in values], [bool(v) for v in values.values()])

    def integer(self, *names: str) -> list[int]:
        return list(self.slave.getInteger([self.vr[n] for n in names]))

    def close(self) -> None:
        self.slave.terminate()
        self.slave.freeInstance()
        shutil.rmtree(self.dir, ignore_errors=True)


def cosimulate(
    controller_fmu: str | Path, rig_fmu: str | Path, reference: SetPoints, duration_s: float
) -> SimulationResult:
    """Run the controller FMU against the rig FMU (module docstring); ``reference`` as in ``simulate``."""
    setpoints = normalise_setpoints(reference)
    ctrl, rig = FMU(controller_fmu, "controller"), FMU(rig_fmu, "rig")
    try:
        ts = ctrl.step_s
        if abs(rig.step_s - ts) > 1e-12 * ts:
            raise ValueError(f"the rig FMU steps {rig.step_s} s, the controller {ts} s: export them with one Ts")
        n = round(duration_s / ts) + 1
        rec = RunRecord(n)
        next_sp, aim = 0, setpoints[0][1]
        for k in range(n):
            t = k * ts
            while next_sp < len(setpoints) and setpoints[next_sp][0] <= t + 1e-12:
                aim = setpoints[next_sp][1]
                next_sp += 1
            ctrl.set_real(theta_t_ref=aim)
            rig.set_real(theta_t_aim=aim)
            theta_m, gamma_coup, theta_t, v_tip = rig.real("theta_m", "gamma_coup", "theta_t", "v_tip")
            (ok,) = rig.boolean("v_tip_valid")
            ctrl.set_real(theta_m=theta_m, gamma_coup=gamma_coup, v_tip=v_tip if ok else 0.0)
            ctrl.set_boolean(v_tip_valid=ok)
            V_m, V_p = ctrl.real("V_m", "V_p")
            (b,) = ctrl.boolean("brake")
            (st,) = ctrl.integer("stage")
            rec.store(k, theta_m, theta_t, gamma_coup, v_tip, ok, V_m, V_p, b, st, aim)
            ctrl.slave.doStep(currentCommunicationPoint=t, communicationStepSize=ts)
            rig.set_real(V_m=V_m, V_p=V_p)
            rig.set_boolean(brake=b)
            rig.slave.doStep(currentCommunicationPoint=t, communicationStepSize=ts)
    finally:
        ctrl.close()
        rig.close()
    return rec.result(ts)
