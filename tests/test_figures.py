"""Figures that tell methods apart (issue 24): with 9 methods, every figure type draws each
method in a colour at CIELAB delta E (CIE76) > 20 from every other's, with its own marker,
the same colour and marker in every figure of the report, and the legend outside the data.

The figures are caught as they are saved (``plotting.save`` wrapped): what is checked is
what matplotlib was asked to draw, the colour converted to CIELAB here, independently of
the palette's code.
"""

from __future__ import annotations

import itertools
from pathlib import Path
from typing import Any

import numpy as np
import pytest

pytest.importorskip("matplotlib")

from possearch.cli import main  # noqa: E402
from possearch.report import (
    plotting,  # noqa: E402
    plotting_studies,  # noqa: E402
    tables,  # noqa: E402
)

METHODS = [
    "possibilistic",
    "bayes-true",
    "bayes-mid",
    "bayes-lo",
    "bayes-hi",
    "possibilistic-profile",
    "possibilistic-shared",
    "possibilistic:lawnmower",
    "bayes-true:lawnmower",
]
#: the least CIE76 distance between two methods' colours
DELTA_E = 20.0


def lab(colour: Any) -> np.ndarray:
    """sRGB (D65) to CIELAB, from the standard's formulas."""
    from matplotlib.colors import to_rgb

    rgb = np.array(to_rgb(colour))
    lin = np.where(rgb <= 0.04045, rgb / 12.92, ((rgb + 0.055) / 1.055) ** 2.4)
    m = np.array([[0.4124, 0.3576, 0.1805], [0.2126, 0.7152, 0.0722], [0.0193, 0.1192, 0.9505]])
    xyz = m @ lin / np.array([0.95047, 1.0, 1.08883])
    f = np.where(xyz > (6 / 29) ** 3, np.cbrt(xyz), xyz / (3 * (6 / 29) ** 2) + 4 / 29)
    return np.array([116 * f[1] - 16, 500 * (f[0] - f[1]), 200 * (f[1] - f[2])])


def test_lab_by_hand():
    assert np.allclose(lab("#000000"), [0, 0, 0], atol=1e-9)
    assert np.allclose(lab("#ffffff"), [100, 0, 0], atol=0.05)
    assert np.allclose(lab("#ff0000"), [53.24, 80.09, 67.20], atol=0.1)  # the sRGB red


class Caught:
    """Per saved figure: each labelled line's colour and marker, and its legends' boxes."""

    def __init__(self) -> None:
        self.lines: dict[str, dict[str, tuple[tuple[float, ...], str]]] = {}
        self.legend_outside: dict[str, bool] = {}
        self.cells: dict[str, dict[str, tuple[float, ...]]] = {}

    def save(self, fig: Any, path: Path, dpi: int) -> None:
        from matplotlib.colors import to_rgba
        from matplotlib.image import AxesImage

        fig.canvas.draw()
        lines: dict[str, tuple[tuple[float, ...], str]] = {}
        outside = True
        for ax in fig.axes:
            for ln in ax.get_lines():
                name = ln.get_label()
                if not name.startswith("_"):
                    lines[name] = (to_rgba(ln.get_color()), str(ln.get_marker()))
            legend = ax.get_legend()
            if legend is not None:
                lb = legend.get_window_extent()
                outside &= all(not lb.overlaps(a.get_window_extent()) for a in fig.axes)
            for im in ax.get_images():  # the winner map: a method's colour per cell
                if isinstance(im, AxesImage) and path.name == "sweep_winner.png":
                    texts = {t.get_text() for t in ax.texts}
                    cmap = im.get_cmap()
                    self.cells[path.name] = {
                        m: to_rgba(cmap(i)) for i, m in enumerate(METHODS) if m in texts
                    }
        self.lines[path.name] = lines
        self.legend_outside[path.name] = outside
        path.write_bytes(b"")


@pytest.fixture(scope="module")
def caught(tmp_path_factory) -> Caught:
    c = Caught()
    mp = pytest.MonkeyPatch()
    mp.setattr(plotting, "save", c.save)
    mp.setattr(plotting_studies, "save", c.save)  # the studies' figures save through it too
    try:
        out = tmp_path_factory.mktemp("nine")
        code = main(["experiment", "--preset", "paper", "--methods", ",".join(METHODS),
                     "--runs", "1", "--steps", "3", "--workers", "1", "--out", str(out / "exp"),
                     "--quiet", "--no-figures"])  # fmt: skip
        assert code == 0
        data = tables.load(out / "exp")  # the report draws in a forked child: draw here
        try:
            plotting_studies.experiment_figures(
                data, plotting_studies.experiment_paths(data), out / "exp"
            )
        finally:
            data.store.close()
        axes = [{"name": "sensor.band_position", "levels": [(0.0,), (0.5,), (1.0,)]},
                {"name": "search.tau", "levels": [(0.7,), (0.8,), (0.9,)]}]  # fmt: skip
        levels = list(itertools.product(range(3), range(3)))
        rng = np.random.default_rng(3)
        final = {m: np.sort(rng.uniform(2e4, 4e4, (9, 3)), axis=1)[:, [1, 0, 2]] for m in METHODS}
        regret = {m: np.abs(v - v.min()) for m, v in final.items()}
        winners = [METHODS[p % len(METHODS)] for p in range(len(levels))]
        (out / "sweep").mkdir()
        plotting_studies.sweep_figures(axes, levels, METHODS, final, regret, winners, out / "sweep")
    finally:
        mp.undo()
    return c


def test_every_figure_type_was_drawn(caught):
    want = {"fig1_scenario.png", "fig3_ospa.png", "fig4_pos.png", "fig5_efficiency.png",
            "sweep_ospa.png", "sweep_regret.png", "sweep_winner.png"}  # fmt: skip
    assert want <= set(caught.lines)
    for name in want - {"sweep_winner.png"}:
        assert set(METHODS) <= set(caught.lines[name]), name


def test_methods_are_far_apart_in_colour_and_differ_in_marker(caught):
    for name, lines in caught.lines.items():
        drawn = {m: v for m, v in lines.items() if m in METHODS}
        for (a, (ca, ma)), (b, (cb, mb)) in itertools.combinations(drawn.items(), 2):
            d = float(np.linalg.norm(lab(ca[:3]) - lab(cb[:3])))
            assert d > DELTA_E, f"{name}: {a} and {b} are delta E {d:.1f} apart"
            assert ma != mb, f"{name}: {a} and {b} share the marker {ma}"
    cells = caught.cells["sweep_winner.png"]
    assert len(cells) == len(METHODS)
    for (a, ca), (b, cb) in itertools.combinations(cells.items(), 2):
        assert np.linalg.norm(lab(ca[:3]) - lab(cb[:3])) > DELTA_E, (a, b)


def test_a_method_looks_the_same_in_every_figure(caught):
    seen: dict[str, tuple[tuple[float, ...], str]] = {}
    for name, lines in caught.lines.items():
        for m, look in lines.items():
            if m in METHODS:
                assert seen.setdefault(m, look) == look, f"{m} changes look in {name}"
    for m, colour in caught.cells["sweep_winner.png"].items():
        assert colour == seen[m][0], f"{m}: winner map colour differs"
    # the paper's methods keep their colours whatever the report holds
    alone = plotting.styles(["bayes-mid", "possibilistic"])
    assert alone["bayes-mid"].colour == plotting.styles(METHODS)["bayes-mid"].colour


def test_legends_sit_outside_the_data(caught):
    for name in ("fig1_scenario.png", "fig3_ospa.png", "fig4_pos.png", "fig5_efficiency.png",
                 "sweep_ospa.png", "sweep_regret.png"):  # fmt: skip
        assert caught.legend_outside[name], name


def test_planners_keep_their_line_style():
    look = plotting.styles(["bayes-true", "bayes-true:mcts", "possibilistic:mcts", "bayes-mid"])
    assert look["bayes-true"].dash == look["bayes-mid"].dash == "-"
    assert look["bayes-true:mcts"].dash == look["possibilistic:mcts"].dash != "-"
    many = plotting.styles([f"m{i}" for i in range(20)])
    assert len({(s.colour, s.marker) for s in many.values()}) == 20  # colours repeat, pairs not


def test_the_painters_processes_draw_the_same_files_as_drawing_inline(tmp_path, small):
    """``possearch run`` draws its figures in forked processes (issue 26): the same PNG bytes
    as drawn in the process itself, pd.png drawn before the mission ends included."""
    from possearch.mission import fly
    from possearch.report.plotting import Painter, figure_jobs, pd_png

    res = fly(small, "bayes-mid", 1, steps=8)
    inline, forked = tmp_path / "inline", tmp_path / "forked"
    inline.mkdir()
    forked.mkdir()
    names = [f(*args) for f, args in figure_jobs(res, small, inline)]
    painter = Painter()
    try:
        painter.early(pd_png, small, forked / "pd.png")
        assert painter.draw(figure_jobs(res, small, forked)) == names
    finally:
        painter.close()
    assert names == ["scenario.png", "pd.png", "maps.png"]
    for name in names:
        assert (forked / name).read_bytes() == (inline / name).read_bytes(), name


def test_one_painter_draws_the_figures_side_by_side_as_drawn_inline(tmp_path, small):
    # with one painter (two cores) the figures are drawn at once in forks of it: the same
    # bytes as drawn inline, in order; a figure that fails is one error naming it, and no
    # fork is left behind
    import os

    from possearch.mission import fly
    from possearch.report.plotting import Painter, figure_jobs

    res = fly(small, "possibilistic", 2, steps=8)
    inline, forked = tmp_path / "inline", tmp_path / "forked"
    inline.mkdir()
    forked.mkdir()
    names = [f(*args) for f, args in figure_jobs(res, small, inline)]
    painter = Painter(1)
    try:
        jobs = figure_jobs(res, small, forked)
        painter.start(jobs)
        assert len(painter.started) == 3
        assert painter.draw(jobs) == names
        bad = [jobs[0], (_fails, (forked / "broken.png",))]
        painter.start(bad)
        with pytest.raises(RuntimeError, match=r"broken.png: ValueError: no such figure"):
            painter.draw(bad)
        workers = [w.pid for w in painter.pool._pool]  # type: ignore[attr-defined]
    finally:
        painter.close()
    for name in names:
        assert (forked / name).read_bytes() == (inline / name).read_bytes(), name
    for pid in workers:
        assert not Path(f"/proc/{pid}").exists() or "zombie" in Path(
            f"/proc/{pid}/status").read_text().lower()  # fmt: skip
    assert not os.listdir(forked) or "broken.png" not in os.listdir(forked)


def _fails(path):
    raise ValueError("no such figure")


@pytest.mark.slow
@pytest.mark.parametrize("sig", ["SIGTERM", "SIGINT", "SIGKILL"])
def test_a_run_stopped_while_its_painter_waits_leaves_no_process(tmp_path, sig):
    import os
    import signal
    import subprocess
    import sys
    import time

    from tests.helpers import ROOT, as_foreground

    p = subprocess.Popen(
        [sys.executable, "-m", "possearch", "run", "--preset", "paper", "--steps", "5000",
         "--out", str(tmp_path / "r")],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, cwd=ROOT,
        start_new_session=True, preexec_fn=as_foreground,
    )  # fmt: skip
    deadline = time.monotonic() + 120
    children = Path(f"/proc/{p.pid}/task/{p.pid}/children")
    while not children.read_text().split():  # the painter is forked before the mission flies
        assert time.monotonic() < deadline and p.poll() is None, "the run never started"
        time.sleep(0.05)
    time.sleep(1.0)  # matplotlib loaded: the painter waits for the figures
    assert p.poll() is None
    os.kill(p.pid, getattr(signal, sig))
    _, err = p.communicate(timeout=60)  # the painter's processes hold no pipe open
    if sig == "SIGKILL":
        assert p.returncode == -signal.SIGKILL
    else:
        assert p.returncode == 128 + getattr(signal, sig), err
        assert len(err.strip().splitlines()) == 1, err
    deadline = time.monotonic() + 10
    while True:  # every process of the run's session is gone
        try:
            os.killpg(p.pid, 0)
        except ProcessLookupError:
            break
        assert time.monotonic() < deadline, "a painter process outlived the run"
        time.sleep(0.1)


def test_without_a_pool_the_run_draws_its_figures_itself(tmp_path, monkeypatch):
    from possearch.report import plotting
    from tests.helpers import write_small

    def no_pool(self, workers=2):
        raise OSError(38, "Function not implemented")  # sem_open on a system without it

    monkeypatch.setattr(plotting.Painter, "__init__", no_pool)
    cfg = write_small(tmp_path / "s.toml")
    out = tmp_path / "r"
    assert main(["run", "--config", str(cfg), "--steps", "3", "--out", str(out), "--quiet"]) == 0
    for name in ("scenario.png", "pd.png", "maps.png"):
        assert (out / name).stat().st_size > 1000, name
