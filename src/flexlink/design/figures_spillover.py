"""``spillover_root_locus.png``: stage 2's root locus on the extended (12+ mode) link.

Left: the filters of the identified modes alone (eqs. 18-19), right: the design with its
shaping filters; continuous loop ``V_p = -K_p sum F_i v_tip`` on the braked extended
link, ``K_p`` from 0.1 % of the design's gain to twice it (colour). A star marks where
spillover starts: the gain and frequency at which the first pole crosses into the right
half plane (bisection on the largest real part).
"""

from __future__ import annotations

import numpy as np

from flexlink.analysis import loops
from flexlink.design.piezo import bandpass_bank
from flexlink.design.stage2_loops import stable_range


def _locus(g, piezo, gains: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    pts, ks = [], []
    for k in gains:
        p = loops.poles(loops.stage2_closed_loop(g, piezo, k))
        p = p[p.imag > 1e-6]
        pts.append(p)
        ks.append(np.full(p.size, k))
    return np.concatenate(pts), np.concatenate(ks)


def spillover_onset(g, piezo, kp_probe: float, kp_top: float) -> tuple[float, float] | None:
    """``(K_p, |Im p|)`` where the continuous loop first loses stability above ``kp_probe`` (None below ``kp_top``)."""

    def poles_at(k: float) -> np.ndarray:
        return loops.poles(loops.stage2_closed_loop(g, piezo, k))

    if np.max(poles_at(kp_probe).real) >= 0:
        kp_probe = 1e-6 * kp_probe
    _, hi = stable_range(poles_at, kp_probe, kp_top)
    if hi >= kp_top:
        return None
    p = poles_at(hi * 1.0001)
    return hi, float(abs(p[np.argmax(p.real)].imag))


def fig_spillover_locus(report, plt):
    """Two root loci on the extended link (module docstring)."""
    sp = report.spillover
    ext = sp.extrapolation
    g = loops.stage2_plant_rig(ext.plant)
    kp = report.parameters.piezo.kp
    gains = kp * np.geomspace(1e-3, 2.0, 160)
    banks = (
        ("filters of the identified modes only", bandpass_bank(report.ident)),
        (f"this design ({sp.check.n_modes - ext.n_identified} extra modes, shaping filters)", report.parameters.piezo),
    )
    fig, axes = plt.subplots(1, 2, figsize=(13, 6), sharey=True)
    for ax, (title, piezo) in zip(axes, banks, strict=True):
        pts, ks = _locus(g, piezo, gains)
        sc = ax.scatter(pts.real, pts.imag, c=np.log10(ks), s=3, cmap="viridis")
        p_design = loops.poles(loops.stage2_closed_loop(g, piezo, kp))
        p_design = p_design[p_design.imag > 1e-6]
        ax.plot(p_design.real, p_design.imag, "rx", ms=6, label=f"K_p = {kp:.4g} (design)")
        onset = spillover_onset(g, piezo, 1e-3 * kp, 1e2 * kp)
        if onset is not None:
            ax.plot(
                [0.0],
                [onset[1]],
                "*",
                color="m",
                ms=14,
                label=f"spillover starts: K_p = {onset[0]:.3g} at {onset[1]:.4g} rad/s",
            )
        for w in ext.omega_rad_s[ext.n_identified :]:
            ax.axhline(w, color="0.8", lw=0.6, ls=":")
        ax.axvline(0.0, color="k", lw=0.8)
        ax.set_xlim(-40.0, 10.0)
        ax.set_xlabel("Re p [1/s]")
        ax.set_title(title, fontsize=10)
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8, loc="upper left")
    axes[0].set_ylabel("Im p [rad/s] (dotted: unmodelled modes)")
    fig.colorbar(sc, ax=axes, label="log10 K_p")
    fig.suptitle(f"Stage 2 root locus on the {ext.omega_rad_s.size}-mode extended link (continuous)")
    return fig
