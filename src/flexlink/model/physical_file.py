"""Physical-parameter files (TOML) for ``PhysicalParameters``: the edge between files and the model.

Layout (every key optional unless the dataclass requires it; units in the names)::

    [link]        rho_kg_per_m, EI_N_m2, length_m, tip_mass_kg, tip_inertia_kg_m2
    [motor]       J0_kg_m2, nu_N_m_s_per_rad, nKm_N_m_per_V, coulomb_friction_N_m,
                  static_friction_N_m, V_m_max
    [pea]         x1_m, x2_m, moment_N_m_per_V, V_p_max, strain_pea_N_m_per_V
    [modes]       n_modes, zeta, damping_rule, coupling_correction, pea_correction
    [vibrometer]  window_rad
    [calibration] anything (written by ``flexlink.model.calibrate``, ignored on load)

Unknown tables or keys are errors (a typo must not silently fall back to a default).
"""

from __future__ import annotations

import math
import tomllib
from collections.abc import Iterable, Mapping
from pathlib import Path

from flexlink.model.physical import PhysicalParameters

SECTIONS: dict[str, dict[str, str]] = {
    "link": {
        "rho_kg_per_m": "rho_kg_per_m",
        "EI_N_m2": "EI_N_m2",
        "length_m": "length_m",
        "tip_mass_kg": "tip_mass_kg",
        "tip_inertia_kg_m2": "tip_inertia_kg_m2",
    },
    "motor": {
        "J0_kg_m2": "J0_kg_m2",
        "nu_N_m_s_per_rad": "nu_N_m_s_per_rad",
        "nKm_N_m_per_V": "nKm_N_m_per_V",
        "coulomb_friction_N_m": "coulomb_friction_N_m",
        "static_friction_N_m": "static_friction_N_m",
        "V_m_max": "V_m_max",
    },
    "pea": {
        "x1_m": "pea_x1_m",
        "x2_m": "pea_x2_m",
        "moment_N_m_per_V": "pea_moment_N_m_per_V",
        "V_p_max": "V_p_max",
        "strain_pea_N_m_per_V": "strain_pea_N_m_per_V",
    },
    "modes": {
        "n_modes": "n_modes",
        "zeta": "zeta",
        "damping_rule": "damping_rule",
        "coupling_correction": "coupling_correction",
        "pea_correction": "pea_correction",
    },
    "vibrometer": {"window_rad": "vibrometer_window_rad"},
}
INFORMATIONAL = ("calibration",)
REQUIRED = (
    "rho_kg_per_m",
    "EI_N_m2",
    "length_m",
    "nu_N_m_s_per_rad",
    "nKm_N_m_per_V",
    "pea_x2_m",
    "pea_moment_N_m_per_V",
)


def parameters_from_mapping(data: Mapping[str, object], source: str = "parameter file") -> PhysicalParameters:
    """``PhysicalParameters`` from parsed TOML tables (see the module docstring)."""
    values: dict[str, object] = {}
    for section, table in data.items():
        if section in INFORMATIONAL:
            continue
        if section not in SECTIONS:
            raise ValueError(f"{source}: unknown table [{section}]; expected one of {sorted(SECTIONS)}")
        if not isinstance(table, Mapping):
            raise ValueError(f"{source}: [{section}] must be a table")
        for key, value in table.items():
            if key not in SECTIONS[section]:
                raise ValueError(f"{source}: unknown key {section}.{key}; expected one of {sorted(SECTIONS[section])}")
            values[SECTIONS[section][key]] = tuple(value) if isinstance(value, list) else value
    missing = [f"{s}.{k}" for s, keys in SECTIONS.items() for k, f in keys.items() if f in REQUIRED and f not in values]
    if missing:
        raise ValueError(f"{source}: missing required key(s) {missing}")
    try:
        return PhysicalParameters(**values)
    except TypeError as exc:  # pragma: no cover - guarded by the key tables
        raise ValueError(f"{source}: {exc}") from exc
    except ValueError as exc:  # name the file's table and key, not the dataclass field
        message = str(exc)
        for section, keys in SECTIONS.items():
            for key, field_name in keys.items():
                message = message.replace(f"PhysicalParameters.{field_name} ", f"[{section}] {key} ")
                if key != field_name:  # e.g. pea_x2_m is the key x2_m of [pea]
                    message = message.replace(field_name, f"[{section}] {key}")
        raise ValueError(f"{source}: {message}") from None


def _toml_value(value: object) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, int):
        return str(value)
    if isinstance(value, float):
        if not math.isfinite(value):
            raise ValueError(f"cannot write the non-finite number {value!r} to TOML")
        return repr(value)
    if isinstance(value, str):
        return '"' + value.replace("\\", "\\\\").replace('"', '\\"') + '"'
    if isinstance(value, Iterable):
        return "[" + ", ".join(_toml_value(v) for v in value) + "]"
    raise ValueError(f"cannot write {value!r} to TOML")


def parameters_to_toml(
    params: PhysicalParameters, header: Iterable[str] = (), extra: Mapping[str, Mapping[str, object]] | None = None
) -> str:
    """TOML text of ``params``; ``header`` lines become comments, ``extra`` adds informational tables."""
    lines = [f"# {h}" for h in header]
    for section, keys in SECTIONS.items():
        lines.append(f"\n[{section}]")
        for key, field_name in keys.items():
            value = getattr(params, field_name)
            if value is None or (isinstance(value, tuple) and not value):
                continue
            lines.append(f"{key} = {_toml_value(value)}")
    for section, table in (extra or {}).items():
        if section not in INFORMATIONAL:
            raise ValueError(f"extra table [{section}] must be one of {INFORMATIONAL}")
        lines.append(f"\n[{section}]")
        lines.extend(f"{k} = {_toml_value(v)}" for k, v in table.items())
    return "\n".join(lines).lstrip("\n") + "\n"


def load_physical_parameters(path: str | Path) -> PhysicalParameters:
    """Read a physical-parameter file."""
    path = Path(path)
    try:
        data = tomllib.loads(path.read_text(encoding="utf-8"))
    except FileNotFoundError as exc:
        raise ValueError(f"physical-parameter file {path} does not exist") from exc
    except UnicodeDecodeError as exc:
        raise ValueError(f"{path}: not a text file (byte {exc.start} is not UTF-8); expected a TOML file") from None
    except tomllib.TOMLDecodeError as exc:
        raise ValueError(f"{path}: not valid TOML ({exc})") from exc
    return parameters_from_mapping(data, str(path))


def save_physical_parameters(
    params: PhysicalParameters,
    path: str | Path,
    header: Iterable[str] = (),
    extra: Mapping[str, Mapping[str, object]] | None = None,
) -> None:
    """Write ``params`` (and informational ``extra`` tables) to ``path``."""
    Path(path).write_text(parameters_to_toml(params, header, extra), encoding="utf-8")
