"""The studio's web page (Bokeh): controls on the left, every view live on the right.

One ``StudioPage`` per browser session. A change of any control asks for an update;
updates are coalesced (the latest knob values win) and run on the server's event loop:
first the fast views (``LiveDesigner.evaluate``: poles, locus, the switched response,
the move table), then, on the next tick so that the page has already redrawn, the
payload band and the truth-rig badges (``LiveDesigner.band``). The views are
``flexlink.studio.views``'s.
Errors from a control (a value out of range, a design that cannot work) are shown in
the message line; the server keeps running.
"""

from __future__ import annotations

import base64
import html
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
    Div,
    FileInput,
    NumericInput,
    Select,
    Slider,
    TextInput,
)

from flexlink.studio.live import Knobs, LiveDesigner, LiveResult
from flexlink.studio.views import Views

SAMPLE_TIMES_MS = ("0.5", "1", "2")
_POOL = ThreadPoolExecutor(max_workers=1, thread_name_prefix="flexlink-studio")


def _tag_named_elements(root) -> None:
    """Give every named element the CSS class ``fl-<name>`` (what the browser tests and styles address)."""
    for model in root.references():
        if getattr(model, "name", None) and hasattr(model, "css_classes"):
            model.css_classes = [f"fl-{model.name.replace('_', '-')}"]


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
        self.title = Div(text="", width=300, name="title")
        self.w_servo = Slider(
            title="servo dominant pole b [rad/s]",
            start=round(0.3 * b0, 2),
            end=round(3 * b0, 2),
            step=0.01,
            value=b0,
            width=290,
            name="servo",
        )
        self.w_kc = Slider(
            title="outer loop Kc [1]",
            start=0.01,
            end=3.0,
            step=0.01,
            value=k.outer_Kc,
            width=290,
            name="kc",
        )
        self.w_lam = Slider(
            title="outer loop lambda [1/s]",
            start=0.1,
            end=20.0,
            step=0.05,
            value=k.outer_lambda,
            width=290,
            name="lam",
        )
        self.w_kp = Slider(
            title="stage-2 gain K_p [V s/m]",
            start=0.0,
            end=round(max(3 * k.kp, 10.0)),
            step=0.5,
            value=k.kp,
            width=290,
            name="kp",
        )
        self.w_bw = Slider(
            title="filter bandwidth factor [1]",
            start=0.25,
            end=2.0,
            step=0.01,
            value=round(k.bandwidth_factor, 4),
            width=290,
            name="bw",
        )
        self.w_rule = Select(
            title="switching rule",
            options=["guarded", "paper"],
            value=k.rule,
            width=140,
            name="rule",
        )
        self.w_mu = NumericInput(title="mu [V]", value=k.mu_V, mode="float", width=70, name="mu")
        self.w_n = NumericInput(title="N [samples]", value=k.N, mode="int", width=70, name="N", css_classes=["fl-N"])
        self.w_tol = NumericInput(
            title="position tol [mrad]",
            value=k.position_tol_rad * 1e3,
            mode="float",
            width=140,
            name="tol",
        )
        self.w_hold = NumericInput(title="hold [s]", value=k.hold_s, mode="float", width=140, name="hold")
        self.w_move = NumericInput(
            title="reference move [s] (0: a step)",
            value=k.move_time_s,
            mode="float",
            width=290,
            name="move",
        )
        self.w_sp = TextInput(
            title="set-points time_s:angle_rad",
            value=k.setpoints,
            width=200,
            name="setpoints",
        )
        self.w_dur = NumericInput(
            title="duration [s]",
            value=k.duration_s,
            mode="float",
            width=80,
            name="duration",
        )
        self.w_payload = Slider(
            title="payload scale [x nominal]",
            start=0.25,
            end=3.0,
            step=0.05,
            value=1.0,
            width=290,
            name="payload",
        )
        self.w_modes = Slider(
            title="truth-rig modes",
            start=4,
            end=20,
            step=1,
            value=k.truth_modes,
            width=290,
            name="modes",
        )
        self.w_ts = Select(
            title="sample time [ms]",
            options=list(SAMPLE_TIMES_MS),
            value=_ts_option(k.sample_time_s),
            width=140,
            name="ts",
        )
        self.b_reset = Button(label="Reset to design defaults", width=290, name="reset")
        self.w_file = FileInput(accept=".toml", width=290, name="model_file")
        self.w_save = TextInput(
            title="save controller.toml to",
            value=str(self.out_dir / "controller.toml"),
            width=290,
            name="save_path",
        )
        self.b_save = Button(label="Save controller.toml", button_type="primary", width=140, name="save")
        self.b_export = Button(label="Export C", width=140, name="export")
        self.b_tune = Button(label="Tune (flexlink tune)", width=140, name="tune")
        self.w_gens = NumericInput(title="generations", value=60, mode="int", low=1, high=500, width=140, name="gens")
        self.tune_status = Div(text="", width=300, name="tune_status")
        self.message = Div(text="", width=300, name="message")
        self.status = Div(text="", width=300, name="status")

        for w in (self.w_servo, self.w_kc, self.w_lam, self.w_kp, self.w_bw, self.w_payload, self.w_modes):
            w.on_change("value", self._changed)
        for w in (
            self.w_rule,
            self.w_mu,
            self.w_n,
            self.w_tol,
            self.w_hold,
            self.w_move,
            self.w_sp,
            self.w_dur,
            self.w_ts,
        ):
            w.on_change("value", self._changed)
        self.b_reset.on_click(self.reset)
        self.b_save.on_click(self.save)
        self.b_export.on_click(self.export)
        self.b_tune.on_click(self.start_tune)
        self.w_file.on_change("value", self._load_model)
        self.w_file.on_change("filename", self._load_model)
        self._loaded_file: tuple[str, str] | None = None

        self.views = Views()
        v = self.views
        controls = column(
            self.title,
            self.message,
            Div(text="<b>Stage 1</b>: servo (eq. 15) and C(s) (eq. 17)", width=290),
            self.w_servo,
            self.w_kc,
            self.w_lam,
            self.w_move,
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
            row(v.f_theta, v.f_vtip, v.f_volt),
            row(v.f_s1, v.f_s2, column(v.f_stage, v.table, v.badges)),
        )
        self.root = row(controls, views, name="studio")
        _tag_named_elements(self.root)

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
            move_time_s=_number("reference move", self.w_move.value),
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
            self.w_move.value = k.move_time_s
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
        self.views.draw(result, float(np.max(self.designer.ident.omega_rad_s)))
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
        self.views.draw_band(self.last, band)
        self.status.text = (
            f"update {self.updates}: views in {fast_ms:.0f} ms, payload band in "
            f"{1e3 * (time.perf_counter() - start):.0f} ms"
        )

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
