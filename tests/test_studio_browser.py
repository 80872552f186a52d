"""The studio in a real headless Chromium (Debian's package), driven by Playwright.

The server runs as ``flexlink studio`` in a subprocess. The tests move sliders with the
keyboard, type into inputs, load a model file and save a controller, and check what
the browser received (Bokeh's data sources, read in the page) and what the page shows.
The saved ``controller.toml`` is run through ``flexlink simulate`` and its per-move
metrics, computed here from the CSV, must equal the page's table. Screenshots of the
main states go to ``$FLEXLINK_SCREENSHOTS`` (default ``studio-out/screenshots``).
"""

from __future__ import annotations

import csv
import math
import os
import re
import shutil
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

CHROMIUM = shutil.which("chromium") or shutil.which("chromium-browser")
ROOT = Path(__file__).resolve().parents[1]
SHOTS = Path(os.environ.get("FLEXLINK_SCREENSHOTS", ROOT / "studio-out" / "screenshots"))

if CHROMIUM is None:
    if os.environ.get("CI"):
        pytest.fail("CI needs Debian's chromium for the studio tests (.ci/run installs it)", pytrace=False)
    pytest.skip("chromium is not installed (apt-get install chromium)", allow_module_level=True)
sync_api = pytest.importorskip("playwright.sync_api")

ARGS = [
    "--headless",
    "--no-sandbox",
    "--disable-gpu",
    "--disable-quic",
    "--no-first-run",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
]


def _free_port() -> int:
    from flexlink.studio.server import free_port

    return free_port()


@pytest.fixture(scope="module")
def server(tmp_path_factory):
    from flexlink.config.controller_file import save_controller_parameters
    from flexlink.control.paper import paper_controller_parameters

    work = tmp_path_factory.mktemp("studio")
    start = work / "paper-controller.toml"
    save_controller_parameters(paper_controller_parameters(), start)
    port = _free_port()
    cmd = [sys.executable, "-m", "flexlink.cli", "studio", "--model", "paper", "--controller", str(start)]
    cmd += ["--port", str(port), "--out", str(work / "out")]
    log = work / "server.log"
    with log.open("w") as fh:  # a file, not a pipe: a full pipe would stall the server
        proc = subprocess.Popen(cmd, stdout=fh, stderr=subprocess.STDOUT, text=True, cwd=work)
    url = None
    deadline = time.monotonic() + 240
    while time.monotonic() < deadline and proc.poll() is None:
        m = re.search(r"open (http://\S+)", log.read_text())
        if m:
            url = m.group(1)
            break
        time.sleep(0.2)
    if url is None:
        proc.kill()
        pytest.fail("flexlink studio did not start:\n" + log.read_text())
    yield {"url": url, "work": work, "port": port}
    proc.terminate()
    try:
        proc.wait(10)
    except subprocess.TimeoutExpired:
        proc.kill()


@pytest.fixture(scope="module")
def browser():
    with sync_api.sync_playwright() as p:
        b = p.chromium.launch(executable_path=CHROMIUM, args=ARGS)
        yield b
        b.close()


@pytest.fixture()
def page(server, browser):
    pg = browser.new_page(viewport={"width": 1366, "height": 768})
    pg.goto(server["url"])
    _wait_status(pg, 1)
    yield pg
    pg.close()


def _div(pg, name: str) -> str:
    """The text of a Bokeh ``Div`` (its content lives in a shadow root)."""
    return pg.locator(f".fl-{name} .bk-clearfix").inner_text()


def _status(pg) -> str:
    return _div(pg, "status")


def _update_count(pg) -> int:
    m = re.search(r"update (\d+)", _status(pg))
    return int(m.group(1)) if m else 0


def _wait_status(pg, at_least: int, band: bool = True, timeout_s: float = 120.0) -> None:
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        text = _status(pg)
        if _update_count(pg) >= at_least and (not band or "payload band" in text):
            return
        time.sleep(0.05)
    raise AssertionError(f"page did not update to {at_least}: status {_status(pg)!r}, message {_message(pg)!r}")


def _settle(pg, timeout_s: float = 120.0) -> None:
    """Wait until the page has finished every update (band included) and no new one follows."""
    deadline = time.monotonic() + timeout_s
    last, since = -1, time.monotonic()
    while time.monotonic() < deadline:
        n, text = _update_count(pg), _status(pg)
        if n != last:
            last, since = n, time.monotonic()
        elif "payload band" in text and time.monotonic() - since > 0.8:
            return
        time.sleep(0.05)
    raise AssertionError(f"page did not settle: status {_status(pg)!r}")


def _message(pg) -> str:
    return _div(pg, "message")


def _source(pg, name: str, column: str) -> list[float]:
    """A column of a Bokeh data source as the browser holds it."""
    return pg.evaluate("([n, c]) => Array.from(Bokeh.documents[0].get_model_by_name(n).data[c])", [name, column])


def _table(pg) -> list[list[str]]:
    rows = pg.locator("#moves tr")
    out = []
    for i in range(1, rows.count()):
        out.append([c.strip() for c in rows.nth(i).locator("td").all_inner_texts()])
    return out


def _shot(pg, name: str) -> None:
    SHOTS.mkdir(parents=True, exist_ok=True)
    pg.screenshot(path=str(SHOTS / f"{name}.png"))


def _press(pg, css: str, key: str, times: int) -> None:
    handle = pg.locator(f"{css} .noUi-handle")
    handle.focus()
    for _ in range(times):
        handle.press(key)


def test_page_shows_every_view_with_the_paper_controller(page) -> None:
    rows = _table(page)
    assert len(rows) == 1
    # the paper's controller (eqs. 22-27) with the guarded switch: switch at 3.372 s (simulate)
    assert rows[0][3] == "3.372"
    theta_t = _source(page, "src_series", "theta_t")
    assert len(theta_t) > 100 and abs(theta_t[-1] - 0.5) < 2e-3
    band = _source(page, "src_band", "upper")
    assert len(band) > 100
    assert "stable" in _div(page, "badges")
    assert len(_source(page, "src_locus", "re")) > 100
    _shot(page, "studio-paper")


def test_dragging_kp_redraws_the_locus_marker_and_the_response(page) -> None:
    before_poles = _source(page, "src_kp", "re")
    before_vp = max(abs(v) for v in _source(page, "src_series", "V_p"))
    n = _update_count(page)
    _press(page, ".fl-kp", "PageDown", 4)
    _wait_status(page, n + 1)
    _settle(page)
    after_poles = _source(page, "src_kp", "re")
    after_vp = max(abs(v) for v in _source(page, "src_series", "V_p"))
    assert after_poles != before_poles
    assert after_vp != before_vp
    title = page.locator(".fl-kp .bk-slider-title").inner_text()
    value = float(re.search(r"K_p \[V s/m\]: ([-0-9.]+)", title).group(1))
    assert value < 153.0


def test_typed_setpoints_give_one_table_row_per_move(page) -> None:
    n = _update_count(page)
    box = page.locator(".fl-setpoints input")
    box.fill("0:0.5, 8:0.2, 16:-0.3")
    box.press("Enter")
    dur = page.locator(".fl-duration input")
    dur.fill("24")
    dur.press("Enter")
    _wait_status(page, n + 1)
    deadline = time.monotonic() + 30
    while len(_table(page)) != 3 and time.monotonic() < deadline:
        time.sleep(0.05)
    rows = _table(page)
    assert [r[2] for r in rows] == ["0.5", "0.2", "-0.3"]
    _shot(page, "studio-three-moves")


def test_bad_input_shows_a_message_and_the_server_keeps_working(page) -> None:
    box = page.locator(".fl-setpoints input")
    box.fill("0:0.5, 0:0.2")
    box.press("Enter")
    deadline = time.monotonic() + 20
    while "twice" not in _message(page) and time.monotonic() < deadline:
        time.sleep(0.05)
    assert "time 0 s appears twice" in _message(page)
    _shot(page, "studio-error")
    box.fill("0:0.3")
    box.press("Enter")
    deadline = time.monotonic() + 30
    while _message(page) != "" and time.monotonic() < deadline:
        time.sleep(0.05)
    _settle(page)
    assert _message(page) == ""
    assert _table(page)[0][2] == "0.3"


def test_loading_a_model_file_redesigns_for_it(page, tmp_path) -> None:
    src = (ROOT / "src" / "flexlink" / "data" / "paper.toml").read_text()
    # a stiffer link: every modal frequency 20 % higher (w^2 x 1.44)
    stiff = re.sub(
        r"(coupling_den|piezo_den) = \[([^,]+), ([^,]+), ([^\]]+)\]",
        lambda m: f"{m.group(1)} = [{m.group(2)}, {float(m.group(3)) * 1.2!r}, {float(m.group(4)) * 1.44!r}]",
        src,
    )
    assert stiff != src
    path = tmp_path / "stiff.toml"
    path.write_text(stiff)
    n = _update_count(page)
    page.locator(".fl-model-file input[type=file]").set_input_files(str(path))
    _wait_status(page, n + 1, timeout_s=180)
    deadline = time.monotonic() + 60
    while "stiff" not in _div(page, "title") and time.monotonic() < deadline:
        time.sleep(0.1)
    title = _div(page, "title")
    assert "stiff" in title
    w1 = float(re.search(r"w_1 = ([0-9.]+)", title).group(1))
    assert w1 == pytest.approx(math.sqrt(43.42) * 1.2, rel=2e-3)
    assert "loaded stiff.toml" in _message(page)


def _metrics_from_csv(path: Path, setpoints: list[tuple[float, float]]) -> list[tuple[float, float]]:
    """Switch and settling time per move from ``flexlink simulate``'s CSV (independent of the studio)."""
    with path.open() as fh:
        rows = list(csv.DictReader(fh))
    t = np.array([float(r["t_s"]) for r in rows])
    theta_t = np.array([float(r["theta_t_rad"]) for r in rows])
    v_tip = np.array([float(r["v_tip_m_s"]) for r in rows])
    stage = np.array([int(r["stage"]) for r in rows])
    out = []
    for i, (start, target) in enumerate(setpoints):
        stop = setpoints[i + 1][0] if i + 1 < len(setpoints) else math.inf
        idx = np.flatnonzero((t >= start - 1e-12) & (t < stop - 1e-12))
        st = stage[idx]
        sw = [j for j in range(1, idx.size) if st[j] == 2 and st[j - 1] == 1]
        switch = t[idx[sw[0]]] - start if sw else math.nan
        bad = (np.abs(theta_t[idx] - target) > 1e-3) | (np.abs(v_tip[idx]) > 3e-4)
        last = np.flatnonzero(bad)
        settle = (
            math.nan if last.size and last[-1] == idx.size - 1 else (t[idx[last[-1] + 1]] - start if last.size else 0.0)
        )
        out.append((switch, settle))
    return out


def test_saved_controller_reproduces_the_page_through_flexlink_simulate(page, server, tmp_path) -> None:
    n = _update_count(page)
    _press(page, ".fl-kc", "ArrowLeft", 10)
    _wait_status(page, n + 1)
    _settle(page)
    box = page.locator(".fl-setpoints input")
    box.fill("0:0.5, 8:0.2")
    box.press("Enter")
    deadline = time.monotonic() + 30
    while len(_table(page)) != 2 and time.monotonic() < deadline:
        time.sleep(0.05)
    _settle(page)
    rows = _table(page)
    assert len(rows) == 2
    target = tmp_path / "from-page.toml"
    save = page.locator(".fl-save-path input")
    save.fill(str(target))
    save.press("Enter")
    page.locator(".fl-save button").click()
    deadline = time.monotonic() + 20
    while not target.exists() and time.monotonic() < deadline:
        time.sleep(0.05)
    assert target.exists(), _message(page)
    _shot(page, "studio-saved")
    out = tmp_path / "sim"
    cmd = [sys.executable, "-m", "flexlink.cli", "simulate", "--model", "paper", "--controller", str(target)]
    cmd += ["--setpoints", "0:0.5,8:0.2", "--duration", "10", "--out", str(out), "--no-figures"]
    done = subprocess.run(cmd, capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stderr
    computed = _metrics_from_csv(out / "timeseries.csv", [(0.0, 0.5), (8.0, 0.2)])
    for row, (switch, settle) in zip(rows, computed, strict=True):
        shown_switch = row[3]
        shown_settle = row[4]
        if math.isfinite(switch):
            assert shown_switch == f"{switch:.3f}"
        else:
            assert shown_switch == "no switch"
        if math.isfinite(settle):
            assert shown_settle == f"{settle:.3f}"
        else:
            assert shown_settle == "never settled"


def test_tune_runs_in_the_background_and_becomes_the_start(page) -> None:
    before = _source(page, "src_kp", "re")
    gens = page.locator(".fl-gens input")
    gens.fill("1")
    gens.press("Enter")
    page.locator(".fl-tune button").click()
    deadline = time.monotonic() + 600
    while "tuned:" not in _div(page, "tune-status") and time.monotonic() < deadline:
        assert "tune:" not in _message(page), _message(page)
        time.sleep(0.2)
    text = _div(page, "tune-status")
    m = re.search(r"score ([0-9.]+) s .* against ([0-9.]+) s before; (\d+) simulations", text)
    assert m, text
    assert float(m.group(1)) <= float(m.group(2))  # the tuner keeps the reference when nothing beats it
    assert int(m.group(3)) > 0
    _settle(page)
    assert len(_table(page)) >= 1
    if float(m.group(1)) < float(m.group(2)):
        assert _source(page, "src_kp", "re") != before
    _shot(page, "studio-tuned")
