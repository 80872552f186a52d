"""The truth rig of a model, for ``flexlink emulate --truth [--model FILE]``.

- ``paper`` (the default): ``flexlink.model.truth.truth_rig()``, the paper's link with
  10 beam modes, friction, saturation and the sensors' noise and quantisation.
- a physical-parameter file (``docs/modelling-your-link.md``, recognised by its
  ``[link]`` table): the same truth rig built on that link (``TruthRig(physical=...)``),
  so its higher modes come from beam theory for the user's link.
- an identified model file (modes and transfer functions only): there is no physics
  to extrapolate higher modes from, so the truth rig is the model's own plant with the
  truth rig's sensors (noise, quantisation, offset, vibrometer range).

The modelled computation delay is left out: over UDP the loop's real delay takes its place.
"""

from __future__ import annotations

from pathlib import Path

from flexlink.model.plant import FlexibleLinkPlant
from flexlink.sim.simulator import SensorModel


def truth_plant(model: str) -> tuple[FlexibleLinkPlant, SensorModel]:
    """Plant and sensor model of the truth rig for ``model`` (see the module docstring)."""
    from flexlink.config.model_file import BUILTIN_MODELS, plant_from_model, resolve_model
    from flexlink.model.sensors import SensorParameters, TruthSensors
    from flexlink.model.truth import DEFAULT_MODES, TruthRig, truth_rig

    if model == "paper":
        setup = truth_rig()
        return setup.plant, setup.sensors
    if model in BUILTIN_MODELS:
        ident, extras = resolve_model(model)
        return plant_from_model(ident, extras), TruthSensors(SensorParameters())
    path = Path(model)
    ident, extras = resolve_model(model)  # errors name the file
    if extras.rig is not None:  # a physical-parameter file
        from flexlink.model.physical_file import load_physical_parameters

        physical = load_physical_parameters(path)  # beam modes beyond the file's own, as for the paper's link
        setup = truth_rig(TruthRig(physical=physical), n_modes=max(physical.n_modes, DEFAULT_MODES))
        return setup.plant, setup.sensors
    return plant_from_model(ident, extras), TruthSensors(SensorParameters())
