"""Figures of the paper (Figs. 5, 7-10) and the stage-1 pole map, as matplotlib figures.

Functions take computed data and return a ``Figure``; saving is the caller's job.
"""

from __future__ import annotations

import matplotlib

matplotlib.use("Agg")

import matplotlib.pyplot as plt
import numpy as np
from matplotlib.figure import Figure

from flexlink.analysis.rootlocus import RootLocus
from flexlink.plot.damping_grid import damping_grid
from flexlink.sim.result import SimulationResult


def _pole_axes(ax: plt.Axes, title: str) -> None:
    ax.axvline(0.0, color="0.5", lw=0.8)
    ax.set_xlabel("Re(s) [1/s]")
    ax.set_ylabel("Im(s) [rad/s]")
    ax.set_title(title)
    ax.grid(True, alpha=0.3)


def root_locus_figure(
    locus: RootLocus,
    open_loop: np.ndarray,
    title: str,
    marked_gain: float | None = None,
    marked_poles: np.ndarray | None = None,
    xlim: tuple[float, float] | None = None,
) -> Figure:
    """Root locus (Fig. 5): poles over the gain grid, coloured by gain."""
    fig, ax = plt.subplots(figsize=(7.5, 5.5), layout="constrained")
    gains = np.repeat(locus.gains[:, None], locus.poles.shape[1], axis=1)
    sc = ax.scatter(
        locus.poles.real.ravel(),
        locus.poles.imag.ravel(),
        c=gains.ravel(),
        s=3,
        cmap="viridis",
        label="closed-loop poles over K_p",
    )
    fig.colorbar(sc, ax=ax, label="K_p [V/(m/s)]")
    ax.plot(open_loop.real, open_loop.imag, "kx", ms=8, label="open-loop poles (K_p = 0)")
    if marked_poles is not None:
        ax.plot(marked_poles.real, marked_poles.imag, "o", mfc="none", mec="C3", ms=8, label=f"K_p = {marked_gain:g}")
    _pole_axes(ax, title)
    if xlim is not None:
        ax.set_xlim(*xlim)
    ax.set_ylim(bottom=0.0)
    damping_grid(ax)
    ax.legend(loc="upper left", fontsize=8, framealpha=0.9)
    return fig


def pole_map_figure(sets: dict[str, np.ndarray], title: str, zoom_xlim: tuple[float, float] | None = None) -> Figure:
    """Pole map comparing sets of poles (Fig. 7, stage-1 closed loop), upper half-plane."""
    fig, ax = plt.subplots(figsize=(7.5, 5.0), layout="constrained")
    markers = ["x", "o", "s", "^"]
    for i, (label, p) in enumerate(sets.items()):
        p = np.asarray(p)
        ax.plot(p.real, p.imag, markers[i % 4], mfc="none", ms=8, label=label)
    _pole_axes(ax, title)
    if zoom_xlim is not None:
        ax.set_xlim(*zoom_xlim)
    ax.set_ylim(bottom=0.0)
    damping_grid(ax)
    ax.legend(fontsize=8, framealpha=0.9)
    return fig


def _mark_switch(ax: plt.Axes, result: SimulationResult) -> None:
    for k, t_sw in enumerate(result.switch_times_s):
        ax.axvline(t_sw, color="C3", ls="--", lw=1.0, label="switch to stage 2" if k == 0 else None)


def _time_figure(result: SimulationResult, curves: list[tuple[str, dict]], ylabel: str, title: str) -> Figure:
    """Signals of ``result`` against time, with the switch marked."""
    fig, ax = plt.subplots(figsize=(7.5, 4.5), layout="constrained")
    for name, style in curves:
        ax.plot(result.t, getattr(result, name), **style)
    _mark_switch(ax, result)
    ax.set_xlabel("time [s]")
    ax.set_ylabel(ylabel)
    ax.set_title(title)
    ax.grid(True, alpha=0.3)
    ax.legend()
    return fig


def motor_angle_figure(result: SimulationResult) -> Figure:
    """Fig. 8: motor (and tip) angle for the step."""
    curves = [
        ("reference", {"color": "k", "ls": ":", "lw": 1.0, "label": "set-point theta_t*"}),
        ("theta_m", {"label": "motor angle theta_m"}),
        ("theta_t", {"lw": 0.8, "alpha": 0.8, "label": "tip angle theta_t"}),
    ]
    return _time_figure(result, curves, "angle [rad]", "Motor angle, 0.5 rad step (Fig. 8)")


def coupling_torque_figure(result: SimulationResult) -> Figure:
    """Fig. 9: coupling torque (strain-gauge reading)."""
    curves = [("gamma_coup", {"lw": 0.8, "label": "coupling torque Gamma_coup"})]
    return _time_figure(result, curves, "torque [N m]", "Coupling torque, 0.5 rad step (Fig. 9)")


def tip_speed_figure(with_stage2: SimulationResult, without_stage2: SimulationResult) -> Figure:
    """Fig. 10: tip speed after the switch with and without the PEA stage (linear and log scale)."""
    fig, (ax, ax_log) = plt.subplots(2, 1, figsize=(7.5, 6.5), layout="constrained", sharex=True)
    t_sw = with_stage2.switch_time_s
    for res, label in ((without_stage2, "stage 2 off (motor braked, PEA off)"), (with_stage2, "stage 2 on (PEA)")):
        mask = res.t >= t_sw - 0.2
        ax.plot(res.t[mask] - t_sw, res.v_tip[mask], lw=0.8, label=label)
        ax_log.semilogy(res.t[mask] - t_sw, np.abs(res.v_tip[mask]) + 1e-12, lw=0.8, label=label)
    for a in (ax, ax_log):
        a.axvline(0.0, color="C3", ls="--", lw=1.0, label="switch")
        a.axvspan(1.5, 2.0, color="0.85", label="1.5-2.0 s after switch")
        a.grid(True, alpha=0.3)
    ax.set_ylabel("tip speed v_tip [m/s]")
    ax_log.set_ylabel("|v_tip| [m/s]")
    ax_log.set_ylim(bottom=1e-7)
    ax_log.set_xlabel("time after the switch [s]")
    ax.set_title("Tip speed with and without the second stage (Fig. 10)")
    ax.legend(fontsize=8)
    return fig
