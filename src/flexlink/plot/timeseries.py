"""One figure for a two-stage run: simulated (``SimulationResult``) or logged (``flexlink run --log``).

Panels: angles; motor voltage ``V_m``; PEA voltage ``V_p`` (their ranges differ by a factor
of ~30, so each has its own axis); ``|v_tip|`` on a log scale with the supervisor's DONE
level; the supervisor stage; for a log also the loop's lateness and the safety faults.
The switch to stage 2 (the brake) is a dotted line on every panel and one legend entry.
A second trace (the simulation of the same controller and set-points) can be overlaid.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from flexlink.control.supervisor import Stage

STAGE_TICKS = (Stage.STAGE1, Stage.BRAKE, Stage.STAGE2, Stage.DONE, Stage.FAULT)


@dataclass(frozen=True)
class Trace:
    """Signals of one run, one entry per sample; optional signals are None when not recorded."""

    name: str
    t_s: np.ndarray
    reference_rad: np.ndarray
    theta_m_rad: np.ndarray
    V_m_V: np.ndarray
    V_p_V: np.ndarray
    v_tip_m_s: np.ndarray
    stage: np.ndarray
    theta_t_rad: np.ndarray | None = None
    v_tip_valid: np.ndarray | None = None
    lateness_s: np.ndarray | None = None
    fault: np.ndarray | None = None

    @property
    def switch_times_s(self) -> np.ndarray:
        """Times at which the stage becomes BRAKE (stage 1 ends)."""
        braking = np.asarray(self.stage) == Stage.BRAKE
        starts = np.flatnonzero(braking[1:] & ~braking[:-1]) + 1
        if braking.size and braking[0]:
            starts = np.concatenate([[0], starts])
        return np.asarray(self.t_s)[starts]


def trace_from_result(result, name: str = "simulation") -> Trace:
    """A ``Trace`` of a ``flexlink.sim.result.SimulationResult``."""
    return Trace(
        name=name,
        t_s=result.t,
        reference_rad=result.reference,
        theta_m_rad=result.theta_m,
        V_m_V=result.V_m,
        V_p_V=result.V_p,
        v_tip_m_s=result.v_tip,
        stage=result.stage,
        theta_t_rad=result.theta_t,
        v_tip_valid=result.v_tip_valid,
    )


def _masked_abs(trace: Trace) -> np.ndarray:
    v = np.abs(np.asarray(trace.v_tip_m_s, dtype=float))
    if trace.v_tip_valid is not None:
        v = np.where(np.asarray(trace.v_tip_valid, dtype=bool), v, np.nan)
    return np.where(v > 0, v, np.nan)


def run_figure(plt, main: Trace, title: str, done_v_tip_m_s: float | None = None, overlay: Trace | None = None):
    """The figure (module docstring) of ``main``, with ``overlay`` drawn thin and dashed under it."""
    logged = main.lateness_s is not None or main.fault is not None
    n_panels = 6 if logged else 5
    ratios = [2.2, 1.2, 1.2, 1.8, 1.0] + ([1.3] if logged else [])
    fig, axes = plt.subplots(
        n_panels, 1, figsize=(9, 2.0 * n_panels + 1), sharex=True, layout="constrained", height_ratios=ratios
    )
    traces = [(main, {"lw": 1.0}, f" ({main.name})" if overlay else "")]
    if overlay is not None:  # drawn on top, thin and dashed, so that it shows even where the two agree
        traces.append((overlay, {"lw": 0.8, "ls": "--", "zorder": 3}, " (" + overlay.name + ")"))
    colours = {"theta_m": "tab:blue", "theta_t": "tab:orange", "V_m": "tab:blue", "V_p": "tab:green", "v": "tab:red"}
    ax_ang, ax_vm, ax_vp, ax_v, ax_st = axes[:5]
    ax_ang.plot(main.t_s, main.reference_rad, color="k", ls=":", lw=1.0, label="set-point")
    for tr, style, suffix in traces:
        sim = tr is overlay
        ax_ang.plot(
            tr.t_s, tr.theta_m_rad, color="k" if sim else colours["theta_m"], label="theta_m (motor)" + suffix, **style
        )
        if tr.theta_t_rad is not None:
            ax_ang.plot(tr.t_s, tr.theta_t_rad, color=colours["theta_t"], label="theta_t (tip)" + suffix, **style)
        ax_vm.plot(tr.t_s, tr.V_m_V, color="k" if sim else colours["V_m"], label="V_m" + suffix, **style)
        ax_vp.plot(tr.t_s, tr.V_p_V, color="k" if sim else colours["V_p"], label="V_p" + suffix, **style)
        v_label = "|v_tip| (gaps: not valid)" + suffix
        ax_v.semilogy(tr.t_s, _masked_abs(tr), color="k" if sim else colours["v"], label=v_label, **style)
        ax_st.step(tr.t_s, tr.stage, where="post", color="k" if sim else "tab:blue", label="stage" + suffix, **style)
    ax_ang.set_ylabel("angle [rad]")
    ax_vm.set_ylabel("motor V_m [V]")
    ax_vp.set_ylabel("PEA V_p [V]")
    ax_v.set_ylabel("|v_tip| [m/s]")
    finite = _masked_abs(main)
    finite = finite[np.isfinite(finite)]
    lo = float(np.min(finite)) if finite.size else 1e-6
    hi = float(np.max(finite)) if finite.size else 1.0
    if done_v_tip_m_s is not None:
        ax_v.axhline(done_v_tip_m_s, color="tab:purple", ls="--", lw=1.0, label=f"DONE level {done_v_tip_m_s:g} m/s")
        lo = min(lo, done_v_tip_m_s)
        hi = max(hi, done_v_tip_m_s)
    ax_v.set_ylim(max(lo / 3.0, 1e-12), hi * 3.0)
    if not finite.size:
        ax_v.text(0.02, 0.5, "no valid v_tip sample (tip never in the vibrometer's view)", transform=ax_v.transAxes)
    ax_st.set_yticks([int(s) for s in STAGE_TICKS], [s.name for s in STAGE_TICKS])
    ax_st.set_ylim(0.5, max(STAGE_TICKS) + 0.5)
    ax_st.set_ylabel("supervisor stage")
    if logged:
        ax_lt = axes[5]
        if main.lateness_s is not None:
            ax_lt.plot(main.t_s, 1e3 * np.asarray(main.lateness_s), color="0.3", lw=0.6, label="lateness")
        ax_lt.set_ylabel("lateness [ms]")
        if main.fault is not None:
            fault = np.asarray(main.fault)
            bad = fault != 0
            if np.any(bad):
                codes = sorted({int(c) for c in fault[bad]})
                ax_f = ax_lt.twinx()
                ax_f.plot(np.asarray(main.t_s)[bad], fault[bad], "|", color="tab:red", ms=8, label="fault code")
                ax_f.set_ylabel("fault code [-]", color="tab:red")
                ax_f.set_yticks(codes, [_fault_name(c) for c in codes], fontsize=7)
                ax_lt.plot([], [], "|", color="tab:red", label=f"faults ({int(np.sum(bad))} samples)")
            else:
                ax_lt.plot([], [], " ", label="no faults")
    switch = main.switch_times_s
    for ax in axes:
        for k, ts in enumerate(switch):
            ax.axvline(ts, color="tab:brown", ls="-.", lw=0.9, label="switch to stage 2 (brake)" if k == 0 else None)
        ax.grid(alpha=0.3, which="major")
        ax.legend(fontsize=7, loc="lower right" if ax is ax_ang else "upper right", ncols=2)
    axes[-1].set_xlabel("time [s]")
    fig.suptitle(title)
    return fig


def _fault_name(code: int) -> str:
    from flexlink.control.safety_policy import FaultCode

    try:
        return FaultCode(code).name
    except ValueError:
        return str(code)
