"""Export the two-stage controller and its safety supervisor to C.

``export_c(params, out_dir)`` writes ``flexlink_controller.h``, ``flexlink_controller.c``,
the generated ``flexlink_parameters.h`` and ``README.md``: a state struct, init,
set-point and step functions of

- the bare controller (``flexlink_controller_step``): decoupling and both stages
  (eqs. 12, 22-27), the supervisor with both switching rules (eq. 20, paper and
  guarded), the brake, the done criterion and the controller's own clips; and
- the full safety supervisor around it (``flexlink_step``): every check, reaction and
  latch of ``flexlink.control.safety``, then the command limiting, last.

The two C files are fixed sources shipped in the package (``flexlink/export/c/``); only
``flexlink_parameters.h`` depends on the design. Its coefficients are those of
``TwoStageController(params)`` (the same discretisation code), written with
``repr(float)`` so that the C compiler reads the very same doubles. Durations are
turned into samples here, by the same functions as in Python. No allocation; no libm
beyond ``fabs``; finiteness is tested with comparisons (``x == x`` and against
+/-DBL_MAX).
"""

from __future__ import annotations

from dataclasses import dataclass
from importlib import resources
from pathlib import Path
from string import Template

from flexlink.control.controller import TwoStageController
from flexlink.control.parameters import ControllerParameters
from flexlink.control.safety_policy import SafetyConfig, SafetyLimits
from flexlink.export.parameters import PARAMETERS_NAME, c_double, render_parameters

HEADER_NAME = "flexlink_controller.h"
SOURCE_NAME = "flexlink_controller.c"
README_NAME = "README.md"
C_SOURCES = (HEADER_NAME, SOURCE_NAME)

__all__ = ["ExportedFiles", "c_double", "c_source", "export_c", "render"]


@dataclass(frozen=True)
class ExportedFiles:
    header: Path
    source: Path
    readme: Path
    parameters: Path | None = None


def c_source(name: str, folder: str = "c") -> str:
    """Text of a C file shipped in the package (``flexlink/export/<folder>/``)."""
    return resources.files("flexlink.export").joinpath(folder, name).read_text()


def version() -> str:
    try:
        from importlib.metadata import version as _v

        return _v("flexlink")
    except Exception:  # not installed: a source checkout
        return "(source)"


def render(
    params: ControllerParameters, safety_config: SafetyConfig | None = None, stage2_enabled: bool = True
) -> dict[str, str]:
    """The exported files' text, by name."""
    ctrl = TwoStageController(params, stage2_enabled=stage2_enabled)
    lim = SafetyLimits.from_config(safety_config or SafetyConfig(), params)
    summary = (
        f"Ts = {params.sample_time_s!r} s ({params.method}), {len(ctrl.stage2.filters)} piezo filters, "
        f"switching rule {params.switching.rule!r}, V_m_max = {params.V_m_max!r} V, V_p_max = {params.V_p_max!r} V."
    )
    fields = {
        "version": version(),
        "summary": summary,
        "sample_time_s": c_double(params.sample_time_s),
        "method": params.method,
    }
    from flexlink.export.readme import README

    texts = {name: c_source(name) for name in C_SOURCES}
    texts[PARAMETERS_NAME] = render_parameters(ctrl, lim, stage2_enabled, fields["version"], summary)
    texts[README_NAME] = Template(README).substitute(fields)
    return texts


def export_c(
    params: ControllerParameters,
    out_dir: str | Path,
    safety_config: SafetyConfig | None = None,
    stage2_enabled: bool = True,
) -> ExportedFiles:
    """Write ``flexlink_controller.h/.c``, ``flexlink_parameters.h`` and ``README.md`` into ``out_dir``."""
    out = Path(out_dir)
    if out.exists() and not out.is_dir():
        raise ValueError(f"--out must be a directory, but {out} is a file")
    texts = render(params, safety_config, stage2_enabled)
    out.mkdir(parents=True, exist_ok=True)
    for name, text in texts.items():
        (out / name).write_text(text)
    return ExportedFiles(out / HEADER_NAME, out / SOURCE_NAME, out / README_NAME, out / PARAMETERS_NAME)
