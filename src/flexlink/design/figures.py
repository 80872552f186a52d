"""Figures of a design: root loci, pole maps, the criterion map, step responses, loop responses.

Every function takes the ``DesignReport`` and the ``matplotlib.pyplot`` module (the
caller picks a non-interactive backend) and returns a figure with labelled axes.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from flexlink.design.design import DesignReport
from flexlink.design.figures_loops import fig_margins
from flexlink.design.figures_spillover import fig_spillover_locus
from flexlink.design.outer import PAPER_OUTER, Stage1Poles, stage1_matrix
from flexlink.design.piezo import objective, stage2_matrix
from flexlink.design.switching import stage1_only_run
from flexlink.design.tracking import upper
from flexlink.plot.damping_grid import damping_grid, frame_poles


def _locus(ax, points: np.ndarray, gains: np.ndarray, label: str, cmap: str = "viridis"):
    g = np.repeat(gains, points.shape[1])
    return ax.scatter(points.real.ravel(), points.imag.ravel(), c=g, s=3, cmap=cmap, label=label)


def fig_stage1_locus(report: DesignReport, plt):
    ident, servo = report.ident, report.parameters.servo
    tracker = Stage1Poles(ident, servo)
    kc, lam = report.parameters.outer.Kc, report.parameters.outer.lam
    gains = np.linspace(0.0, 3.0 * kc, 240)
    pts = np.array([np.linalg.eigvals(stage1_matrix(ident, servo, k, lam)) for k in gains])
    fig, ax = plt.subplots(figsize=(7, 5.5))
    sc = _locus(ax, pts, gains, f"poles, Kc from 0 to 3 x design (lambda = {lam:.3g})")
    p0 = tracker.p0
    ax.plot(p0.real, p0.imag, "kx", ms=8, label="Kc = 0 (servo and open-loop modes)")
    p = report.stage1_poles
    first = report.first_mode_poles
    ax.plot(p.real, p.imag, "o", mfc="none", mec="r", ms=8, label=f"design Kc = {kc:.3g}")
    ax.plot(first.real, first.imag, "o", color="r", ms=5, label="first-mode poles (criterion)")
    pp = tracker(PAPER_OUTER.Kc, PAPER_OUTER.lam)
    ax.plot(pp.real, pp.imag, "^", mfc="none", mec="tab:orange", ms=8, label="paper Kc = 0.84, lambda = 4.76")
    w2 = ident.omega_rad_s[min(1, ident.n_modes - 1)]
    rmax = 3.0 * report.servo.dominant_pole_rad_s
    imax = 1.3 * w2 if ident.n_modes > 1 else 3 * ident.omega_rad_s[0]
    ax.axvline(-report.outer.criterion_per_s, color="r", ls=":", lw=1, label="criterion (slowest first-mode decay)")
    ax.set_xlim(-rmax, 0.05 * rmax)
    ax.set_ylim(0.0, imax)
    damping_grid(ax)
    ax.set_xlabel("Re s [1/s]")
    ax.set_ylabel("Im s [rad/s]")
    ax.set_title("Stage 1 root locus in Kc (servo fast pair near -a off the left edge)")
    fig.colorbar(sc, ax=ax, label="Kc [rad / (N m)]")
    ax.legend(fontsize=7, loc="upper left")
    ax.grid(alpha=0.3)
    return fig


def _smooth(gk: np.ndarray, gl: np.ndarray, crit: np.ndarray, factor: int = 4):
    """The criterion on a grid ``factor`` times finer (bicubic in log Kc, log lambda) where it is all stable."""
    if np.any(~np.isfinite(crit)) or np.any(crit <= 0) or min(crit.shape) < 4:
        return gk, gl, crit
    from scipy.interpolate import RectBivariateSpline

    lk, ll = np.log(gk), np.log(gl)
    spline = RectBivariateSpline(lk, ll, crit, kx=3, ky=3)
    fk = np.linspace(lk[0], lk[-1], factor * lk.size)
    fl = np.linspace(ll[0], ll[-1], factor * ll.size)
    return np.exp(fk), np.exp(fl), np.maximum(spline(fk, fl), 0.0)


def fig_outer_criterion(report: DesignReport, plt):
    """The criterion over the search grid (cells as evaluated), and smooth contours around the optimum."""
    od = report.outer
    tracker = Stage1Poles(report.ident, report.parameters.servo)
    kc0, lam0 = od.parameters.Kc, od.parameters.lam
    kcs = [kc0, PAPER_OUTER.Kc]
    lams = [lam0, PAPER_OUTER.lam]
    fine_kc = np.geomspace(min(kcs) / 2.0, max(kcs) * 2.0, 31)
    fine_lam = np.geomspace(min(lams) / 2.0, max(lams) * 2.0, 31)
    fine = np.array([[tracker.criterion(k, lam) for lam in fine_lam] for k in fine_kc])
    grids = [(fine_kc, fine_lam, fine, "around the optimum and the paper's pair", True)]
    if od.grid_criterion.size:
        grids.insert(0, (od.grid_Kc, od.grid_lambda, od.grid_criterion, "search grid, cell per evaluation", False))
    fig, axes = plt.subplots(1, len(grids), figsize=(6.4 * len(grids), 5.2), squeeze=False, layout="constrained")
    for ax, (gk, gl, crit, what, smooth) in zip(axes[0], grids, strict=True):
        z = np.where(crit > 0, crit, np.nan)
        if smooth:
            sk, sl, sz = _smooth(gk, gl, z)
            cs = ax.contourf(sk, sl, sz.T, levels=24, cmap="viridis")
            ax.contour(sk, sl, sz.T, levels=cs.levels[::4], colors="w", linewidths=0.4, alpha=0.6)
        else:
            cs = ax.pcolormesh(gk, gl, z.T, shading="nearest", cmap="viridis")
        fig.colorbar(cs, ax=ax, label="criterion: min |Re p| of the first-mode poles [1/s]")
        label = "fixed" if od.fixed else "optimum"
        ax.plot(kc0, lam0, "r*", ms=14, label=f"{label} ({kc0:.3g}, {lam0:.3g}): {od.criterion_per_s:.3g} 1/s")
        ax.plot(
            PAPER_OUTER.Kc,
            PAPER_OUTER.lam,
            "^",
            color="tab:orange",
            ms=10,
            label=f"paper (0.84, 4.76): {od.paper_criterion_per_s:.3g} 1/s",
        )
        if np.any(np.isnan(z)):
            ax.fill_between([], [], facecolor="w", edgecolor="k", lw=0.6, label="unstable (blank)")
        ax.set_xscale("log")
        ax.set_yscale("log")
        ax.set_xlabel("Kc [rad / (N m)]")
        ax.set_ylabel("lambda [1/s]")
        ax.set_title(f"Outer-loop criterion, {what}", fontsize=9)
        ax.legend(fontsize=7, loc="lower left")
    return fig


def fig_stage2_locus(report: DesignReport, plt):
    ident, piezo = report.ident, report.parameters.piezo
    hi = report.piezo.stable_kp_range[1]
    top = min(1.3 * hi, 5 * piezo.kp) if math.isfinite(hi) else 5 * piezo.kp
    gains = np.linspace(0.0, top, 300)
    pts = np.array([np.linalg.eigvals(stage2_matrix(ident, piezo, k)) for k in gains])
    p = report.stage2_poles
    p153 = np.linalg.eigvals(stage2_matrix(ident, piezo, report.piezo.paper_kp))
    fig, axes = plt.subplots(1, 2, figsize=(12, 5.6), layout="constrained")
    w = ident.omega_rad_s
    upper_pts = pts[pts.imag >= 0]
    views = [(1.08 * float(np.max(upper_pts.imag)), "all modes")]
    views.append((1.4 * (w[1] if w.size > 1 else w[0]), "zoom on the lowest modes"))
    for ax, (imax, what) in zip(axes, views, strict=True):
        sc = _locus(ax, pts, gains, "closed-loop poles, K_p from 0 to past the stable range")
        ax.plot(pts[0].real, pts[0].imag, "kx", ms=8, label="K_p = 0 (modes, filters)")
        ax.plot(p.real, p.imag, "o", color="r", ms=5, label=f"design K_p = {piezo.kp:.4g}")
        ax.plot(p153.real, p153.imag, "^", mfc="none", mec="tab:orange", ms=8, label="paper K_p = 153")
        inside = (pts.imag >= 0) & (pts.imag <= imax)
        re = pts.real[inside]
        left = 1.08 * float(np.min(re))
        right = max(0.06 * -left, 1.08 * float(np.max(re)))
        ax.set_xlim(left, right)
        ax.set_ylim(0.0, imax)
        damping_grid(ax)
        ax.axvline(0.0, color="0.4", lw=0.8)
        ax.set_xlabel("Re s [1/s]")
        ax.set_ylabel("Im s [rad/s]")
        ax.set_title(f"Stage 2 root locus in K_p ({what})")
        ax.grid(alpha=0.3)
    handles, labels = axes[0].get_legend_handles_labels()
    fig.legend(handles, labels, loc="outside lower center", ncols=4, fontsize=8, markerscale=1.5)
    fig.colorbar(sc, ax=axes, label="K_p [V s/m]")
    return fig


def fig_stage2_kp(report: DesignReport, plt):
    pz = report.piezo
    ident, piezo = report.ident, report.parameters.piezo
    lo, hi = pz.stable_kp_range
    top = min(1.2 * hi, 5 * piezo.kp) if math.isfinite(hi) else 5 * piezo.kp
    gains = np.linspace(max(lo, 1e-6 * top), top, 400)
    poles = [np.linalg.eigvals(stage2_matrix(ident, piezo, k)) for k in gains]
    damp = np.array([objective(p, "damping") for p in poles])
    decay = np.array([objective(p, "decay") for p in poles])
    fig, ax = plt.subplots(figsize=(7, 4.5))
    ax.plot(gains, np.where(np.isfinite(damp), damp, np.nan), label="min damping ratio of oscillatory poles")
    ax.axvspan(lo, min(hi, top), color="tab:green", alpha=0.08, label=f"stable range [{lo:.3g}, {hi:.4g}]")
    ax.axvline(piezo.kp, color="r", label=f"design K_p = {piezo.kp:.4g} ({pz.kp_objective})")
    ax.axvline(
        pz.paper_kp, color="tab:orange", ls="--", label=f"paper K_p = 153 (min damping {pz.paper_min_damping:.4f})"
    )
    ax.set_xlabel("K_p [V s/m]")
    ax.set_ylabel("min damping ratio [-]")
    ax2 = ax.twinx()
    ax2.plot(
        gains,
        np.where(np.isfinite(decay), decay, np.nan),
        color="tab:purple",
        lw=0.9,
        ls="-.",
        label="slowest decay rate min |Re p|",
    )
    ax2.set_ylabel("min |Re p| [1/s]")
    h1, l1 = ax.get_legend_handles_labels()
    h2, l2 = ax2.get_legend_handles_labels()
    ax.legend(h1 + h2, l1 + l2, fontsize=7, loc="lower center", framealpha=0.9)
    ax.set_title("Choice of K_p on the stage-2 root locus")
    ax.grid(alpha=0.3)
    return fig


def fig_pole_map(report: DesignReport, plt):
    """Closed-loop poles against the open-loop modes each loop starts from (eq. 24 / eq. 26)."""
    ident = report.ident
    fig, axes = plt.subplots(1, 2, figsize=(12, 5.2), layout="constrained")
    coupling_modes = np.concatenate([np.roots(m.coupling_den) for m in ident.modes])
    piezo_modes = np.concatenate([np.roots(m.piezo_den) for m in ident.modes])
    panels = (
        (axes[0], report.stage1_poles, coupling_modes, "eq. 24", "stage 1 (moving link, identified model)"),
        (axes[1], report.stage2_poles, piezo_modes, "eq. 26", "stage 2 (braked link)"),
    )
    for ax, poles, modes, eq, title in panels:
        ol, cl = upper(modes), upper(poles)
        shown, far = frame_poles(np.concatenate((ol, cl)))
        ax.plot(ol.real, ol.imag, "kx", ms=8, label=f"open-loop modes ({eq})")
        ax.plot(cl.real, cl.imag, "o", mfc="none", mec="r", ms=7, label="closed loop")
        if poles is report.stage1_poles:
            f = upper(report.first_mode_poles)
            ax.plot(f.real, f.imag, "o", color="r", ms=4, label="first-mode poles (criterion)")
        left = 1.1 * float(np.min(shown.real))
        ax.set_xlim(left, -0.06 * left)
        ax.set_ylim(0.0, 1.1 * float(np.max(shown.imag)))
        damping_grid(ax)
        ax.axvline(0.0, color="0.4", lw=0.8)
        if far.size:
            ax.plot([], [], " ", label="off the left edge: " + ", ".join(f"{z.real:.0f}{z.imag:+.0f}j" for z in far))
        ax.set_xlabel("Re s [1/s]")
        ax.set_ylabel("Im s [rad/s]")
        ax.set_title(title)
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7, loc="upper left", framealpha=0.9)
    fig.suptitle("Pole maps (upper half plane; conjugates omitted)")
    return fig


def fig_step(report: DesignReport, plt):
    sw = report.switching
    run = sw.check_run
    fig, axes = plt.subplots(4, 1, figsize=(8, 9), sharex=True)
    axes[0].plot(run.t, run.reference, "k--", lw=1, label="set-point")
    axes[0].plot(run.t, run.theta_m, label="theta_m (motor)")
    axes[0].plot(run.t, run.theta_t, label="theta_t (tip)")
    axes[0].set_ylabel("angle [rad]")
    axes[1].plot(run.t, run.V_m, label="V_m")
    axes[1].set_ylabel("motor voltage [V]")
    axes[2].plot(run.t, run.V_p, color="tab:green", label="V_p")
    axes[2].set_ylabel("PEA voltage [V]")
    s1 = sw.stage1_run
    if s1.t[-1] < run.t[-1]:
        s1 = stage1_only_run(report.plant, report.parameters, report.spec.step_rad, float(run.t[-1]))
    mask = s1.t <= run.t[-1]
    axes[3].semilogy(s1.t[mask], np.abs(s1.v_tip[mask]) + 1e-9, color="0.6", lw=0.6, label="stage 1 only (no switch)")
    axes[3].semilogy(run.t, np.abs(run.v_tip) + 1e-9, color="tab:red", lw=0.7, label="two-stage")
    axes[3].set_ylim(1e-6, 10.0)
    axes[3].set_ylabel("|v_tip| [m/s]")
    axes[3].set_xlabel("time [s]")
    for ax in axes:
        ax.axvline(sw.check_metrics.switch_time_s, color="k", ls=":", lw=1, label="switch to stage 2")
        ax.axvline(sw.ready_time_s, color="tab:purple", ls=":", lw=1, label="ready (within tolerance)")
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7, loc="upper right")
    fig.suptitle(f"Designed controller on the rig model: {report.spec.step_rad:g} rad step")
    fig.tight_layout()
    return fig


FIGURES = {
    "step_response.png": fig_step,
    "stage1_root_locus.png": fig_stage1_locus,
    "outer_criterion.png": fig_outer_criterion,
    "stage2_root_locus.png": fig_stage2_locus,
    "stage2_kp.png": fig_stage2_kp,
    "pole_maps.png": fig_pole_map,
    "margins.png": fig_margins,  # flexlink.design.figures_loops
    "spillover_root_locus.png": fig_spillover_locus,  # flexlink.design.figures_spillover
}


def remove_figures(out_dir: Path) -> list[str]:
    """Delete the figures a design run writes (``FIGURES``) from ``out_dir``; returns their names."""
    removed = []
    for name in FIGURES:
        path = out_dir / name
        if path.is_file():
            path.unlink()
            removed.append(name)
    return removed


def write_figures(report: DesignReport, out_dir: Path, plt) -> list[str]:
    """Draw every figure into ``out_dir``; returns the file names."""
    written = []
    for name, draw in FIGURES.items():
        if name == "step_response.png" and report.switching is None:
            continue
        if name == "spillover_root_locus.png" and report.spillover is None:
            continue
        fig = draw(report, plt)
        fig.savefig(out_dir / name, dpi=110)
        plt.close(fig)
        written.append(name)
    return written
