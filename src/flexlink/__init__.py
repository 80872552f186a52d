"""flexlink: two-stage (DC motor + piezoelectric actuator) control of single-link flexible manipulators."""

from flexlink.control.controller import Command, Measurement, TwoStageController
from flexlink.control.paper import paper_controller, paper_controller_parameters
from flexlink.control.supervisor import Stage
from flexlink.model.calibrate import calibrate
from flexlink.model.identified import IdentifiedLink, IdentifiedMode, paper_identified_link
from flexlink.model.physical import PhysicalParameters, physical_platform
from flexlink.model.plant import FlexibleLinkPlant, ModalLink, MotorParameters
from flexlink.model.platform import paper_platform, plant_from_identified
from flexlink.sim.result import SimulationResult
from flexlink.sim.simulator import simulate


def __getattr__(name: str) -> object:
    """The compiled simulator loads numba on first use only."""
    if name == "identify":  # the callable package flexlink.identify
        import flexlink.identify

        return flexlink.identify
    if name in ("simulate_batch", "simulate_compiled", "BatchResult"):
        from flexlink.sim import batch

        return getattr(batch, name)
    raise AttributeError(f"module 'flexlink' has no attribute {name!r}")


__all__ = [
    "BatchResult",
    "Command",
    "FlexibleLinkPlant",
    "IdentifiedLink",
    "IdentifiedMode",
    "Measurement",
    "ModalLink",
    "MotorParameters",
    "PhysicalParameters",
    "SimulationResult",
    "Stage",
    "TwoStageController",
    "calibrate",
    "identify",
    "paper_controller",
    "paper_controller_parameters",
    "paper_identified_link",
    "paper_platform",
    "physical_platform",
    "plant_from_identified",
    "simulate",
    "simulate_batch",
    "simulate_compiled",
]
