"""``modelDescription.xml`` of an FMI 2.0 co-simulation FMU (the variables, units, structure).

A small writer for the subset flexlink's FMUs need: Real, Integer and Boolean scalar
variables with causality, variability, start value, unit and description; the unit
definitions in SI base units; ``ModelStructure`` with the outputs' dependencies on inputs.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from xml.sax.saxutils import quoteattr

# FMI 2.0 BaseUnit exponents (kg, m, s, A, rad) of the units used
UNITS = {
    "rad": {"rad": 1},
    "rad/s": {"rad": 1, "s": -1},
    "s": {"s": 1},
    "m/s": {"m": 1, "s": -1},
    "N.m": {"kg": 1, "m": 2, "s": -2},
    "V": {"kg": 1, "m": 2, "s": -3, "A": -1},
}


@dataclass(frozen=True)
class Variable:
    """One ScalarVariable; ``kind`` is Real, Integer or Boolean."""

    name: str
    vr: int
    kind: str
    causality: str
    description: str
    variability: str | None = None
    start: float | int | bool | None = None
    unit: str | None = None
    initial: str | None = None
    depends_on: tuple[str, ...] | None = None  # outputs: names of the inputs they depend on directly


def _start(v: Variable) -> str:
    if v.start is None:
        return ""
    if v.kind == "Boolean":
        return f' start="{"true" if v.start else "false"}"'
    if v.kind == "Integer":
        return f' start="{int(v.start)}"'
    return f' start="{float(v.start)!r}"'


def _scalar(v: Variable) -> str:
    attrs = f'name={quoteattr(v.name)} valueReference="{v.vr}" causality="{v.causality}"'
    variability = v.variability or ("discrete" if v.kind != "Real" else None)  # the default is continuous
    if variability:
        attrs += f' variability="{variability}"'
    if v.initial:
        attrs += f' initial="{v.initial}"'
    attrs += f" description={quoteattr(v.description)}"
    unit = f" unit={quoteattr(v.unit)}" if v.unit and v.kind == "Real" else ""
    return f"    <ScalarVariable {attrs}>\n      <{v.kind}{unit}{_start(v)}/>\n    </ScalarVariable>"


def _units(variables: Sequence[Variable]) -> str:
    used = sorted({v.unit for v in variables if v.unit and v.kind == "Real"})
    rows = []
    for name in used:
        base = " ".join(f'{k}="{e}"' for k, e in UNITS[name].items())
        rows.append(f"    <Unit name={quoteattr(name)}><BaseUnit {base}/></Unit>")
    return "  <UnitDefinitions>\n" + "\n".join(rows) + "\n  </UnitDefinitions>\n" if rows else ""


def render_model_description(
    *,
    model_name: str,
    model_identifier: str,
    guid: str,
    description: str,
    version: str,
    variables: Sequence[Variable],
    source_files: Sequence[str],
    step_size_s: float,
    stop_time_s: float,
) -> str:
    """The XML text; variables are listed in the order given (1-based indices in ModelStructure)."""
    index = {v.name: i + 1 for i, v in enumerate(variables)}
    outputs = [v for v in variables if v.causality == "output"]

    def unknown(v: Variable) -> str:
        deps = "" if v.depends_on is None else f' dependencies="{" ".join(str(index[d]) for d in v.depends_on)}"'
        return f'      <Unknown index="{index[v.name]}"{deps}/>'

    files = "\n".join(f"        <File name={quoteattr(f)}/>" for f in source_files)
    unknowns = "\n".join(unknown(v) for v in outputs)
    body = "\n".join(_scalar(v) for v in variables)
    return (
        '<?xml version="1.0" encoding="UTF-8"?>\n'
        f'<fmiModelDescription fmiVersion="2.0" modelName={quoteattr(model_name)} guid="{guid}"\n'
        f"  description={quoteattr(description)}\n"
        f'  generationTool="flexlink {version}" variableNamingConvention="flat" numberOfEventIndicators="0">\n'
        f'  <CoSimulation modelIdentifier="{model_identifier}" needsExecutionTool="false"\n'
        '    canHandleVariableCommunicationStepSize="false" canInterpolateInputs="false"\n'
        '    maxOutputDerivativeOrder="0" canRunAsynchronuously="false" canBeInstantiatedOnlyOncePerProcess="false"\n'
        '    canNotUseMemoryManagementFunctions="false" canGetAndSetFMUstate="true" canSerializeFMUstate="true"\n'
        '    providesDirectionalDerivative="false">\n'
        f"    <SourceFiles>\n{files}\n    </SourceFiles>\n"
        "  </CoSimulation>\n"
        f"{_units(variables)}"
        f'  <DefaultExperiment startTime="0.0" stopTime="{float(stop_time_s)!r}" stepSize="{float(step_size_s)!r}"/>\n'
        f"  <ModelVariables>\n{body}\n  </ModelVariables>\n"
        "  <ModelStructure>\n"
        f"    <Outputs>\n{unknowns}\n    </Outputs>\n"
        f"    <InitialUnknowns>\n{unknowns}\n    </InitialUnknowns>\n"
        "  </ModelStructure>\n"
        "</fmiModelDescription>\n"
    )
