"""A studio model: which link, its design defaults and its truth rig, loaded from what the user gives.

``load_designer(model, controller)`` resolves a model as every command does
(``"paper"``, a model file or a physical-parameter file), takes the controller from
``controller`` (a ``controller.toml``) or from ``flexlink design``'s pipeline
(``design_controller``), and the physical parameters of a truth rig where the model
has them (the paper's calibrated link, or a physical-parameter file).
"""

from __future__ import annotations

from pathlib import Path

from flexlink.control.parameters import ControllerParameters
from flexlink.studio.live import LiveDesigner


def design_defaults(ident, plant, spec) -> ControllerParameters:
    """``flexlink design``'s controller for the link (servo, outer loop, filters, K_p, switching)."""
    from flexlink.design.design import design_controller

    return design_controller(ident, plant, spec).parameters


def _physical(model: str | Path, extras):
    """The physical parameters behind the model: the paper's calibrated link, or a physical-parameter file's."""
    if isinstance(model, str) and model == "paper":
        from flexlink.model.calibrate import paper_physical_parameters

        return paper_physical_parameters()
    if extras.rig is not None:  # resolve_model read a physical-parameter file
        from flexlink.model.physical_file import load_physical_parameters

        return load_physical_parameters(model)
    return None


def load_designer(model: str | Path = "paper", controller: str | Path | None = None) -> LiveDesigner:
    """The ``LiveDesigner`` of ``model`` with ``controller``'s parameters (or the design's) as defaults."""
    from flexlink.config.controller_file import load_controller_parameters
    from flexlink.config.model_file import plant_from_model, resolve_model

    ident, extras = resolve_model(model)
    plant = plant_from_model(ident, extras)
    if controller is not None:
        defaults = load_controller_parameters(controller)
    else:
        defaults = design_defaults(ident, plant, extras.design)
    name = model if isinstance(model, str) and model == "paper" else Path(model).stem
    designer = LiveDesigner(ident, plant, defaults, physical=_physical(model, extras), name=str(name))
    designer.model_source = str(model)
    designer.theta_max_rad = extras.limits.theta_max_rad
    designer.extras = extras
    return designer
