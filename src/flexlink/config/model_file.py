"""Model files: an identified link (eqs. 21, 24, 26) in TOML, plus optional rig data.

Format (``src/flexlink/data/paper.toml`` is the paper's platform)::

    name = "paper"                       # optional label
    [motor]                              # theta_m / V_m = gain / (s (s + pole)), eq. (21)
    gain = 39.26
    pole = 4.24
    [[mode]]                             # one table per vibration mode, by frequency
    coupling_gain = 5.0                  # k_i: Gamma_coup/theta_m term k_i s^2 / den, eq. (24)
    coupling_den = [1.0, 0.075, 43.42]   # s^2 + 2 z w s + w^2
    piezo_gain = -0.01475                # n_i: v_tip/V_p term n_i s / den, eq. (26)
    piezo_den = [1.0, 0.07512, 43.42]
    [limits]                             # optional: drive limits
    V_m_max = 10.0                       # motor voltage [V]
    V_p_max = 100.0                      # PEA voltage [V]
    theta_max_rad = 3.141592653589793    # largest |set-point| accepted by --setpoints [rad]
    [physical]                           # optional: what the identified TFs do not fix
    J0_kg_m2 = 0.1                       # hub inertia (scales friction's effect)
    coulomb_friction_N_m = 0.02
    static_friction_N_m = 0.02           # breakaway level (default: = Coulomb)
    length_m = 1.0                       # converts w(L) to the tip angle
    vibrometer_window_rad = 0.01         # tip within this of the aim -> valid v_tip
    tip_participation = [1.13, -0.169]   # p_i = phi_i(L) gamma_i / L (default: beam fit)
    [design]                             # optional: DesignSpec fields for `flexlink design`

Every section but ``[motor]`` and ``[[mode]]`` is optional; unknown keys are errors (a
typo would otherwise be ignored). Numbers that parse but look wrong (frequencies in Hz,
``w`` for ``w^2``, ...) give a ``FlexlinkWarning`` (``flexlink.config.model_checks``).
"""

from __future__ import annotations

import tomllib
import warnings
from dataclasses import dataclass, field, fields
from pathlib import Path

import numpy as np

from flexlink.config.model_checks import model_warnings
from flexlink.config.setpoints import DEFAULT_THETA_MAX_RAD
from flexlink.config.toml_io import TableReader, TomlWriter, read_toml
from flexlink.design.spec import DesignSpec
from flexlink.model.identified import IdentifiedLink, IdentifiedMode
from flexlink.model.plant import FlexibleLinkPlant, MotorParameters
from flexlink.model.platform import plant_from_identified
from flexlink.validation import FlexlinkWarning

_DEN_WHAT = "[1, 2 z w, w^2]"
_MODE_KEYS = ("coupling_gain", "coupling_den", "piezo_gain", "piezo_den")


@dataclass(frozen=True)
class Limits:
    """``[limits]``: drive saturation levels [V] and the range of set-points [rad]."""

    V_m_max: float = 10.0
    V_p_max: float = 100.0
    theta_max_rad: float = DEFAULT_THETA_MAX_RAD


@dataclass(frozen=True)
class RigData:
    """``[physical]``: rig data the identified transfer functions do not contain.

    Defaults are those of ``flexlink.model.platform.paper_platform``.
    """

    J0_kg_m2: float = 0.1
    coulomb_friction_N_m: float = 0.02
    static_friction_N_m: float | None = None
    length_m: float = 1.0
    vibrometer_window_rad: float = 0.01
    tip_participation: tuple[float, ...] | None = None


@dataclass(frozen=True)
class ModelExtras:
    """Everything in a model file besides the identified link.

    ``rig`` is set when the model came from a physical-parameter file: the rig model of
    the physics (``flexlink.model.physical.physical_platform``) is then used as is.
    """

    name: str = "identified"
    limits: Limits = field(default_factory=Limits)
    physical: RigData = field(default_factory=RigData)
    design: DesignSpec = field(default_factory=DesignSpec)
    rig: FlexibleLinkPlant | None = field(default=None, compare=False)


def _optional_fields(reader: TableReader | None, cls: type, positive: tuple[str, ...]) -> dict:
    if reader is None:
        return {}
    names = [f.name for f in fields(cls)]
    reader.check_keys(names)
    out = {}
    for name in names:
        if not reader.has(name):
            continue
        if name == "tip_participation":
            out[name] = tuple(reader.numbers(name))
        elif name in positive:
            out[name] = reader.positive(name)
        else:
            out[name] = reader.number(name)
    return out


def _mode(reader: TableReader) -> IdentifiedMode:
    reader.check_keys(_MODE_KEYS)
    values = {
        "coupling_gain": reader.number("coupling_gain"),
        "coupling_den": tuple(reader.numbers("coupling_den", 3, _DEN_WHAT)),
        "piezo_gain": reader.number("piezo_gain"),
        "piezo_den": tuple(reader.numbers("piezo_den", 3, _DEN_WHAT)),
    }
    try:
        return IdentifiedMode(**values)
    except ValueError as exc:
        msg = str(exc)
        key = next((k for k in _MODE_KEYS if f"mode.{k} " in msg), "")
        raise reader.error(key, msg.removeprefix(f"mode.{key} ") if key else msg) from None


def _design_spec(reader: TableReader | None) -> DesignSpec:
    if reader is None:
        return DesignSpec()
    names = DesignSpec.field_names()
    reader.check_keys(names)
    values: dict[str, object] = {}
    for name in names:
        if not reader.has(name):
            continue
        values[name] = (
            reader.string(name)
            if name in ("method", "kp_objective", "spillover", "outer_constraint")
            else reader.number(name)
        )
        if name == "spillover_modes" and float(values[name]).is_integer():
            values[name] = int(values[name])
    try:
        return DesignSpec(**values)
    except ValueError as exc:
        msg = str(exc)
        key = next((k for k in names if f"design.{k} " in msg), "")
        raise reader.error(key, msg.removeprefix(f"design.{key} ") if key else msg) from None


MAX_MOTOR_GAIN = 1e6
"""Largest eq. (21) gain ``n K_m / J0`` accepted [rad/s^2 per V] (the paper's: 39.26)."""


def _check_motor_scale(motor: TableReader, gain: float) -> None:
    if gain > MAX_MOTOR_GAIN:
        raise motor.error(
            "gain",
            f"{gain:g} rad/s^2 per V is implausible (1 V would spin the motor up by {gain:.3g} rad/s^2; "
            f"the paper's rig has 39.26): eq. (21)'s gain is n K_m / J0, keep it below {MAX_MOTOR_GAIN:g}",
        )


def load_model(path: str | Path) -> tuple[IdentifiedLink, ModelExtras]:
    """Read a model file; errors name the file, the key and what is wrong."""
    label, root = read_toml(path)
    root.check_keys(("name", "motor", "mode", "limits", "physical", "design"))
    motor = root.sub_table("motor")
    motor.check_keys(("gain", "pole"))
    gain, pole = motor.positive("gain"), motor.positive("pole")
    modes = [_mode(r) for r in root.table_array("mode")]
    if not modes:
        raise root.error("mode", "at least one [[mode]] table is needed")
    try:
        ident = IdentifiedLink(motor_gain=gain, motor_pole=pole, modes=tuple(modes))
    except ValueError as exc:
        raise ValueError(f"{label}: {exc}") from None
    _check_motor_scale(motor, gain)
    limits = Limits(
        **_optional_fields(root.sub_table("limits", required=False), Limits, ("V_m_max", "V_p_max", "theta_max_rad"))
    )
    phys_reader = root.sub_table("physical", required=False)
    physical = RigData(
        **_optional_fields(
            phys_reader,
            RigData,
            ("J0_kg_m2", "length_m", "vibrometer_window_rad"),
        )
    )
    for name in ("coulomb_friction_N_m", "static_friction_N_m"):
        value = getattr(physical, name)
        if value is not None and value < 0:
            raise phys_reader.error(name, f"expected a non-negative number of N m, got {value!r}")
    if physical.tip_participation is not None and len(physical.tip_participation) != ident.n_modes:
        raise phys_reader.error(
            "tip_participation",
            f"expected {ident.n_modes} numbers (one per [[mode]]), got {len(physical.tip_participation)}",
        )
    extras = ModelExtras(
        name=root.string("name", required=False, default=Path(path).stem),
        limits=limits,
        physical=physical,
        design=_design_spec(root.sub_table("design", required=False)),
    )
    try:
        plant_from_model(ident, extras)
    except ValueError as exc:
        raise ValueError(f"{label}: {exc}") from None
    for message in model_warnings(label, ident, extras):
        warnings.warn(message, FlexlinkWarning, stacklevel=2)
    return ident, extras


def setpoint_range(extras: ModelExtras) -> tuple[float, str]:
    """Largest ``|set-point|`` of a model and where it comes from (for ``--setpoints`` messages)."""
    return extras.limits.theta_max_rad, f"the set-point range of model {extras.name!r} ([limits] theta_max_rad)"


def motor_from_model(ident: IdentifiedLink, extras: ModelExtras) -> MotorParameters:
    """Motor and drive of the rig: eq. (21) plus ``[physical]`` and ``[limits]``."""
    phys = extras.physical
    return MotorParameters(
        drive_gain_rad_s2_per_V=ident.motor_gain,
        viscous_per_s=ident.motor_pole,
        J0_kg_m2=phys.J0_kg_m2,
        coulomb_friction_N_m=phys.coulomb_friction_N_m,
        static_friction_N_m=phys.static_friction_N_m,
        V_m_max=extras.limits.V_m_max,
    )


def plant_from_model(ident: IdentifiedLink, extras: ModelExtras | None = None) -> FlexibleLinkPlant:
    """The rig model of a model file (``flexlink.model.platform.plant_from_identified``)."""
    extras = extras or ModelExtras()
    if extras.rig is not None:
        return extras.rig
    phys = extras.physical
    tip = None if phys.tip_participation is None else np.asarray(phys.tip_participation, dtype=float)
    return plant_from_identified(
        ident,
        motor_from_model(ident, extras),
        length_m=phys.length_m,
        tip_participation=tip,
        V_p_max=extras.limits.V_p_max,
        vibrometer_window_rad=phys.vibrometer_window_rad,
        name=extras.name,
    )


def model_text(ident: IdentifiedLink, extras: ModelExtras | None = None) -> str:
    """The model file of ``ident`` (floats written exactly); ``load_model`` reads it back."""
    extras = extras or ModelExtras()
    w = TomlWriter()
    w.comment("flexlink model file: identified single-link flexible manipulator (eqs. 21, 24, 26)")
    w.value("name", extras.name)
    w.table("motor", "theta_m / V_m = gain / (s (s + pole)), eq. (21)")
    w.value("gain", ident.motor_gain)
    w.value("pole", ident.motor_pole)
    for i, m in enumerate(ident.modes):
        w.array_table("mode", f"mode {i + 1}: w = {m.omega_rad_s:.6g} rad/s, zeta = {m.damping_ratio:.3g}")
        w.value("coupling_gain", m.coupling_gain, "k_i of eq. (24)")
        w.value("coupling_den", list(m.coupling_den), "s^2 + 2 z w s + w^2")
        w.value("piezo_gain", m.piezo_gain, "n_i of eq. (26)")
        w.value("piezo_den", list(m.piezo_den))
    w.table("limits")
    for f in fields(Limits):
        w.value(f.name, getattr(extras.limits, f.name))
    w.table("physical")
    for f in fields(RigData):
        value = getattr(extras.physical, f.name)
        if value is not None:
            w.value(f.name, list(value) if isinstance(value, tuple) else value)
    default = DesignSpec()
    changed = [f.name for f in fields(DesignSpec) if getattr(extras.design, f.name) != getattr(default, f.name)]
    if changed:
        w.table("design", "DesignSpec fields used by `flexlink design`")
        for name in changed:
            w.value(name, getattr(extras.design, name))
    return w.text()


def save_model(path: str | Path, ident: IdentifiedLink, extras: ModelExtras | None = None) -> None:
    Path(path).write_text(model_text(ident, extras))


BUILTIN_MODELS = {"paper": "paper.toml"}


def builtin_model_path(name: str) -> Path:
    """Path of a model file shipped with flexlink (``"paper"``)."""
    from importlib.resources import files

    return Path(str(files("flexlink") / "data" / BUILTIN_MODELS[name]))


def identified_from_plant(plant: FlexibleLinkPlant) -> IdentifiedLink:
    """The transfer functions (eqs. 21, 24, 26) of a rig model: what identification would give.

    ``k_i = -c_i gamma_i`` (eq. 24), ``n_i = phi_i(L) beta_i`` (eq. 26), both with the
    mode's denominator ``s^2 + 2 z_i w_i s + w_i^2``.
    """
    lnk = plant.link
    modes = []
    for i in range(lnk.n_modes):
        w, z = float(lnk.omega_rad_s[i]), float(lnk.zeta[i])
        den = (1.0, 2.0 * z * w, w * w)
        k = -float(lnk.coupling_N_m[i] * lnk.gamma[i])
        n = float(lnk.phi_tip_m[i] * lnk.pea_gain_per_V[i])
        try:
            modes.append(IdentifiedMode(coupling_gain=k, coupling_den=den, piezo_gain=n, piezo_den=den))
        except ValueError as exc:
            raise ValueError(f"mode {i + 1} (w = {w:.4g} rad/s): {exc}") from None
    return IdentifiedLink(plant.motor.drive_gain_rad_s2_per_V, plant.motor.viscous_per_s, tuple(modes))


def load_physical_model(path: str | Path) -> tuple[IdentifiedLink, ModelExtras]:
    """A physical-parameter file (``flexlink.model.physical_file``) as a model: its rig and its TFs."""
    from flexlink.model.physical import physical_platform
    from flexlink.model.physical_file import load_physical_parameters

    path = Path(path)
    plant = physical_platform(load_physical_parameters(path), name=path.stem)
    try:
        ident = identified_from_plant(plant)
    except ValueError as exc:
        raise ValueError(f"{path.name}: {exc}") from None
    lnk, mot = plant.link, plant.motor
    physical = RigData(
        J0_kg_m2=mot.J0_kg_m2,
        coulomb_friction_N_m=mot.coulomb_friction_N_m,
        static_friction_N_m=mot.static_friction_N_m,
        length_m=lnk.length_m,
        vibrometer_window_rad=plant.vibrometer_window_rad,
        tip_participation=tuple(float(v) for v in lnk.phi_tip_m * lnk.gamma / lnk.length_m),
    )
    extras = ModelExtras(name=path.stem, limits=Limits(mot.V_m_max, plant.V_p_max), physical=physical, rig=plant)
    return ident, extras


def _is_physical_file(path: Path) -> bool:
    try:
        with path.open("rb") as fh:
            return "link" in tomllib.load(fh)
    except (OSError, UnicodeDecodeError, tomllib.TOMLDecodeError):
        return False


def resolve_model(model: str | Path) -> tuple[IdentifiedLink, ModelExtras]:
    """A built-in model by name (``"paper"``), a model file, or a physical-parameter file.

    Physical-parameter files (``docs/modelling-your-link.md``) are recognised by their
    ``[link]`` table.
    """
    if isinstance(model, str) and model in BUILTIN_MODELS:
        return load_model(builtin_model_path(model))
    if _is_physical_file(Path(model)):
        return load_physical_model(model)
    return load_model(model)
