"""What a sweep varies: the rig of a model file and the controller of a controller file.

``[sweep] model`` is a model file (``flexlink.config.model_file``: identified eqs. 21,
24, 26 plus rig data) or a built-in name (``"paper"``); ``[sweep] controller`` is a
controller file (``flexlink.config.controller_file``) or ``"paper"``: eqs. (22)-(27)
with the decoupling gain ``1 / (n K_m)`` (eq. 12) of the model's nominal motor. Their
values are the defaults of the sweep's parameters. Both are loaded once, on the
client, and travel with the cases, so workers need no access to the files.
"""

from __future__ import annotations

import hashlib
from dataclasses import dataclass
from functools import cached_property, lru_cache
from pathlib import Path

from flexlink.config.controller_file import controller_text, load_controller_parameters
from flexlink.config.model_file import (
    BUILTIN_MODELS,
    ModelExtras,
    builtin_model_path,
    load_model,
    model_text,
    motor_from_model,
)
from flexlink.control.paper import paper_controller_parameters
from flexlink.control.parameters import ControllerParameters
from flexlink.model.identified import IdentifiedLink
from flexlink.sweep.parameters import PARAMETERS, SWITCHING_FIELDS, Value


@dataclass(frozen=True)
class SweepBase:
    """The nominal rig (identified link and rig data) and the nominal controller."""

    ident: IdentifiedLink
    extras: ModelExtras
    controller: ControllerParameters
    model_source: str = "paper"
    controller_source: str = "paper"

    @property
    def n_modes(self) -> int:
        return self.ident.n_modes

    @cached_property
    def digest(self) -> str:
        """Hash of the loaded model and controller (not of the files' formatting)."""
        text = model_text(self.ident, self.extras) + "\n" + controller_text(self.controller)
        return hashlib.sha256(text.encode()).hexdigest()[:16]

    def defaults(self) -> dict[str, Value]:
        """Parameter values of the nominal rig and controller."""
        phys, limits, ctrl = self.extras.physical, self.extras.limits, self.controller
        values: dict[str, Value] = {
            "plant.coulomb_friction_N_m": phys.coulomb_friction_N_m,
            "plant.J0_kg_m2": phys.J0_kg_m2,
            "plant.length_m": phys.length_m,
            "plant.V_m_max": limits.V_m_max,
            "plant.V_p_max": limits.V_p_max,
            "plant.vibrometer_window_rad": phys.vibrometer_window_rad,
            "controller.kp": ctrl.piezo.kp,
            "controller.Kc": ctrl.outer.Kc,
            "controller.lambda": ctrl.outer.lam,
            "controller.decoupling_V_per_N_m": ctrl.decoupling_V_per_N_m,
            "scenario.sample_time_s": ctrl.sample_time_s,
        }
        if phys.static_friction_N_m is not None:
            values["plant.static_friction_N_m"] = phys.static_friction_N_m
        for name in SWITCHING_FIELDS:
            values[f"controller.switching.{name}"] = getattr(ctrl.switching, name)
        return {name: PARAMETERS[name].kind(value) for name, value in values.items()}


def _stamp(path: Path) -> tuple[str, int, int]:
    """File identity for the cache: path, modification time and size (a rewritten file reloads)."""
    try:
        st = path.stat()
    except OSError:
        return str(path), -1, -1
    return str(path.resolve()), st.st_mtime_ns, st.st_size


def load_base(model: str = "paper", controller: str = "paper", base_dir: str | Path = ".") -> SweepBase:
    """Load the model (file or built-in name) and the controller (file or ``"paper"``).

    Relative paths are relative to ``base_dir`` (the spec file's directory). Errors
    are ``ValueError`` naming ``sweep.model`` or ``sweep.controller`` and the file's own error.
    """
    base_dir = Path(base_dir)
    model_path = builtin_model_path(model) if model in BUILTIN_MODELS else base_dir / model
    controller_path = None if controller == "paper" else base_dir / controller
    stamps = (_stamp(model_path), None if controller_path is None else _stamp(controller_path))
    return _load_base(model, controller, model_path, controller_path, stamps)


@lru_cache(maxsize=16)
def _load_base(
    model: str, controller: str, model_path: Path, controller_path: Path | None, stamps: tuple[object, ...]
) -> SweepBase:
    try:
        ident, extras = load_model(model_path)
    except (ValueError, OSError) as exc:
        raise ValueError(f"sweep.model: {model!r}: {exc}") from exc
    try:
        if controller_path is None:
            params = paper_controller_parameters(motor_from_model(ident, extras))
        else:
            params = load_controller_parameters(controller_path)
    except (ValueError, OSError) as exc:
        raise ValueError(f"sweep.controller: {controller!r}: {exc}") from exc
    return SweepBase(ident, extras, params, model, controller)
