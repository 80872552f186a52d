"""File formats at the edge of the toolkit: model files and controller files (TOML)."""

from flexlink.config.controller_file import (
    controller_text,
    load_controller_parameters,
    save_controller_parameters,
)
from flexlink.config.model_file import (
    Limits,
    ModelExtras,
    RigData,
    load_model,
    model_text,
    plant_from_model,
    resolve_model,
    save_model,
)

__all__ = [
    "Limits",
    "ModelExtras",
    "RigData",
    "controller_text",
    "load_controller_parameters",
    "load_model",
    "model_text",
    "plant_from_model",
    "resolve_model",
    "save_controller_parameters",
    "save_model",
]
