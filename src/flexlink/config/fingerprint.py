"""Which model a controller was designed for: a name and a fingerprint of its parameters.

The fingerprint is the first 16 hex digits of the SHA-256 of the model's numbers
(motor eq. 21, the modes of eqs. 24 and 26, ``[physical]`` and ``[limits]``) written
with ``repr``: the same model gives the same fingerprint in every process and on every
machine, and any change to a number changes it. The model's name and its ``[design]``
targets are not part of it (renaming a file does not make it another link).
"""

from __future__ import annotations

import hashlib
import json
from dataclasses import asdict, dataclass
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from flexlink.config.model_file import ModelExtras
    from flexlink.model.identified import IdentifiedLink


@dataclass(frozen=True)
class ModelTag:
    """``[model]`` of ``controller.toml``: the model the controller was designed for."""

    name: str
    fingerprint: str


def model_fingerprint(ident: IdentifiedLink, extras: ModelExtras) -> str:
    """16 hex digits identifying the model's parameters (module docstring)."""
    numbers = {
        "motor": [repr(ident.motor_gain), repr(ident.motor_pole)],
        "modes": [
            [repr(float(v)) for v in (m.coupling_gain, *m.coupling_den, m.piezo_gain, *m.piezo_den)]
            for m in ident.modes
        ],
        "physical": {k: repr(v) for k, v in asdict(extras.physical).items()},
        "limits": {k: repr(v) for k, v in asdict(extras.limits).items()},
    }
    text = json.dumps(numbers, sort_keys=True, separators=(",", ":"))
    return hashlib.sha256(text.encode()).hexdigest()[:16]


def model_tag(ident: IdentifiedLink, extras: ModelExtras) -> ModelTag:
    return ModelTag(extras.name, model_fingerprint(ident, extras))


def check_controller_model(
    controller_label: str,
    recorded: ModelTag | None,
    ident: IdentifiedLink,
    extras: ModelExtras,
    strict: bool = False,
    model_arg: str | None = None,
) -> str | None:
    """``None`` if the controller was designed for this model, else a warning to print.

    With ``strict`` a mismatch (or a controller that records no model) raises
    ``ValueError`` instead. ``model_arg``: how the user named the model (for the advice).
    """
    actual = model_tag(ident, extras)
    if recorded is not None and recorded.fingerprint == actual.fingerprint:
        return None
    if recorded is None:
        problem = f"{controller_label} does not record the model it was designed for (an older file)"
    else:
        same_name = " (same name, different parameters)" if recorded.name == actual.name else ""
        problem = (
            f"{controller_label} was designed for model {recorded.name!r} (fingerprint {recorded.fingerprint}), "
            f"not for model {actual.name!r} (fingerprint {actual.fingerprint}){same_name}"
        )
    advice = f"design one for this model with `flexlink design --model {model_arg or actual.name}`"
    if strict:
        raise ValueError(f"{problem}; {advice}, or leave out --strict to run it anyway")
    return f"{problem}; its performance on this model is unknown: {advice} (--strict refuses)"
