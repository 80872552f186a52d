"""Following closed-loop poles by continuity along a gain path (root-locus bookkeeping).

"The first-mode poles" or "mode 3's poles" of a closed loop are defined by where they
come from: the eigenvalues of ``A(t)`` are followed from ``t = 0`` (loop open, poles
known) to ``t = 1`` (the design) in steps small enough that each pole's match is
unambiguous. Poles sharing a group label (a double pole, a conjugate pair, a set that
exchanges members on the way) need not be told apart; only moves between groups must
be unambiguous.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence

import numpy as np
from scipy.optimize import linear_sum_assignment

MatrixPath = Callable[[float], np.ndarray]


def label_poles(p0: np.ndarray, groups: Sequence[tuple[int, np.ndarray]]) -> np.ndarray:
    """Group label of each pole of ``p0``: ``groups`` lists ``(label, expected poles)``.

    Expected poles are matched to ``p0`` by minimum total distance; unmatched poles
    get label ``-1 - index`` (each its own group).
    """
    labels = -1 - np.arange(p0.size)
    targets = np.concatenate([np.asarray(t, dtype=complex) for _, t in groups])
    owner = np.concatenate([[lab] * len(t) for lab, t in groups])
    rows, cols = linear_sum_assignment(np.abs(p0[:, None] - targets[None, :]))
    labels[rows] = owner[cols]
    return labels


def follow(
    matrix_at: MatrixPath,
    labels: np.ndarray,
    p0: np.ndarray,
    first_step: float = 0.1,
    max_step: float = 0.5,
    min_step: float = 1e-7,
    ratio: float = 0.3,
    max_evals: int = 4000,
) -> np.ndarray:
    """Eigenvalues of ``matrix_at(1)`` ordered like ``p0`` (the eigenvalues at ``t = 0``).

    A step is accepted when every pole moved less than ``ratio`` times its distance to
    the nearest pole of another group; otherwise it is halved. The cost is bounded:
    poles of different groups closer than ``1e-9`` of the spectrum's scale count as
    that far apart (coincident poles of independent subsystems would otherwise stall
    the path), and after ``max_evals`` eigenvalue solves every remaining step is
    accepted (matches stay by minimum total distance).
    """
    prev = np.asarray(p0, dtype=complex)
    other = labels[:, None] != labels[None, :]
    floor = 1e-9 * max(float(np.max(np.abs(prev))), 1.0) if prev.size else 0.0
    t, dt = 0.0, first_step
    evals = 0
    while t < 1.0:
        evals += 1
        t_next = min(1.0, t + dt)
        new = np.linalg.eigvals(matrix_at(t_next))
        dist = np.abs(prev[:, None] - new[None, :])
        rows, cols = linear_sum_assignment(dist)
        order = np.empty_like(cols)
        order[rows] = cols
        moved = dist[np.arange(prev.size), order]
        sep = np.abs(prev[:, None] - prev[None, :])
        sep = np.maximum(np.where(other, sep, np.inf).min(axis=1), floor)
        if np.any(moved > ratio * sep) and dt > min_step and evals < max_evals:
            dt *= 0.5
            continue
        prev, t = new[order], t_next
        dt = min(1.5 * dt, max_step)
    return prev


def damping_ratio(p: np.ndarray) -> np.ndarray:
    """``-Re p / |p|`` (1 at the origin)."""
    p = np.asarray(p, dtype=complex)
    mag = np.abs(p)
    return np.where(mag > 0, -p.real / np.where(mag > 0, mag, 1.0), 1.0)


def upper(p: np.ndarray, tol: float = 1e-9) -> np.ndarray:
    """Poles with ``Im >= 0`` (one of each conjugate pair), sorted by magnitude."""
    p = np.asarray(p, dtype=complex)
    keep = p[p.imag >= -tol]
    return keep[np.argsort(np.abs(keep), kind="stable")]


def as_pairs(p: np.ndarray) -> list[list[float]]:
    """``[[re, im], ...]`` with ``im >= 0`` (one of each conjugate pair), for JSON."""
    return [[float(z.real), float(abs(z.imag))] for z in upper(p)]
