"""Controllers a user would pick instead of the two-stage scheme, with its ``step(measurement) -> command`` interface.

``baseline_factories`` builds, for one link model, a fresh-controller factory per
baseline (name -> callable), so every run starts at rest:

* ``stage 1 only``: the paper's motor passivity control (Fig. 3), PEA unused;
* ``paper two-stage``: eqs. (22)-(27) with the guarded switch (Fig. 6);
* ``tuned two-stage``: a controller from ``flexlink tune`` (when given), and
  ``tuned stage 1 only``: the same with its PEA unused, which shows what stage 2 adds;
* ``rigid PD``: ``flexlink.control.baselines.pd``;
* ``ZVD shaper + servo``: ``flexlink.control.baselines.shaping`` (ZVD on modes 1 and 2);
* ``LQG (motor)``, ``LQG (motor + PEA)``: ``flexlink.control.baselines.lqg``;
* ``simultaneous hybrid``: ``flexlink.control.baselines.hybrid``.

The two-stage ones are ``TwoStageController`` and run everywhere (``simulate``, the
compiled kernel and batches, the real-time loop, the C export). The others run in
``flexlink.simulate`` and, having the same interface, in the host-side real-time loop
(``flexlink.runtime.loop``); the compiled kernel and the C export implement the
two-stage controller only, so these baselines are not compiled or exported.
"""

from __future__ import annotations

from collections.abc import Callable

from flexlink.control.baselines.hybrid import SimultaneousHybrid
from flexlink.control.baselines.lqg import LQGController, design_lqg
from flexlink.control.baselines.pd import PDParameters, RigidPD
from flexlink.control.baselines.shaping import ShapedServo, design_shaper
from flexlink.control.controller import TwoStageController
from flexlink.control.parameters import ControllerParameters
from flexlink.model.identified import IdentifiedLink
from flexlink.model.plant import FlexibleLinkPlant

Factory = Callable[[], object]
TWO_STAGE = ("paper two-stage", "tuned two-stage")


def baseline_factories(
    ident: IdentifiedLink,
    plant: FlexibleLinkPlant,
    paper: ControllerParameters,
    tuned: ControllerParameters | None = None,
) -> dict[str, Factory]:
    """Name -> factory of a fresh controller, every baseline designed for ``ident`` / ``plant``."""
    ts = paper.sample_time_s
    V_m_max, V_p_max = paper.V_m_max, paper.V_p_max
    pd = PDParameters.rigid(ident.motor_gain, ident.motor_pole)
    shaper = design_shaper(ident, "zvd", (1, 2) if ident.n_modes >= 2 else (1,))
    lqg_m = design_lqg(plant, ts, use_pea=False)
    lqg_mp = design_lqg(plant, ts, use_pea=True)
    out: dict[str, Factory] = {
        "stage 1 only": lambda: TwoStageController(paper, stage2_enabled=False),
        "paper two-stage": lambda: TwoStageController(paper),
    }
    if tuned is not None:
        out["tuned two-stage"] = lambda: TwoStageController(tuned)
        out["tuned stage 1 only"] = lambda: TwoStageController(tuned, stage2_enabled=False)
    out |= {
        "rigid PD": lambda: RigidPD(pd, ts, V_m_max, paper.method),
        "ZVD shaper + servo": lambda: ShapedServo(
            paper.servo, shaper, paper.decoupling_V_per_N_m, ts, V_m_max, paper.method
        ),
        "LQG (motor)": lambda: LQGController(lqg_m, V_m_max, V_p_max),
        "LQG (motor + PEA)": lambda: LQGController(lqg_mp, V_m_max, V_p_max),
        "simultaneous hybrid": lambda: SimultaneousHybrid(paper),
    }
    return out


__all__ = ["TWO_STAGE", "Factory", "baseline_factories"]
