"""System identification of a flexible link: experiments, logs, fits of eqs. (21), (24), (26).

``flexlink.identify(motor_log, piezo_log, n_modes=None)`` is ``api.identify``: the package
itself is callable, so that the function and its modules share the name.
"""

import sys
import types

from flexlink.identify.api import IdentificationWarning, identify, identify_details
from flexlink.identify.result import IdentifiedLinkEstimate, ModeUncertainty, Uncertainty

__all__ = [
    "IdentificationWarning",
    "IdentifiedLinkEstimate",
    "ModeUncertainty",
    "Uncertainty",
    "identify",
    "identify_details",
]


class _CallableModule(types.ModuleType):
    """``flexlink.identify(...)`` calls ``identify``; ``flexlink.identify.<name>`` is still the package."""

    def __call__(self, *args: object, **kwargs: object) -> IdentifiedLinkEstimate:
        return identify(*args, **kwargs)  # type: ignore[arg-type]


sys.modules[__name__].__class__ = _CallableModule
