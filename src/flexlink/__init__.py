"""flexlink: two-stage (DC motor + piezoelectric actuator) control of single-link flexible manipulators.

The public names are imported on first use, so that ``flexlink --help`` and
``import flexlink.cli`` do not pay for python-control, scipy and numba.
"""

from __future__ import annotations

import importlib

_EXPORTS = {
    "Command": "flexlink.control.controller",
    "Measurement": "flexlink.control.controller",
    "TwoStageController": "flexlink.control.controller",
    "paper_controller": "flexlink.control.paper",
    "paper_controller_parameters": "flexlink.control.paper",
    "Stage": "flexlink.control.supervisor",
    "calibrate": "flexlink.model.calibrate",
    "IdentifiedLink": "flexlink.model.identified",
    "IdentifiedMode": "flexlink.model.identified",
    "paper_identified_link": "flexlink.model.identified",
    "PhysicalParameters": "flexlink.model.physical",
    "physical_platform": "flexlink.model.physical",
    "FlexibleLinkPlant": "flexlink.model.plant",
    "ModalLink": "flexlink.model.plant",
    "MotorParameters": "flexlink.model.plant",
    "paper_platform": "flexlink.model.platform",
    "plant_from_identified": "flexlink.model.platform",
    "SimulationResult": "flexlink.sim.result",
    "simulate": "flexlink.sim.simulator",
    "simulate_batch": "flexlink.sim.batch",
    "simulate_compiled": "flexlink.sim.batch",
    "BatchResult": "flexlink.sim.batch",
}


def __getattr__(name: str) -> object:
    if name == "identify":  # the callable package flexlink.identify
        return importlib.import_module("flexlink.identify")
    if name not in _EXPORTS:
        raise AttributeError(f"module 'flexlink' has no attribute {name!r}")
    value = getattr(importlib.import_module(_EXPORTS[name]), name)
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return sorted([*globals(), *_EXPORTS, "identify"])


__all__ = sorted([*_EXPORTS, "identify"])
