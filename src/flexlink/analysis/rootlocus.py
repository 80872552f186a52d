"""Root loci by state-space eigenvalues over a gain grid (Fig. 5).

python-control's ``root_locus`` works on polynomials; the stage-2 loop is 16th order
with poles spread over three decades, where polynomial roots are unreliable
(docs/paper-notes.md). Here the closed loop is rebuilt for each gain and its state matrix
eigenvalues are taken.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import control as ct
import numpy as np

from flexlink.analysis.loops import poles


@dataclass(frozen=True)
class RootLocus:
    """Closed-loop poles ``(len(gains), n_poles)`` for each gain."""

    gains: np.ndarray
    poles: np.ndarray

    def max_real(self) -> np.ndarray:
        return self.poles.real.max(axis=1)


def root_locus(closed_loop_at: Callable[[float], ct.StateSpace], gains: np.ndarray) -> RootLocus:
    """Poles of ``closed_loop_at(k)`` for every ``k`` in ``gains``."""
    gains = np.asarray(gains, dtype=float)
    rows = [np.sort_complex(poles(closed_loop_at(float(k)))) for k in gains]
    return RootLocus(gains=gains, poles=np.array(rows))
