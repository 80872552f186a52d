"""How fast the studio redraws: ``python bench/studio.py [--json] [--browser]``.

Measured on this machine, in one run:

1. server side, per kind of control change (K_p, Kc, lambda, servo pole, filter
   bandwidth, switching threshold, payload scale, set-points): the median and max time of
   ``LiveDesigner.evaluate`` (poles, root locus, the switched 10 s response, the move
   table) after a warm-up, and of ``LiveDesigner.band`` (the payload band, four batch
   cases, plus the 12-mode truth-rig check);
2. the baseline of the same run: one ``flexlink.simulate_compiled`` call of the same
   maneuver with a cached stepper, so the studio's overhead over the simulation alone
   is a ratio;
3. with ``--browser`` (needs Debian's chromium and Playwright): the time from a key
   press on the K_p slider in headless Chromium to the page's status line reporting the
   new update (server round trip and redraw), median over repeats.

Targets: every view within 150 ms of a change, the band within 1 s. Nothing is
asserted; the numbers are printed.
"""

from __future__ import annotations

import argparse
import json
import os
import re
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from dataclasses import replace
from pathlib import Path

import flexlink as fl
from flexlink.control.paper import paper_controller_parameters
from flexlink.model.calibrate import paper_physical_parameters
from flexlink.sim.batch import simulate_compiled
from flexlink.studio.live import LiveDesigner

CHANGES = {
    "kp": lambda k, i: replace(k, kp=100.0 + 5 * i),
    "outer_Kc": lambda k, i: replace(k, outer_Kc=0.5 + 0.02 * i),
    "outer_lambda": lambda k, i: replace(k, outer_lambda=3.0 + 0.1 * i),
    "servo_pole": lambda k, i: replace(k, servo_dominant_pole_rad_s=7.0 + 0.2 * i),
    "bandwidth": lambda k, i: replace(k, bandwidth_factor=0.8 + 0.02 * i),
    "switch_mu": lambda k, i: replace(k, mu_V=0.005 + 0.001 * i),
    "payload": lambda k, i: replace(k, payload_scale=0.6 + 0.1 * i),
    "setpoints": lambda k, i: replace(k, setpoints=f"0:0.5, 5:{0.1 + 0.01 * i:.2f}"),
}


def _times(fn, repeats: int) -> list[float]:
    out = []
    for i in range(repeats):
        start = time.perf_counter()
        fn(i)
        out.append(1e3 * (time.perf_counter() - start))
    return out


def server_side(repeats: int) -> dict[str, object]:
    designer = LiveDesigner(
        fl.paper_identified_link(),
        fl.paper_platform(),
        paper_controller_parameters(),
        physical=paper_physical_parameters(),
    )
    base = designer.default_knobs()
    designer.evaluate(base)
    designer.band(base)
    plant = fl.paper_platform()
    stepper = designer.stepper(designer.plant_at(1.0), base.sample_time_s)
    ctrl = fl.TwoStageController(designer.parameters(base))
    sim_ms = _times(lambda i: simulate_compiled(designer.plant_at(1.0), ctrl, 0.5, 10.0, stepper=stepper), repeats)
    out: dict[str, object] = {"simulate_compiled_ms": statistics.median(sim_ms)}
    for name, change in CHANGES.items():
        ev = _times(lambda i, c=change: designer.evaluate(c(base, i)), repeats)
        band = _times(lambda i, c=change: designer.band(c(base, i)), max(3, repeats // 3))
        out[name] = {
            "views_median_ms": statistics.median(ev),
            "views_max_ms": max(ev),
            "band_median_ms": statistics.median(band),
            "band_max_ms": max(band),
            "views_over_simulation": statistics.median(ev) / out["simulate_compiled_ms"],
        }
    del plant
    return out


def browser_round_trip(repeats: int) -> dict[str, float] | None:
    chromium = shutil.which("chromium")
    if chromium is None:
        return None
    from playwright.sync_api import sync_playwright

    from flexlink.studio.server import free_port

    work = Path(tempfile.mkdtemp(prefix="flexlink-bench-studio-"))
    ctrl = work / "c.toml"
    from flexlink.config.controller_file import save_controller_parameters

    save_controller_parameters(paper_controller_parameters(), ctrl)
    port = free_port()
    log = (work / "server.log").open("w")
    cmd = [sys.executable, "-m", "flexlink.cli", "studio", "--controller", str(ctrl), "--port", str(port)]
    proc = subprocess.Popen([*cmd, "--out", str(work)], stdout=log, stderr=subprocess.STDOUT)
    try:
        deadline = time.monotonic() + 240
        while "open http" not in (work / "server.log").read_text() and time.monotonic() < deadline:
            time.sleep(0.2)
        with sync_playwright() as p:
            b = p.chromium.launch(
                executable_path=chromium,
                args=["--headless", "--no-sandbox", "--disable-gpu", "--disable-background-networking"],
            )
            pg = b.new_page(viewport={"width": 1366, "height": 768})
            pg.goto(f"http://127.0.0.1:{port}/")

            def count() -> int:
                m = re.search(r"update (\d+)", pg.locator(".fl-status .bk-clearfix").inner_text())
                return int(m.group(1)) if m else 0

            while count() < 1:
                time.sleep(0.01)
            time.sleep(1.0)
            handle = pg.locator(".fl-kp .noUi-handle")
            handle.focus()
            trips = []
            for i in range(repeats):
                n = count()
                start = time.perf_counter()
                handle.press("ArrowLeft" if i % 2 else "ArrowRight")
                while count() <= n:
                    time.sleep(0.002)
                trips.append(1e3 * (time.perf_counter() - start))
                time.sleep(0.6)  # let the band follow before the next change
            b.close()
    finally:
        proc.terminate()
        proc.wait(10)
        log.close()
    return {"key_to_redraw_median_ms": statistics.median(trips), "key_to_redraw_max_ms": max(trips)}


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=15)
    ap.add_argument("--json", action="store_true")
    ap.add_argument("--browser", action="store_true", help="also time the round trip in headless Chromium")
    args = ap.parse_args()
    load = os.getloadavg()
    result = {"load_average_start": load[0], "server": server_side(args.repeats)}
    if args.browser:
        result["browser"] = browser_round_trip(args.repeats)
    result["load_average_end"] = os.getloadavg()[0]
    if args.json:
        print(json.dumps(result, indent=2))
        return 0
    s = result["server"]
    print(f"load average {result['load_average_start']:.2f} -> {result['load_average_end']:.2f}")
    print(f"baseline: simulate_compiled, 10 s maneuver, cached stepper: {s['simulate_compiled_ms']:.1f} ms")
    print(f"{'change':<14}{'views med':>11}{'views max':>11}{'band med':>10}{'band max':>10}{'views/sim':>11}")
    for name in CHANGES:
        r = s[name]
        print(
            f"{name:<14}{r['views_median_ms']:>9.1f}ms{r['views_max_ms']:>9.1f}ms{r['band_median_ms']:>8.1f}ms"
            f"{r['band_max_ms']:>8.1f}ms{r['views_over_simulation']:>10.1f}x"
        )
    if result.get("browser"):
        br = result["browser"]
        print(
            f"browser: key press -> redraw median {br['key_to_redraw_median_ms']:.0f} ms, "
            f"max {br['key_to_redraw_max_ms']:.0f} ms"
        )
    print("targets: views <= 150 ms, band <= 1000 ms")
    return 0


if __name__ == "__main__":
    sys.exit(main())
