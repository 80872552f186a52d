"""The studio's Tune action: ``flexlink tune`` started from the page's controller.

Same search as the command (``flexlink.tune``: CMA-ES over the scheme's parameters,
every candidate scored by the batch kernel on the nominal plant, payload variants and
the truth rig), with the page's current controller as the reference. The result becomes
the page's new starting point (``LiveDesigner.with_defaults``).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

from flexlink.control.parameters import ControllerParameters
from flexlink.studio.live import Knobs, LiveDesigner


@dataclass(frozen=True)
class TuneOutcome:
    """The tuned controller, its score [s] (tip settling) and the reference's, and the simulations run."""

    parameters: ControllerParameters
    best_score_s: float
    reference_score_s: float
    n_simulations: int


def tune_page(
    designer: LiveDesigner,
    knobs: Knobs,
    generations: int,
    popsize: int = 12,
    seed: int = 1,
    progress: Callable[[int, float], None] | None = None,
) -> TuneOutcome:
    """Run the tuner from the controller of ``knobs`` on the designer's model."""
    from flexlink.tune.optimize import TuneSettings, tune
    from flexlink.tune.space import TuneSpace
    from flexlink.tune.variants import robust_set

    if designer.extras is None:
        raise ValueError("tune needs a model loaded from a file or 'paper' (its physics gives the robust set)")
    reference = designer.parameters(knobs)
    ident = designer.ident
    cases = robust_set(ident, designer.extras)
    space = TuneSpace(reference, ident.motor_gain, ident.motor_pole)
    settings = TuneSettings(step_rad=0.5, generations=int(generations), popsize=int(popsize), seed=int(seed))
    result = tune(space, cases, settings, progress)
    return TuneOutcome(result.best_parameters, result.best_score, result.reference_score, result.n_simulations)
