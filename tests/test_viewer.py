"""The mission viewer (issue 15): the page's data, and the page in a real headless Chromium.

The browser is Debian's Chromium (``.ci/run`` and ``make test`` install it when missing),
driven by Playwright pointed at that binary (Playwright downloads no browser here). The
screenshot is kept in ``results/artifacts/`` for a person to look at.
"""

from __future__ import annotations

import base64
import json
import os
import re
import shutil
import zlib
from pathlib import Path

import numpy as np
import pytest

from possearch import fly, from_dict
from possearch.report.viewer import LEVELS, payload
from possearch.world.build import world
from tests.conftest import small_dict
from tests.helpers import ROOT, cli, write_small

CHROMIUM = os.environ.get("POSSEARCH_CHROMIUM") or shutil.which("chromium") or "/usr/bin/chromium"
ARTIFACTS = ROOT / "results" / "artifacts"
FLAGS = [
    "--no-sandbox",
    "--disable-gpu",
    "--disable-quic",
    "--no-first-run",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
]


def _inflate(text: str, dtype=np.uint8) -> np.ndarray:
    return np.frombuffer(zlib.decompress(base64.b64decode(text)), dtype=dtype)


def _run(tmp_path: Path, method: str, steps: int = 15, cfg: Path | None = None) -> Path:
    cfg = cfg or write_small(tmp_path / "s.toml")
    out = tmp_path / method.replace(":", "_")
    r = cli("run", "--config", str(cfg), "--method", method, "--steps", str(steps), "--out",
            str(out), "--no-figures", "--quiet")  # fmt: skip
    assert r.returncode == 0, r.stderr
    r = cli("view", str(out))
    assert r.returncode == 0, r.stderr
    assert (out / "mission.html").is_file()
    return out


def test_the_page_holds_every_steps_maps_to_a_256th(tmp_path):
    """The history the page draws against the mission flown again in-process: final layers
    within half a level, every step's estimates, positions and OSPA exactly."""
    out = _run(tmp_path, "possibilistic", steps=12)
    data = payload(out)
    sc = from_dict(small_dict())
    res = fly(sc, "possibilistic", 0, 0, 12, stop_epsilon=0.0)
    n = world(sc).grid.n_cells
    layers = _inflate(data["layers"]).reshape(12, 2, n)
    assert data["names"] == ["necessity", "possibility"]
    final = res.belief.maps()
    np.testing.assert_allclose(layers[-1, 0] / LEVELS, 1.0 - final["Pi0"], atol=0.5 / LEVELS)
    np.testing.assert_allclose(layers[-1, 1] / LEVELS, final["Pi1"], atol=0.5 / LEVELS)
    est = np.unpackbits(_inflate(data["estimates"]).reshape(12, -1), axis=1)[:, :n]
    np.testing.assert_array_equal(est[-1].astype(bool), res.belief.estimate_mask)
    assert est.sum(axis=1).tolist() == res.columns["n_estimates"].tolist()
    assert data["ospa"] == np.round(res.columns["ospa_m"], 1).tolist()
    poses = np.array(data["poses"])
    np.testing.assert_allclose(poses[1:, 0, 0], res.columns["x_m"], atol=0.05)
    np.testing.assert_allclose(poses[0, 0], res.starts[0, :2], atol=0.05)
    assert json.loads(json.dumps(data)) == data  # plain JSON, nothing else in the page


def test_view_refuses_a_directory_without_a_run(tmp_path):
    r = cli("view", str(tmp_path))
    assert r.returncode != 0
    assert "holds no history.npz" in r.stderr and "Traceback" not in r.stderr


def _browser():
    import playwright.sync_api as sync  # the test extra (make test installs it)

    if not Path(CHROMIUM).is_file():
        pytest.fail(f"headless Chromium not found at {CHROMIUM}: apt-get install chromium "
                    "(.ci/run and make test install it), or set POSSEARCH_CHROMIUM")  # fmt: skip
    return sync


def _open(p, url: str):
    browser = p.chromium.launch(executable_path=CHROMIUM, args=FLAGS)
    page = browser.new_page(viewport={"width": 1000, "height": 920})
    seen = {"errors": [], "requests": [], "failed": []}
    page.on("console", lambda m: seen["errors"].append(m.text) if m.type == "error" else None)
    page.on("pageerror", lambda e: seen["errors"].append(str(e)))
    page.on("request", lambda r: seen["requests"].append(r.url))
    page.on("requestfailed", lambda r: seen["failed"].append(r.url))
    page.goto(url)
    page.wait_for_function("window.possearchViewer && window.possearchViewer.ready",
                           timeout=30_000)  # fmt: skip
    return browser, page, seen


def test_the_viewer_in_headless_chromium(tmp_path):
    sync = _browser()
    out = _run(tmp_path, "possibilistic", steps=15)
    url = (out / "mission.html").resolve().as_uri()
    with sync.sync_playwright() as p:
        browser, page, seen = _open(p, url)
        state = page.evaluate("({...window.possearchViewer})")
        assert state["drawnStep"] == 15 and state["layer"] == "necessity" and state["frame"] == 14
        before = page.evaluate("document.getElementById('map').toDataURL()")
        page.focus("#step")
        page.keyboard.press("Home")  # the slider, moved as a person moves it
        assert page.evaluate("window.possearchViewer.drawnStep") == 1
        assert page.get_attribute("#map", "data-step") == "1"
        assert re.match(r"step 1 / 15 ", page.inner_text("#status"))
        after = page.evaluate("document.getElementById('map').toDataURL()")
        assert after != before  # the drawn step changed the picture
        page.keyboard.press("ArrowRight")
        assert page.evaluate("window.possearchViewer.drawnStep") == 2
        page.select_option("#layer", "possibility")
        assert page.evaluate("window.possearchViewer.layer") == "possibility"
        page.evaluate("window.possearchViewer.setStep(15)")
        colours = page.evaluate("""(() => {
            const c = document.getElementById('map'), d = c.getContext('2d')
                .getImageData(0, 0, c.width, c.height).data, seen = new Set();
            for (let i = 0; i < d.length; i += 4) seen.add(d[i] << 16 | d[i+1] << 8 | d[i+2]);
            return seen.size; })()""")
        assert colours > 20  # a map, not a blank canvas
        ARTIFACTS.mkdir(parents=True, exist_ok=True)
        shot = ARTIFACTS / "viewer.png"
        page.screenshot(path=str(shot))
        browser.close()
    assert seen["errors"] == [] and seen["failed"] == []
    assert seen["requests"] == [url]  # the page itself and nothing else, from no host
    import matplotlib.image

    image = matplotlib.image.imread(str(shot))
    assert image.shape[0] > 500 and float(np.std(image[..., :3])) > 0.05


def test_a_large_mission_keeps_every_sth_step_and_the_last(tmp_path):
    """Past the byte budget the history keeps steps 1, 1 + s, 1 + 2s, ... and the last one,
    each frame exactly the layers of its step."""
    from possearch.report.viewer import MissionHistory

    sc = from_dict(small_dict())
    n = world(sc).grid.n_cells
    history = MissionHistory(n, 10, budget=2 * n * 3)  # three steps' worth: stride 4
    seen = {}

    def on_step(k, belief, poses):
        history.add(belief, k)
        seen[k] = (1.0 - belief.maps()["Pi0"]).copy()

    res = fly(sc, "possibilistic", 0, 0, 10, stop_epsilon=0.0, on_step=on_step)
    history.save(tmp_path / "history.npz", res, sc)
    data = payload(tmp_path)
    assert history.stride == 4 and data["ks"] == [1, 5, 9, 10]
    assert data["frames"] == 4 and data["steps"] == 10
    layers = _inflate(data["layers"]).reshape(4, 2, n)
    for f, k in enumerate(data["ks"]):
        np.testing.assert_allclose(layers[f, 0] / LEVELS, seen[k], atol=0.5 / LEVELS)


def _layout(page) -> dict:
    return page.evaluate("""(() => {
        const r = e => document.getElementById(e).getBoundingClientRect();
        const main = document.getElementById('main').clientWidth, m = r('map'), s = r('side');
        const beside = Math.abs(s.top - m.top) < 1 && s.left > m.right;
        return {map: [m.left, m.top, m.width, m.height], beside: beside,
                available: beside ? main - s.width - 16 : main,
                bar: r('scaleline').width, scaleText: document.getElementById('scaletext')
                    .textContent, cellPixels: window.possearchViewer.cellPixels,
                scaleBar: window.possearchViewer.scaleBar}; })()""")


def _point_at(page, lay: dict, x_m: float, y_m: float, cell: float) -> dict:
    """Move the pointer over the map point (x_m, y_m) as a person would; the readout."""
    left, top, _, height = lay["map"]
    s = lay["cellPixels"]
    page.mouse.move(left + x_m / cell * s, top + height - y_m / cell * s)
    return {"pointer": page.evaluate("window.possearchViewer.pointer"),
            "text": page.inner_text("#readout")}  # fmt: skip


@pytest.mark.parametrize("size", [(1400, 1000), (800, 600)])
def test_the_viewer_fills_the_window_with_scale_pointer_chart_and_keys(tmp_path, size):
    """At two window sizes: the map takes >= 70 % of the width it has (aspect kept), the
    scale bar's pixels are its metres at the drawn cell size, the pointer readout gives the
    metres under a known pixel, the chart's step marker follows the slider, the keys step
    and play, the page stays offline and error-free; a resize redraws to the new width."""
    sync = _browser()
    out = _run(tmp_path, "possibilistic", steps=15)
    url = (out / "mission.html").resolve().as_uri()
    data = payload(out)
    with sync.sync_playwright() as p:
        browser = p.chromium.launch(executable_path=CHROMIUM, args=FLAGS)
        page = browser.new_page(viewport={"width": size[0], "height": size[1]})
        seen = {"errors": [], "requests": []}
        page.on("console", lambda m: seen["errors"].append(m.text) if m.type == "error" else None)
        page.on("pageerror", lambda e: seen["errors"].append(str(e)))
        page.on("request", lambda r: seen["requests"].append(r.url))
        page.goto(url)
        page.wait_for_function("window.possearchViewer && window.possearchViewer.ready")
        lay = _layout(page)
        assert lay["beside"] == (size[0] >= 1100)
        left, top, width, height = lay["map"]
        assert width >= 0.7 * lay["available"] - 1, lay
        assert height == pytest.approx(width * data["ny"] / data["nx"], abs=1.0)  # aspect
        assert lay["cellPixels"] == pytest.approx(width / data["nx"], rel=1e-9)
        metres = lay["scaleBar"]["metres"]
        assert lay["bar"] == pytest.approx(metres / data["cell"] * width / data["nx"], abs=0.5)
        assert lay["scaleText"] in (f"{metres / 1000:g} km", f"{metres:g} m")
        # the pointer over the centre of cell (3, 2): 3 500 m east, 2 500 m north
        got = _point_at(page, lay, 3500.0, 2500.0, data["cell"])
        tol = data["cell"] / lay["cellPixels"]  # a pixel, in metres
        assert got["pointer"]["x"] == pytest.approx(3500.0, abs=tol)
        assert got["pointer"]["y"] == pytest.approx(2500.0, abs=tol)
        assert f"x {got['pointer']['x']:.0f} m, y {got['pointer']['y']:.0f} m" in got["text"]
        assert got["pointer"]["lon"] is None  # a rectangle: metres only
        # the chart's marker follows the slider
        page.focus("#step")
        page.keyboard.press("Home")
        first = page.evaluate("window.possearchViewer.chartMarkerX")
        page.keyboard.press("End")
        last = page.evaluate("window.possearchViewer.chartMarkerX")
        page.keyboard.press("ArrowLeft")
        before_last = page.evaluate("window.possearchViewer.chartMarkerX")
        assert first < before_last < last
        # keys on the page: arrows step, space plays and pauses
        page.evaluate("document.activeElement.blur()")
        page.evaluate("window.possearchViewer.setStep(5)")
        page.keyboard.press("ArrowRight")
        assert page.evaluate("window.possearchViewer.drawnStep") == 6
        page.keyboard.press("ArrowLeft")
        page.keyboard.press("ArrowLeft")
        assert page.evaluate("window.possearchViewer.drawnStep") == 4
        page.keyboard.press(" ")
        assert page.evaluate("window.possearchViewer.playing()")
        page.keyboard.press(" ")
        assert not page.evaluate("window.possearchViewer.playing()")
        ARTIFACTS.mkdir(parents=True, exist_ok=True)
        page.screenshot(path=str(ARTIFACTS / f"viewer_{size[0]}x{size[1]}.png"))
        # a resize redraws the map to the new room
        page.set_viewport_size({"width": size[0] - 200, "height": size[1]})
        page.wait_for_function(f"document.getElementById('map').getBoundingClientRect().width"
                               f" != {width}")  # fmt: skip
        again = _layout(page)
        assert again["map"][2] >= 0.7 * again["available"] - 1
        browser.close()
    assert seen["errors"] == []
    assert seen["requests"] == [url]


def test_the_viewer_reads_lon_lat_under_the_pointer_on_the_lake(tmp_path):
    """On a geographic area the readout adds the longitude and latitude, interpolated in the
    run's lattice: within 1e-6 degrees of pyproj at the pointer's metres."""
    pytest.importorskip("pyproj")
    sync = _browser()
    out = _run(tmp_path, "possibilistic", steps=3, cfg=ROOT / "examples" / "lake" / "config.toml")
    url = (out / "mission.html").resolve().as_uri()
    data = payload(out)
    from possearch import load_toml

    geo = world(load_toml(ROOT / "examples" / "lake" / "config.toml")).geo
    with sync.sync_playwright() as p:
        browser = p.chromium.launch(executable_path=CHROMIUM, args=FLAGS)
        page = browser.new_page(viewport={"width": 1400, "height": 1000})
        page.goto(url)
        page.wait_for_function("window.possearchViewer && window.possearchViewer.ready")
        lay = _layout(page)
        w, h = data["nx"] * data["cell"], data["ny"] * data["cell"]
        for fx, fy in ((0.31, 0.47), (0.8, 0.15), (0.05, 0.95)):
            got = _point_at(page, lay, fx * w, fy * h, data["cell"])
            ptr = got["pointer"]
            lon, lat = geo.to_lonlat(ptr["x"], ptr["y"])
            assert ptr["lon"] == pytest.approx(float(lon), abs=1e-6)
            assert ptr["lat"] == pytest.approx(float(lat), abs=1e-6)
            assert f"lon {ptr['lon']:.6f}, lat {ptr['lat']:.6f}" in got["text"]
        ARTIFACTS.mkdir(parents=True, exist_ok=True)
        page.screenshot(path=str(ARTIFACTS / "viewer_lake.png"))
        browser.close()


def test_a_hostile_name_shows_as_text_in_the_viewer(tmp_path):
    """A scenario named ``</script><script>alert(1)</script>`` (the title the page draws):
    the page shows it as text, no script of it runs, no dialog opens (issue 25)."""
    sync = _browser()
    evil = "</script><script>alert(1)</script><img src=x onerror=alert(2)>"
    cfg = write_small(tmp_path / "evil.toml")
    text = cfg.read_text(encoding="utf-8").replace('name = "small"', f"name = {json.dumps(evil)}")
    assert evil in text
    cfg.write_text(text, encoding="utf-8")
    out = _run(tmp_path, "possibilistic", steps=3, cfg=cfg)
    url = (out / "mission.html").resolve().as_uri()
    dialogs: list[str] = []
    with sync.sync_playwright() as p:
        browser = p.chromium.launch(executable_path=CHROMIUM, args=FLAGS)
        page = browser.new_page()
        page.on("dialog", lambda d: (dialogs.append(d.message), d.dismiss()))  # before loading
        seen = {"errors": [], "requests": []}
        page.on("pageerror", lambda e: seen["errors"].append(str(e)))
        page.on("request", lambda r: seen["requests"].append(r.url))
        page.goto(url)
        page.wait_for_function("window.possearchViewer && window.possearchViewer.ready")
        page.evaluate("setTimeout(() => alert('the listener works'), 0)")
        page.wait_for_timeout(300)
        assert page.inner_text("h2") == f"{evil}: possibilistic"
        assert page.title() == f"possearch: {evil}: possibilistic"
        assert page.evaluate("document.querySelectorAll('img').length") == 0
        browser.close()
    assert dialogs == ["the listener works"] and seen["errors"] == []
    assert seen["requests"] == [url]
