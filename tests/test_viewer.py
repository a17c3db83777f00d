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
