"""The studio's set-point text and per-move metrics: the shared parser and ``analysis.moves``.

The studio's move table uses the tip-at-rest settling definition: settled means
``|theta_t - theta_t*| <= 1 mrad`` and ``|v_tip| <= 3e-4 m/s`` from then on, to the end
of the move (``analysis.moves.TIP_REST_M_S``).
"""

from __future__ import annotations

from flexlink.analysis.moves import TIP_REST_M_S, MoveMetrics
from flexlink.analysis.moves import move_metrics as _move_metrics
from flexlink.config.setpoints import parse_setpoints as _parse_setpoints

SETTLE_V_TIP_M_S = TIP_REST_M_S


def parse_setpoints(text: str, duration_s: float, theta_max_rad: float | None = None) -> list[tuple[float, float]]:
    """The set-point box's text (``--setpoints`` syntax) -> pairs, all inside the simulated ``duration_s``."""
    kwargs = {} if theta_max_rad is None else {"theta_max_rad": theta_max_rad, "range_source": "the model's range"}
    pairs = _parse_setpoints(text, option="set-points", **kwargs)
    if pairs[-1][0] >= duration_s:
        raise ValueError(
            f"set-points: the last move starts at {pairs[-1][0]:g} s, not inside the simulated {duration_s:g} s; "
            "raise the duration"
        )
    return pairs


def move_metrics(result, setpoints: list[tuple[float, float]]) -> tuple[MoveMetrics, ...]:
    """Per-move metrics of ``result`` with the tip-at-rest settling definition."""
    return tuple(_move_metrics(result, setpoints, v_tip_tol_m_s=SETTLE_V_TIP_M_S))
