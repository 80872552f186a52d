"""``documentation/index.html`` of the flexlink FMUs (a short page; docs/fmi.md has the rest)."""

from __future__ import annotations

from html import escape

from flexlink.control.parameters import ControllerParameters
from flexlink.model.plant import FlexibleLinkPlant

_PAGE = """<!DOCTYPE html>
<html><head><meta charset="utf-8"><title>{title}</title></head>
<body><h1>{title}</h1>
{body}
<p>Exported by flexlink (see its documentation, docs/fmi.md, for importing into Simulink,
OpenModelica and Python).</p>
</body></html>
"""


def controller_documentation(params: ControllerParameters) -> str:
    body = (
        "<p>Two-stage controller (DC motor, then PEA) of a single-link flexible manipulator with its "
        "safety supervisor. Communication step = sample time "
        f"{escape(repr(params.sample_time_s))} s. At each communication point set the inputs, read the "
        "command (direct feedthrough), then step the plant with it over the next interval.</p>"
        "<p>A new value of theta_t_ref starts a move (or retargets the move in stage 1).</p>"
    )
    return _PAGE.format(title="flexlink two-stage controller", body=body)


def rig_documentation(plant: FlexibleLinkPlant, sample_time_s: float) -> str:
    body = (
        f"<p>Rig model '{escape(plant.name)}': DC motor with stick-slip friction and brake, "
        f"{plant.link.n_modes} link modes, PEA. Inputs are held over each step (zero-order hold); the "
        f"internal step is exact ({escape(repr(sample_time_s))} s, friction events located to "
        "Ts/2^20). Connect the set-point to theta_t_aim for the vibrometer.</p>"
    )
    return _PAGE.format(title=f"flexlink rig ({escape(plant.name)})", body=body)
