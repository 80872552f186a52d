"""File formats at the edge of the toolkit: model files and controller files (TOML).

Names are imported on first use, so that light modules of this package (the set-point
parser, output-path checks) load without python-control.
"""

from __future__ import annotations

import importlib

_EXPORTS = {
    "controller_text": "controller_file",
    "load_controller_parameters": "controller_file",
    "save_controller_parameters": "controller_file",
    "Limits": "model_file",
    "ModelExtras": "model_file",
    "RigData": "model_file",
    "load_model": "model_file",
    "model_text": "model_file",
    "plant_from_model": "model_file",
    "resolve_model": "model_file",
    "save_model": "model_file",
}

__all__ = sorted(_EXPORTS)


def __getattr__(name: str) -> object:
    if name not in _EXPORTS:
        raise AttributeError(f"module 'flexlink.config' has no attribute {name!r}")
    return getattr(importlib.import_module(f"flexlink.config.{_EXPORTS[name]}"), name)
