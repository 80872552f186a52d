"""The studio's web page (Bokeh): controls on the left, every view live on the right.

One ``StudioPage`` per browser session. A change of any control asks for an update;
updates are coalesced (the latest knob values win) and run on the server's event loop:
first the fast views (``LiveDesigner.evaluate``: poles, locus, the switched response,
the move table), then, on the next tick so that the page has already redrawn, the
payload band, the truth-rig badges and the loop margins (``LiveDesigner.band``).
Errors from a control (a value out of range, a design that cannot work) are shown in
the message line; the server keeps running.
"""

from __future__ import annotations

import base64
import html
import math
import tempfile
import time
from concurrent.futures import ThreadPoolExecutor
from dataclasses import replace
from pathlib import Path

import numpy as np
from bokeh.core.property.descriptors import UnsetValueError
from bokeh.layouts import column, row
from bokeh.models import (
    Button,
    ColumnDataSource,
    Div,
    FileInput,
    LinearAxis,
    NumericInput,
    Range1d,
    Select,
    Slider,
    TextInput,
)
from bokeh.plotting import figure

from flexlink.control.supervisor import Stage
from flexlink.studio.live import Knobs, LiveDesigner, LiveResult
from flexlink.studio.moves import SETTLE_V_TIP_M_S

PLOT_W, PLOT_H = 345, 290
SAMPLE_TIMES_MS = ("0.5", "1", "2")
STAGE_NAMES = {int(s): s.name for s in Stage}
V_TIP_FLOOR = 1e-9  # m/s, floor of the log |v_tip| view
_POOL = ThreadPoolExecutor(max_workers=1, thread_name_prefix="flexlink-studio")


def _fmt(value: float, unit: str = "", digits: int = 3, never: str = "—") -> str:
    if value is None or not math.isfinite(value):
        return never
    return f"{value:.{digits}f}{(' ' + unit) if unit else ''}"


def _figure(title: str, x_label: str, y_label: str, **kw: object):
    fig = figure(
        title=title,
        width=PLOT_W,
        height=PLOT_H,
        tools="pan,box_zoom,reset,save",
        toolbar_location="above",
        **kw,
    )
    fig.toolbar.logo = None
    fig.xaxis.axis_label, fig.yaxis.axis_label = x_label, y_label
    fig.title.text_font_size = "11pt"
    return fig


def _legend_small(fig) -> None:
    fig.legend.label_text_font_size = "8pt"
    fig.legend.spacing = 0
    fig.legend.padding = 3
    fig.legend.margin = 3
    fig.legend.background_fill_alpha = 0.6
    fig.legend.click_policy = "hide"


class StudioPage:
    """Widgets, views and callbacks of one session of the studio."""

    def __init__(self, doc, designer: LiveDesigner, out_dir: Path) -> None:
        self.doc, self.designer, self.out_dir = doc, designer, Path(out_dir)
        self._pending = False
        self._error_shown = False
        self.updates = 0
        self.last: LiveResult | None = None
        self._build()
        self.set_knobs(designer.default_knobs())

    # ---- layout -------------------------------------------------------------------------
    def _build(self) -> None:
        k = self.designer.default_knobs()
        b0 = k.servo_dominant_pole_rad_s
        self.title = Div(text="", width=300, name="title", css_classes=["fl-title"])
        self.w_servo = Slider(
            title="servo dominant pole b [rad/s]",
            start=round(0.3 * b0, 2),
            end=round(3 * b0, 2),
            step=0.01,
            value=b0,
            width=290,
            name="servo",
            css_classes=["fl-servo"],
        )
        self.w_kc = Slider(
            title="outer loop Kc [1]",
            start=0.01,
            end=3.0,
            step=0.01,
            value=k.outer_Kc,
            width=290,
            name="kc",
            css_classes=["fl-kc"],
        )
        self.w_lam = Slider(
            title="outer loop lambda [1/s]",
            start=0.1,
            end=20.0,
            step=0.05,
            value=k.outer_lambda,
            width=290,
            name="lam",
            css_classes=["fl-lam"],
        )
        self.w_kp = Slider(
            title="stage-2 gain K_p [V s/m]",
            start=0.0,
            end=round(max(3 * k.kp, 10.0)),
            step=0.5,
            value=k.kp,
            width=290,
            name="kp",
            css_classes=["fl-kp"],
        )
        self.w_bw = Slider(
            title="filter bandwidth factor [1]",
            start=0.25,
            end=2.0,
            step=0.01,
            value=round(k.bandwidth_factor, 4),
            width=290,
            name="bw",
            css_classes=["fl-bw"],
        )
        self.w_rule = Select(
            title="switching rule",
            options=["guarded", "paper"],
            value=k.rule,
            width=140,
            name="rule",
            css_classes=["fl-rule"],
        )
        self.w_mu = NumericInput(title="mu [V]", value=k.mu_V, mode="float", width=70, name="mu", css_classes=["fl-mu"])
        self.w_n = NumericInput(title="N [samples]", value=k.N, mode="int", width=70, name="N", css_classes=["fl-N"])
        self.w_tol = NumericInput(
            title="position tol [mrad]",
            value=k.position_tol_rad * 1e3,
            mode="float",
            width=140,
            name="tol",
            css_classes=["fl-tol"],
        )
        self.w_hold = NumericInput(
            title="hold [s]", value=k.hold_s, mode="float", width=140, name="hold", css_classes=["fl-hold"]
        )
        self.w_sp = TextInput(
            title="set-points time_s:angle_rad",
            value=k.setpoints,
            width=200,
            name="setpoints",
            css_classes=["fl-setpoints"],
        )
        self.w_dur = NumericInput(
            title="duration [s]",
            value=k.duration_s,
            mode="float",
            width=80,
            name="duration",
            css_classes=["fl-duration"],
        )
        self.w_payload = Slider(
            title="payload scale [x nominal]",
            start=0.25,
            end=3.0,
            step=0.05,
            value=1.0,
            width=290,
            name="payload",
            css_classes=["fl-payload"],
        )
        self.w_modes = Slider(
            title="truth-rig modes",
            start=4,
            end=20,
            step=1,
            value=k.truth_modes,
            width=290,
            name="modes",
            css_classes=["fl-modes"],
        )
        self.w_ts = Select(
            title="sample time [ms]",
            options=list(SAMPLE_TIMES_MS),
            value=_ts_option(k.sample_time_s),
            width=140,
            name="ts",
            css_classes=["fl-ts"],
        )
        self.b_reset = Button(label="Reset to design defaults", width=290, name="reset", css_classes=["fl-reset"])
        self.w_file = FileInput(accept=".toml", width=290, name="model_file", css_classes=["fl-model-file"])
        self.w_save = TextInput(
            title="save controller.toml to",
            value=str(self.out_dir / "controller.toml"),
            width=290,
            name="save_path",
            css_classes=["fl-save-path"],
        )
        self.b_save = Button(
            label="Save controller.toml", button_type="primary", width=140, name="save", css_classes=["fl-save"]
        )
        self.b_export = Button(label="Export C", width=140, name="export", css_classes=["fl-export"])
        self.b_tune = Button(label="Tune (flexlink tune)", width=140, name="tune", css_classes=["fl-tune"])
        self.w_gens = NumericInput(
            title="generations", value=60, mode="int", low=1, high=500, width=140, name="gens", css_classes=["fl-gens"]
        )
        self.tune_status = Div(text="", width=300, name="tune_status", css_classes=["fl-tune-status"])
        self.message = Div(text="", width=300, name="message", css_classes=["fl-message"])
        self.status = Div(text="", width=300, name="status", css_classes=["fl-status"])

        for w in (self.w_servo, self.w_kc, self.w_lam, self.w_kp, self.w_bw, self.w_payload, self.w_modes):
            w.on_change("value", self._changed)
        for w in (self.w_rule, self.w_mu, self.w_n, self.w_tol, self.w_hold, self.w_sp, self.w_dur, self.w_ts):
            w.on_change("value", self._changed)
        self.b_reset.on_click(self.reset)
        self.b_save.on_click(self.save)
        self.b_export.on_click(self.export)
        self.b_tune.on_click(self.start_tune)
        self.w_file.on_change("value", self._load_model)
        self.w_file.on_change("filename", self._load_model)
        self._loaded_file: tuple[str, str] | None = None

        self._build_views()
        controls = column(
            self.title,
            self.message,
            Div(text="<b>Stage 1</b>: servo (eq. 15) and C(s) (eq. 17)", width=290),
            self.w_servo,
            self.w_kc,
            self.w_lam,
            Div(text="<b>Stage 2</b>: filters (eqs. 18-19) and K_p", width=290),
            self.w_kp,
            self.w_bw,
            Div(text="<b>Switching</b> (eq. 20)", width=290),
            row(self.w_rule, self.w_mu, self.w_n),
            row(self.w_tol, self.w_hold),
            Div(text="<b>Scenario</b>", width=290),
            row(self.w_sp, self.w_dur),
            self.w_payload,
            self.w_modes,
            self.w_ts,
            Div(text="<b>Actions</b>", width=290),
            self.b_reset,
            Div(text="load a model file (.toml):", width=290),
            self.w_file,
            self.w_save,
            row(self.b_save, self.b_export),
            row(self.w_gens, self.b_tune),
            self.tune_status,
            self.status,
            width=310,
            height=740,
            styles={"overflow-y": "auto"},
        )
        views = column(
            row(self.f_theta, self.f_vtip, self.f_volt),
            row(self.f_s1, self.f_s2, column(self.f_stage, self.table, self.badges)),
        )
        self.root = row(controls, views, name="studio", css_classes=["fl-studio"])

    def _build_views(self) -> None:
        self.src_series = ColumnDataSource(
            name="src_series", data=dict(t=[], theta_m=[], theta_t=[], ref=[], log_v=[], V_m=[], V_p=[], stage=[])
        )
        self.src_band = ColumnDataSource(name="src_band", data=dict(t=[], lower=[], upper=[]))
        self.src_switch = ColumnDataSource(name="src_switch", data=dict(x0=[], y0=[], x1=[], y1=[]))
        self.src_s1 = ColumnDataSource(name="src_s1", data=dict(re=[], im=[]))
        self.src_s1_first = ColumnDataSource(name="src_s1_first", data=dict(re=[], im=[]))
        self.src_locus = ColumnDataSource(name="src_locus", data=dict(re=[], im=[]))
        self.src_kp = ColumnDataSource(name="src_kp", data=dict(re=[], im=[]))

        f = self.f_theta = _figure(
            "angles (band: payload variants)", "time [s]", "angle [rad]", name="theta", css_classes=["fl-theta"]
        )
        f.x_range = Range1d(0.0, 10.0)
        f.varea(
            "t",
            "lower",
            "upper",
            source=self.src_band,
            fill_color="orange",
            fill_alpha=0.25,
            legend_label="theta_t, payload band",
        )
        f.line("t", "ref", source=self.src_series, color="gray", line_dash="dashed", legend_label="theta_t*")
        f.line("t", "theta_m", source=self.src_series, color="#1f77b4", legend_label="theta_m")
        f.line("t", "theta_t", source=self.src_series, color="#d62728", legend_label="theta_t")
        f.segment(
            "x0", "y0", "x1", "y1", source=self.src_switch, color="green", line_dash="dotted", legend_label="switch"
        )
        f.legend.location = "bottom_right"
        _legend_small(f)

        f = self.f_vtip = _figure("tip speed", "time [s]", "log10 |v_tip| [m/s]", name="vtip", css_classes=["fl-vtip"])
        f.line("t", "log_v", source=self.src_series, color="#9467bd", legend_label="log10 |v_tip|")
        level = math.log10(SETTLE_V_TIP_M_S)
        f.line([0, 1e3], [level, level], color="black", line_dash="dashed", legend_label="settled: 3e-4 m/s")
        f.y_range = Range1d(math.log10(V_TIP_FLOOR) + 2, 0.5)
        f.x_range = self.f_theta.x_range
        f.legend.location = "top_right"
        _legend_small(f)

        f = self.f_volt = _figure("drive voltages", "time [s]", "V_m [V]", name="volt", css_classes=["fl-volt"])
        f.line("t", "V_m", source=self.src_series, color="#1f77b4", legend_label="V_m (left)")
        f.extra_y_ranges = {"vp": Range1d(-1, 1)}
        f.add_layout(LinearAxis(y_range_name="vp", axis_label="V_p [V]"), "right")
        f.line("t", "V_p", source=self.src_series, color="#ff7f0e", y_range_name="vp", legend_label="V_p (right)")
        f.x_range = self.f_theta.x_range
        f.legend.location = "top_right"
        _legend_small(f)

        f = self.f_s1 = _figure(
            "stage-1 poles (Fig. 3 loop)", "Re s [1/s]", "Im s [rad/s]", name="s1", css_classes=["fl-s1"]
        )
        f.scatter("re", "im", source=self.src_s1, marker="x", size=9, color="#1f77b4", legend_label="poles")
        f.scatter(
            "re",
            "im",
            source=self.src_s1_first,
            marker="circle",
            size=8,
            fill_alpha=0,
            color="red",
            legend_label="first mode",
        )
        f.legend.location = "top_left"
        _legend_small(f)

        f = self.f_s2 = _figure(
            "stage-2 root locus over K_p", "Re s [1/s]", "Im s [rad/s]", name="s2", css_classes=["fl-s2"]
        )
        f.scatter("re", "im", source=self.src_locus, size=2, color="gray", legend_label="locus")
        f.scatter(
            "re", "im", source=self.src_kp, marker="x", size=10, color="red", line_width=2, legend_label="poles at K_p"
        )
        f.line([0, 0], [-1e4, 1e4], color="black", line_width=0.5)
        f.legend.location = "top_left"
        _legend_small(f)

        f = self.f_stage = _figure("stage", "time [s]", "stage", name="stage", css_classes=["fl-stage"])
        f.height = 150
        f.step("t", "stage", source=self.src_series, mode="after", color="black")
        f.yaxis.ticker = [int(s) for s in Stage]
        f.yaxis.major_label_overrides = {int(s): s.name for s in Stage}
        f.y_range = Range1d(-0.3, 5.3)
        f.x_range = self.f_theta.x_range
        self.table = Div(text="", width=PLOT_W, name="metrics", css_classes=["fl-metrics"])
        self.badges = Div(text="", width=PLOT_W, name="badges", css_classes=["fl-badges"])

    # ---- knobs -----------------------------------------------------------------------------
    def knobs(self) -> Knobs:
        """The controls' values as ``Knobs`` (raises ``ValueError`` naming a bad one)."""
        return Knobs(
            servo_dominant_pole_rad_s=float(self.w_servo.value),
            outer_Kc=float(self.w_kc.value),
            outer_lambda=float(self.w_lam.value),
            kp=float(self.w_kp.value),
            bandwidth_factor=float(self.w_bw.value),
            rule=self.w_rule.value,
            mu_V=_number("mu", self.w_mu.value),
            N=int(_number("N", self.w_n.value)),
            position_tol_rad=_number("position tol", self.w_tol.value) * 1e-3,
            hold_s=_number("hold", self.w_hold.value),
            setpoints=self.w_sp.value,
            payload_scale=float(self.w_payload.value),
            truth_modes=int(self.w_modes.value),
            sample_time_s=float(self.w_ts.value) * 1e-3,
            duration_s=_number("duration", self.w_dur.value),
        )

    def set_knobs(self, k: Knobs) -> None:
        """Move every control to ``k`` (one update follows)."""
        self._setting = True
        try:
            b = k.servo_dominant_pole_rad_s
            self.w_servo.start, self.w_servo.end = min(self.w_servo.start, b), max(self.w_servo.end, b)
            self.w_servo.value = b
            self.w_kc.end = max(self.w_kc.end, k.outer_Kc)
            self.w_kc.value = k.outer_Kc
            self.w_lam.end = max(self.w_lam.end, k.outer_lambda)
            self.w_lam.value = k.outer_lambda
            self.w_kp.end = max(self.w_kp.end, k.kp)
            self.w_kp.value = k.kp
            self.w_bw.value = k.bandwidth_factor
            self.w_rule.value = k.rule
            self.w_mu.value, self.w_n.value = k.mu_V, int(k.N)
            self.w_tol.value, self.w_hold.value = k.position_tol_rad * 1e3, k.hold_s
            self.w_ts.value = _ts_option(k.sample_time_s)
        finally:
            self._setting = False
        d = self.designer
        self.title.text = (
            f"<h3 style='margin:2px'>flexlink studio</h3>model <b>{html.escape(d.name)}</b>: "
            f"{d.ident.n_modes} modes, w_1 = {d.ident.omega_rad_s[0]:.3g} rad/s"
        )
        self.request_update()

    def _changed(self, attr: str, old: object, new: object) -> None:
        if not getattr(self, "_setting", False):
            self.request_update()

    def request_update(self) -> None:
        """Coalesce changes: one update runs on the next tick with the latest values."""
        if not self._pending:
            self._pending = True
            self.doc.add_next_tick_callback(self.update)

    # ---- updates ---------------------------------------------------------------------------
    def update(self) -> None:
        self._pending = False
        start = time.perf_counter()
        try:
            knobs = self.knobs()
            result = self.designer.evaluate(knobs)
        except Exception as exc:  # a control's value must never break the server
            self.show_error(exc)
            return
        self.last = result
        self._draw(result)
        self.updates += 1
        elapsed = 1e3 * (time.perf_counter() - start)
        self.status.text = f"update {self.updates}: views in {elapsed:.0f} ms"
        if self._error_shown:
            self.message.text, self._error_shown = "", False
        self.doc.add_next_tick_callback(lambda: self.update_band(knobs, elapsed))

    def update_band(self, knobs: Knobs, fast_ms: float) -> None:
        if self.last is None or self.last.knobs != knobs:
            return  # a newer update is on its way
        start = time.perf_counter()
        try:
            band = self.designer.band(knobs)
        except Exception as exc:
            self.show_error(exc, what="payload band")
            return
        self.src_band.data = dict(t=band.t, lower=band.lower, upper=band.upper)
        self.badges.text = _badges_html(self.last, band)
        self.status.text = (
            f"update {self.updates}: views in {fast_ms:.0f} ms, payload band in "
            f"{1e3 * (time.perf_counter() - start):.0f} ms"
        )

    def _draw(self, r: LiveResult) -> None:
        res = r.response
        step = max(1, res.t.size // 2000)
        sl = slice(None, None, step)
        v = np.abs(res.v_tip[sl])
        log_v = np.where(res.v_tip_valid[sl], np.log10(np.maximum(v, V_TIP_FLOOR)), np.nan)
        self.src_series.data = dict(
            t=res.t[sl],
            theta_m=res.theta_m[sl],
            theta_t=res.theta_t[sl],
            ref=res.reference[sl],
            log_v=log_v,
            V_m=res.V_m[sl],
            V_p=res.V_p[sl],
            stage=res.stage[sl].astype(int),
        )
        self.f_theta.x_range.start, self.f_theta.x_range.end = 0.0, float(res.t[-1])
        vp = max(float(np.max(np.abs(res.V_p))), 1e-3) * 1.1
        self.f_volt.extra_y_ranges["vp"].start, self.f_volt.extra_y_ranges["vp"].end = -vp, vp
        lo = float(min(np.min(res.theta_m), np.min(res.theta_t)))
        hi = float(max(np.max(res.theta_m), np.max(res.theta_t)))
        sw = res.switch_times_s
        self.src_switch.data = dict(x0=list(sw), y0=[lo] * len(sw), x1=list(sw), y1=[hi] * len(sw))
        self.src_s1.data = dict(re=r.stage1_poles.real, im=r.stage1_poles.imag)
        self.src_s1_first.data = dict(
            re=r.stage1_poles[r.stage1_first_mode].real, im=r.stage1_poles[r.stage1_first_mode].imag
        )
        locus = r.locus.poles.ravel()
        self.src_locus.data = dict(re=locus.real, im=locus.imag)
        self.src_kp.data = dict(re=r.locus.at_kp.real, im=r.locus.at_kp.imag)
        self._zoom_poles(r)
        self.table.text = _moves_html(r)
        self.badges.text = _badges_html(r, None)

    def _zoom_poles(self, r: LiveResult) -> None:
        """Frame the stage-1 poles without the servo's fast pair, and the locus up to the last mode."""
        s1 = r.stage1_poles
        slow = s1[np.abs(s1) < 0.5 * np.max(np.abs(s1))] if s1.size > 2 else s1
        wmax = float(np.max(np.abs(slow.imag))) if slow.size else 1.0
        rmin = float(np.min(slow.real)) if slow.size else -1.0
        self.f_s1.x_range.start, self.f_s1.x_range.end = 1.15 * rmin, max(0.1 * abs(rmin), 1.0)
        self.f_s1.y_range.start, self.f_s1.y_range.end = -1.15 * wmax - 1, 1.15 * wmax + 1
        w_last = float(np.max(self.designer.ident.omega_rad_s))
        self.f_s2.y_range.start, self.f_s2.y_range.end = -0.1 * w_last, 1.25 * w_last
        at = r.locus.at_kp
        left = float(np.min(at.real))
        self.f_s2.x_range.start, self.f_s2.x_range.end = min(2.0 * left, -0.15 * w_last), 0.1 * w_last

    def show_error(self, exc: BaseException, what: str = "") -> None:
        text = str(exc) or type(exc).__name__
        prefix = f"{what}: " if what else ""
        self.message.text = f"<div style='color:#b00020;font-weight:bold'>{html.escape(prefix + text)}</div>"
        self._error_shown = True

    # ---- actions ---------------------------------------------------------------------------
    def reset(self) -> None:
        """Back to the design defaults of the current model."""
        self.w_payload.value = 1.0
        self.set_knobs(replace(self.designer.default_knobs(), setpoints=self.w_sp.value))
        self.message.text = "<i>reset to the design defaults</i>"

    def save(self) -> None:
        from flexlink.studio.files import save_controller

        try:
            path = save_controller(self.designer, self.knobs(), self.w_save.value)
        except Exception as exc:
            self.show_error(exc, what="save")
            return
        self.message.text = f"<span style='color:#006400'>saved {html.escape(str(path))}</span>"

    def export(self) -> None:
        from flexlink.export.c_export import export_c

        try:
            params = self.designer.parameters(self.knobs())
            out = Path(self.w_save.value).expanduser().parent / "c"
            files = export_c(params, out)
        except Exception as exc:
            self.show_error(exc, what="export C")
            return
        self.message.text = f"<span style='color:#006400'>exported C to {html.escape(str(files.source.parent))}</span>"

    def start_tune(self) -> None:
        """Run ``flexlink tune`` from the page's controller in the background; the result becomes the start."""
        from flexlink.studio.tuning import tune_page

        try:
            knobs = self.knobs()
            generations = int(_number("generations", self.w_gens.value))
            if generations < 1:
                raise ValueError("generations: give at least 1")
        except Exception as exc:
            self.show_error(exc, what="tune")
            return
        self.b_tune.disabled = True
        self.tune_status.text = f"tune: starting, {generations} generations ..."

        def progress(gen: int, best: float) -> None:
            text = f"tune: generation {gen}/{generations}, best tip settling {best:.3f} s"
            self.doc.add_next_tick_callback(lambda: setattr(self.tune_status, "text", text))

        future = _POOL.submit(tune_page, self.designer, knobs, generations, progress=progress)
        future.add_done_callback(lambda fut: self.doc.add_next_tick_callback(lambda: self._tuned(fut)))

    def _tuned(self, future) -> None:
        self.b_tune.disabled = False
        try:
            outcome = future.result()
        except Exception as exc:
            self.tune_status.text = ""
            self.show_error(exc, what="tune")
            return
        self.tune_status.text = (
            f"tuned: score {outcome.best_score_s:.3f} s (tip settling over the robust set, as flexlink tune "
            f"scores it) against {outcome.reference_score_s:.3f} s before; {outcome.n_simulations} simulations"
        )
        self.designer = self.designer.with_defaults(outcome.parameters)
        self.set_knobs(replace(self.designer.default_knobs(), setpoints=self.w_sp.value))

    def _load_model(self, attr: str, old: object, new: object) -> None:
        """Both ``value`` and ``filename`` arrive from the browser; load once both are there."""
        try:
            name, value = str(self.w_file.filename), str(self.w_file.value)
        except UnsetValueError:
            return
        if not name or not value or self._loaded_file == (name, value):
            return
        self._loaded_file = (name, value)
        try:
            data = base64.b64decode(value)
            folder = Path(tempfile.mkdtemp(prefix="flexlink-studio-"))
            path = folder / Path(name).name
            path.write_bytes(data)
        except Exception as exc:
            self.show_error(exc, what="load model")
            return
        self.message.text = f"<i>designing the controllers for {html.escape(name)} ...</i>"
        future = _POOL.submit(_design_for, path)
        future.add_done_callback(lambda fut: self.doc.add_next_tick_callback(lambda: self._loaded(fut, name)))

    def _loaded(self, future, name: str) -> None:
        try:
            designer = future.result()
        except Exception as exc:
            self.show_error(exc, what=f"load {name}")
            return
        self.designer = designer
        designer.name = Path(name).stem
        self.set_knobs(designer.default_knobs())
        self.message.text = f"<span style='color:#006400'>loaded {html.escape(name)}</span>"


def _design_for(path: Path) -> LiveDesigner:
    from flexlink.studio.session import load_designer

    return load_designer(path)


def _number(name: str, value: object) -> float:
    if value is None:
        raise ValueError(f"{name}: enter a number")
    return float(value)


def _ts_option(sample_time_s: float) -> str:
    ms = sample_time_s * 1e3
    for option in SAMPLE_TIMES_MS:
        if abs(float(option) - ms) < 1e-9:
            return option
    return "1"


def _moves_html(r: LiveResult) -> str:
    rows = []
    for i, m in enumerate(r.moves):
        settled = _fmt(m.settling_time_s, never="never settled")
        rows.append(
            f"<tr><td>{i + 1}</td><td>{m.start_s:g}</td><td>{m.target_rad:g}</td>"
            f"<td>{_fmt(m.switch_time_s, never='no switch')}</td><td class='settled'>{settled}</td>"
            f"<td>{1e3 * m.final_error_rad:.2f}</td><td>{m.peak_V_m:.2f}</td><td>{m.peak_V_p:.2f}</td></tr>"
        )
    head = (
        "<tr><th>move</th><th>at [s]</th><th>theta_t* [rad]</th><th>switch [s]</th><th>settled [s]</th>"
        "<th>error [mrad]</th><th>|V_m| [V]</th><th>|V_p| [V]</th></tr>"
    )
    style = "font-size:9pt;border-collapse:collapse"
    return f"<table id='moves' style='{style}' border='1' cellpadding='2'>{head}{''.join(rows)}</table>"


def _badge(ok: bool | None, label: str) -> str:
    if ok is None:
        return f"<span style='color:gray'>{label}: n/a</span>"
    color, word = ("#006400", "stable") if ok else ("#b00020", "UNSTABLE")
    return f"<span style='color:{color};font-weight:bold'>{label}: {word}</span>"


def _badges_html(r: LiveResult, band) -> str:
    b = r.badges
    parts = [
        _badge(b.model_stage1, "model stage 1"),
        _badge(b.model_stage2, "model stage 2"),
        f"min damping: stage 1 {r.min_damping_stage1:.4f}, stage 2 {r.min_damping_stage2:.4f}; "
        f"stage-2 stable for K_p &lt; {r.locus.stable_kp_max:.4g}",
    ]
    if band is not None and band.truth is not None:
        t = band.truth
        parts += [
            _badge(t.truth_stage1, f"truth rig ({t.truth_modes} modes) stage 1"),
            _badge(t.truth_stage2, f"truth rig ({t.truth_modes} modes) stage 2")
            + f" (min damping {t.truth_stage2_min_damping:.4f})",
        ]
    elif band is not None:
        parts.append("<span style='color:gray'>truth rig: needs a physical model</span>")
    if band is not None:
        worst = max((s for s in band.settling_s if math.isfinite(s)), default=math.nan)
        never = sum(not math.isfinite(s) for s in band.settling_s)
        scales = ", ".join(f"{s:g}" for s in band.scales)
        parts.append(
            f"payload band x({scales}): slowest settling {_fmt(worst, 's')}"
            + (f", {never} never settled" if never else "")
        )
    return "<div style='font-size:9pt' id='badges'>" + "<br>".join(parts) + "</div>"
