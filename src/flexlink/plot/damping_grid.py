"""A damping grid for s-plane plots: rays of constant damping ratio, labelled where they leave the frame."""

from __future__ import annotations

import math

import numpy as np

DAMPING_RATIOS = (0.02, 0.05, 0.1, 0.2, 0.4, 0.7)


def damping_grid(ax, zetas: tuple[float, ...] = DAMPING_RATIOS, color: str = "0.75") -> None:
    """Draw ``s = w (-zeta + i sqrt(1 - zeta^2))`` for each ``zeta`` inside the current limits (kept).

    Call it after the axis limits are set. Works on linear axes with the origin's left
    half-plane in view; labels sit on the frame, inside it.
    """
    x0, x1 = ax.get_xlim()
    y0, y1 = ax.get_ylim()
    if x0 >= 0 or y1 <= 0:
        return
    placed: list[tuple[float, float]] = []  # label positions in axes fractions
    for z in zetas:
        c, s = -z, math.sqrt(1.0 - z * z)
        # the ray leaves the frame at the left edge or the top edge, whichever comes first
        reach = min(x0 / c, y1 / s)
        ax.plot([0.0, reach * c], [0.0, reach * s], color=color, lw=0.7, ls="-", zorder=0)
        xe, ye = reach * c, reach * s
        ha = "left" if math.isclose(xe, x0, rel_tol=1e-9) else "center"
        va = "top" if math.isclose(ye, y1, rel_tol=1e-9) else "bottom"
        xt = xe + 0.01 * (x1 - x0) if ha == "left" else xe
        yt = ye - 0.01 * (y1 - y0) if va == "top" else ye
        frac = ((xt - x0) / (x1 - x0), (yt - y0) / (y1 - y0))
        if all(abs(frac[0] - u) + abs(frac[1] - v) > 0.09 for u, v in placed):
            ax.text(xt, yt, f"ζ={z:g}", color="0.45", fontsize=7, ha=ha, va=va, zorder=0, clip_on=True)
            placed.append(frac)
    ax.set_xlim(x0, x1)
    ax.set_ylim(y0, y1)


def frame_poles(poles: np.ndarray, far: float = 8.0) -> tuple[np.ndarray, np.ndarray]:
    """Split poles into those to show and those far to the left (``|Re| > far x`` the 80th percentile)."""
    p = np.asarray(poles)
    if p.size == 0:
        return p, p
    scale = max(float(np.percentile(np.abs(p.real), 80)), 1e-9)
    off = np.abs(p.real) > far * scale
    return p[~off], p[off]
