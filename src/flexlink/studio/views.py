"""The studio's views (Bokeh): data sources, the six plots, the move table and the badges.

``Views.draw`` puts one ``LiveResult`` on the page (angles, log |v_tip|, voltages, the
stage, both pole maps, the table); ``Views.draw_band`` adds the payload band and the
truth-rig badges when they follow. The controls and callbacks are ``flexlink.studio.page``'s.
"""

from __future__ import annotations

import math

import numpy as np
from bokeh.models import ColumnDataSource, Div, LinearAxis, Range1d
from bokeh.plotting import figure

from flexlink.control.supervisor import Stage
from flexlink.studio.live import LiveResult
from flexlink.studio.moves import SETTLE_V_TIP_M_S
from flexlink.studio.tables import badges_html, moves_html

PLOT_W, PLOT_H = 345, 290
V_TIP_FLOOR = 1e-9  # m/s, floor of the log |v_tip| view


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


class Views:
    """Every view of the page and the sources the browser draws from."""

    def __init__(self) -> None:
        self.src_series = ColumnDataSource(
            name="src_series", data=dict(t=[], theta_m=[], theta_t=[], ref=[], log_v=[], V_m=[], V_p=[], stage=[])
        )
        self.src_band = ColumnDataSource(name="src_band", data=dict(t=[], lower=[], upper=[]))
        self.src_switch = ColumnDataSource(name="src_switch", data=dict(x0=[], y0=[], x1=[], y1=[]))
        self.src_s1 = ColumnDataSource(name="src_s1", data=dict(re=[], im=[]))
        self.src_s1_first = ColumnDataSource(name="src_s1_first", data=dict(re=[], im=[]))
        self.src_locus = ColumnDataSource(name="src_locus", data=dict(re=[], im=[]))
        self.src_kp = ColumnDataSource(name="src_kp", data=dict(re=[], im=[]))

        f = self.f_theta = _figure("angles (band: payload variants)", "time [s]", "angle [rad]", name="theta")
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

        f = self.f_vtip = _figure("tip speed", "time [s]", "log10 |v_tip| [m/s]", name="vtip")
        f.line("t", "log_v", source=self.src_series, color="#9467bd", legend_label="log10 |v_tip|")
        level = math.log10(SETTLE_V_TIP_M_S)
        f.line([0, 1e3], [level, level], color="black", line_dash="dashed", legend_label="settled: 3e-4 m/s")
        f.y_range = Range1d(math.log10(V_TIP_FLOOR) + 2, 0.5)
        f.x_range = self.f_theta.x_range
        f.legend.location = "top_right"
        _legend_small(f)

        f = self.f_volt = _figure("drive voltages", "time [s]", "V_m [V]", name="volt")
        f.line("t", "V_m", source=self.src_series, color="#1f77b4", legend_label="V_m (left)")
        f.extra_y_ranges = {"vp": Range1d(-1, 1)}
        f.add_layout(LinearAxis(y_range_name="vp", axis_label="V_p [V]"), "right")
        f.line("t", "V_p", source=self.src_series, color="#ff7f0e", y_range_name="vp", legend_label="V_p (right)")
        f.x_range = self.f_theta.x_range
        f.legend.location = "top_right"
        _legend_small(f)

        f = self.f_s1 = _figure("stage-1 poles (Fig. 3 loop)", "Re s [1/s]", "Im s [rad/s]", name="s1")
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

        f = self.f_s2 = _figure("stage-2 root locus over K_p", "Re s [1/s]", "Im s [rad/s]", name="s2")
        f.scatter("re", "im", source=self.src_locus, size=2, color="gray", legend_label="locus")
        f.scatter(
            "re", "im", source=self.src_kp, marker="x", size=10, color="red", line_width=2, legend_label="poles at K_p"
        )
        f.line([0, 0], [-1e4, 1e4], color="black", line_width=0.5)
        f.legend.location = "top_left"
        _legend_small(f)

        f = self.f_stage = _figure("stage", "time [s]", "stage", name="stage")
        f.height = 150
        f.step("t", "stage", source=self.src_series, mode="after", color="black")
        f.yaxis.ticker = [int(s) for s in Stage]
        f.yaxis.major_label_overrides = {int(s): s.name for s in Stage}
        f.y_range = Range1d(-0.3, 5.3)
        f.x_range = self.f_theta.x_range
        self.table = Div(text="", width=PLOT_W, name="metrics")
        self.badges = Div(text="", width=PLOT_W, name="badges")

    # ---- knobs -----------------------------------------------------------------------------
    def draw(self, r: LiveResult, w_last_rad_s: float) -> None:
        """Every fast view of ``r``; ``w_last_rad_s`` (the model's last mode) frames the root locus."""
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
        self._zoom_poles(r, w_last_rad_s)
        self.table.text = moves_html(r)
        self.badges.text = badges_html(r, None)

    def _zoom_poles(self, r: LiveResult, w_last_rad_s: float) -> None:
        """Frame the stage-1 poles without the servo's fast pair, and the locus up to the last mode."""
        s1 = r.stage1_poles
        slow = s1[np.abs(s1) < 0.5 * np.max(np.abs(s1))] if s1.size > 2 else s1
        wmax = float(np.max(np.abs(slow.imag))) if slow.size else 1.0
        rmin = float(np.min(slow.real)) if slow.size else -1.0
        self.f_s1.x_range.start, self.f_s1.x_range.end = 1.15 * rmin, max(0.1 * abs(rmin), 1.0)
        self.f_s1.y_range.start, self.f_s1.y_range.end = -1.15 * wmax - 1, 1.15 * wmax + 1
        w_last = w_last_rad_s
        self.f_s2.y_range.start, self.f_s2.y_range.end = -0.1 * w_last, 1.25 * w_last
        at = r.locus.at_kp
        left = float(np.min(at.real))
        self.f_s2.x_range.start, self.f_s2.x_range.end = min(2.0 * left, -0.15 * w_last), 0.1 * w_last

    def draw_band(self, r: LiveResult, band) -> None:
        """The payload band of ``r``'s knobs and the badges that come with it."""
        self.src_band.data = dict(t=band.t, lower=band.lower, upper=band.upper)
        self.badges.text = badges_html(r, band)
