"""Export the two-stage controller and its safety supervisor to C.

``export_c(params, out_dir)`` writes ``flexlink_controller.h``, ``flexlink_controller.c``
and ``README.md``: a state struct, init, set-point and step functions of

- the bare controller (``flexlink_controller_step``): decoupling and both stages
  (eqs. 12, 22-27), the supervisor with both switching rules (eq. 20, paper and
  guarded), the brake, the done criterion and the controller's own clips; and
- the full safety supervisor around it (``flexlink_step``): every check, reaction and
  latch of ``flexlink.control.safety``, then the command limiting, last.

The discrete coefficients are those of ``TwoStageController(params)`` (the same
discretisation code), written with ``repr(float)`` so that the C compiler reads the
very same doubles. Durations are turned into samples here, by the same functions as
in Python. No allocation; no libm beyond ``fabs``; finiteness is tested with
comparisons (``x == x`` and against +/-DBL_MAX).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from string import Template

from flexlink.control.blocks import SecondOrderSection
from flexlink.control.controller import TwoStageController
from flexlink.control.parameters import ControllerParameters
from flexlink.control.safety_policy import POLICY, FaultCode, SafetyConfig, SafetyLimits
from flexlink.export import templates

HEADER_NAME = "flexlink_controller.h"
SOURCE_NAME = "flexlink_controller.c"
README_NAME = "README.md"


@dataclass(frozen=True)
class ExportedFiles:
    header: Path
    source: Path
    readme: Path


def c_double(x: float) -> str:
    """A C literal that parses to exactly ``x`` (``repr`` is the shortest round-trip form)."""
    x = float(x)
    if x != x or x in (float("inf"), float("-inf")):
        raise ValueError(f"cannot export a non-finite coefficient, got {x!r}")
    text = repr(x)
    return text if any(ch in text for ch in ".e") else text + ".0"


def _sos(name: str, block: SecondOrderSection, what: str) -> str:
    values = ", ".join(c_double(v) for v in (block.b0, block.b1, block.b2, block.a1, block.a2))
    return f"static const double {name}[5] = {{{values}}}; /* {what}: b0 b1 b2 a1 a2 */"


def _version() -> str:
    try:
        from importlib.metadata import version

        return version("flexlink")
    except Exception:  # not installed: a source checkout
        return "(source)"


def _coefficients(ctrl: TwoStageController, stage2_enabled: bool) -> str:
    p, st1, st2, sup = ctrl.params, ctrl.stage1, ctrl.stage2, ctrl.supervisor
    piezo = ",\n".join(
        "    {" + ", ".join(c_double(v) for v in (f.b0, f.b1, f.b2, f.a1, f.a2)) + "}" for f in st2.filters
    )
    lines = [
        _sos("OUTER", st1.outer, "C(z), eq. (25)"),
        _sos("C1", st1.c1, "C1(z), eq. (22)"),
        _sos("C2", st1.c2, "C2(z), eq. (23)"),
        f"static const double PIEZO[{len(st2.filters)}][5] = {{ /* F_i(z), eq. (27) */\n{piezo}\n}};",
        f"static const double KP = {c_double(st2.kp)};",
        f"static const double DECOUPLING_V_PER_N_M = {c_double(st1.decoupling_V_per_N_m)}; /* 1/(n K_m), eq. (12) */",
        f"static const double V_M_MAX = {c_double(p.V_m_max)};",
        f"static const double V_P_MAX = {c_double(p.V_p_max)};",
        f"static const double MU_TIMES_N = {c_double(sup.mu * sup.N)}; /* eq. (20): sum of N |V_m| <= mu N */",
        f"static const double POSITION_TOL_RAD = {c_double(sup.position_tol_rad)};",
        f"static const double DONE_V_TIP_M_S = {c_double(sup.done_v_tip_m_s)};",
        f"#define GUARDED {int(sup.guarded)} /* switching rule: {p.switching.rule} */",
        f"#define HOLD_SAMPLES {sup.hold_samples}L",
        f"#define BRAKE_SAMPLES {sup.brake_samples}L",
        f"#define DONE_HOLD_SAMPLES {sup.done_hold_samples}L",
        f"#define STAGE2_TIMEOUT_SAMPLES {sup.stage2_timeout_samples}L",
        f"#define STAGE2_ENABLED {int(stage2_enabled)}",
    ]
    return "\n".join(lines)


def _limits(lim: SafetyLimits) -> str:
    doubles = (
        "theta_m_max_age_s",
        "gamma_coup_max_age_s",
        "v_tip_max_age_s",
        "clock_tolerance_s",
        "theta_m_range_rad",
        "gamma_coup_range_N_m",
        "v_tip_range_m_s",
        "stall_V",
        "stall_tol_rad",
        "envelope_margin_rad",
    )
    ints = ("hold_max_samples", "saturation_samples", "max_lost", "max_overruns")
    lines = [f"static const double {name.upper()} = {c_double(getattr(lim, name))};" for name in doubles]
    lines += [f"#define {name.upper()} {int(getattr(lim, name))}L" for name in ints]
    return "\n".join(lines)


def _policy() -> str:
    rows = ["    {0, 0, 0, 0, 0}, /* NONE */"]
    for code in tuple(FaultCode)[1:]:
        rows.append("    {" + ", ".join(str(int(r)) for r in POLICY[code]) + f"}}, /* {code.name} */")
    return "\n".join(rows)


def render(
    params: ControllerParameters, safety_config: SafetyConfig | None = None, stage2_enabled: bool = True
) -> dict[str, str]:
    """The three files' text, by name."""
    ctrl = TwoStageController(params, stage2_enabled=stage2_enabled)
    lim = SafetyLimits.from_config(safety_config or SafetyConfig(), params)
    summary = (
        f"Ts = {params.sample_time_s!r} s ({params.method}), {len(ctrl.stage2.filters)} piezo filters, "
        f"switching rule {params.switching.rule!r}, V_m_max = {params.V_m_max!r} V, V_p_max = {params.V_p_max!r} V."
    )
    fields = {
        "version": _version(),
        "summary": summary,
        "sample_time_s": c_double(params.sample_time_s),
        "method": params.method,
        "n_filters": str(len(ctrl.stage2.filters)),
        "switch_n": str(ctrl.supervisor.N),
        "lost_window": str(lim.lost_window),
        "overrun_window": str(lim.overrun_window),
        "stall_samples": str(lim.stall_samples),
        "n_codes": str(len(FaultCode)),
        "code_enum": ",\n".join(f"    FLEXLINK_CODE_{c.name} = {int(c)}" for c in FaultCode),
        "coefficients": _coefficients(ctrl, stage2_enabled),
        "limits": _limits(lim),
        "policy": _policy(),
    }
    from flexlink.export.readme import README

    return {
        HEADER_NAME: Template(templates.HEADER).substitute(fields),
        SOURCE_NAME: Template(templates.SOURCE).substitute(fields),
        README_NAME: Template(README).substitute(fields),
    }


def export_c(
    params: ControllerParameters,
    out_dir: str | Path,
    safety_config: SafetyConfig | None = None,
    stage2_enabled: bool = True,
) -> ExportedFiles:
    """Write ``flexlink_controller.h/.c`` and ``README.md`` into ``out_dir`` (created if missing)."""
    out = Path(out_dir)
    if out.exists() and not out.is_dir():
        raise ValueError(f"--out must be a directory, but {out} is a file")
    texts = render(params, safety_config, stage2_enabled)
    out.mkdir(parents=True, exist_ok=True)
    for name, text in texts.items():
        (out / name).write_text(text)
    return ExportedFiles(out / HEADER_NAME, out / SOURCE_NAME, out / README_NAME)
