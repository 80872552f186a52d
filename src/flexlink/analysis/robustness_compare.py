"""The paper's controller and flexlink's robust design side by side on a user's truth rig.

``truth_physical(model)`` gives the physical link the truth rig is built from: the
paper's calibrated link (``"paper"``), a physical-parameter file as it is, or an
identified model file calibrated by beam theory (``flexlink.model.calibrate``).
``side_by_side`` runs the linear checks of the study (``robustness.linear_case``:
stage 1 and stage 2 continuous, stage 2 sampled with the rig's delay) for each
controller and mode count, and the damping stage 2 gives the identified modes.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import numpy as np

from flexlink.analysis import loops
from flexlink.analysis.robustness import linear_case
from flexlink.control.parameters import ControllerParameters
from flexlink.design.verify import paired_damping
from flexlink.model.calibrate import calibrate, paper_physical_parameters
from flexlink.model.identified import IdentifiedLink
from flexlink.model.physical import PhysicalParameters, physical_platform


def truth_physical(model: str) -> tuple[PhysicalParameters, IdentifiedLink, object]:
    """Physical link, identified model and model extras of ``--model`` (module docstring)."""
    from flexlink.config.model_file import _is_physical_file, resolve_model
    from flexlink.model.physical_file import load_physical_parameters

    ident, extras = resolve_model(model)
    if model == "paper":
        return paper_physical_parameters(), ident, extras
    if _is_physical_file(Path(model)):
        return load_physical_parameters(model), ident, extras
    return calibrate(ident).params, ident, extras


def side_by_side(
    physical: PhysicalParameters,
    n_identified: int,
    controllers: dict[str, ControllerParameters],
    n_modes: Sequence[int] = (4, 6, 8, 12),
    delay_samples: int = 1,
) -> list[dict[str, object]]:
    """One row per controller and mode count (module docstring)."""
    rows = []
    counts = sorted({max(int(n), n_identified) for n in n_modes})
    for name, params in controllers.items():
        for n in counts:
            plant = physical_platform(physical.replace(n_modes=n))
            case = linear_case(plant, params, delay_samples)
            s2 = loops.poles(loops.stage2_closed_loop(loops.stage2_plant_rig(plant), params.piezo))
            k = n_identified
            ident_damping = paired_damping(s2, plant.link.omega_rad_s[:k], plant.link.zeta[:k])
            rows.append(
                {
                    "controller": name,
                    "n_modes": int(plant.link.omega_rad_s.size),
                    "kp": params.piezo.kp,
                    "stage1_stable": case["stage1_stable"],
                    "stage2_stable": case["stage2_stable"],
                    "stage2_sampled_stable": case["stage2_sampled_stable"],
                    "stage2_min_damping": case["stage2_min_damping"],
                    "stage2_identified_min_damping": float(np.min(ident_damping)),
                }
            )
    return rows


def side_by_side_lines(rows: list[dict[str, object]], delay_samples: int = 1) -> list[str]:
    """Markdown table of ``side_by_side``."""

    def yn(flag: bool) -> str:
        return "yes" if flag else "**NO**"

    lines = [
        "## The paper's controller and flexlink's robust design side by side",
        "",
        f"Linear loops on the truth rig, nominal payload (stage 2 sampled with a {delay_samples}-sample delay).",
        "",
        "| controller | modes | K_p | stage 1 stable | stage 2 stable | stage 2 sampled stable | "
        "min damping, identified modes | min damping, all modes |",
        "| --- | --- | --- | --- | --- | --- | --- | --- |",
    ]
    for r in rows:
        lines.append(
            f"| {r['controller']} | {r['n_modes']} | {r['kp']:.4g} | {yn(r['stage1_stable'])} | "
            f"{yn(r['stage2_stable'])} | {yn(r['stage2_sampled_stable'])} | "
            f"{r['stage2_identified_min_damping']:.4f} | {r['stage2_min_damping']:.4f} |"
        )
    return [*lines, ""]
