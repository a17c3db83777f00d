"""Figures (SPEC §8). Optional: needs ``pip install 'possearch[plot]'`` (matplotlib).

Each ``plot_*`` function draws on a given ``ax`` and returns what it drew; the
``*_figure(s)`` helpers make files for the CLI. No science here: everything plotted is
computed by the library.
"""

from __future__ import annotations

import warnings
from pathlib import Path
from typing import Any, NamedTuple

import numpy as np
from numpy.typing import NDArray

from possearch.config.scenario import Scenario
from possearch.files import atomic_target
from possearch.records import presence_layers
from possearch.report.painter import Painter, _plt, draw_side_by_side  # noqa: F401 (re-exported)
from possearch.world.build import world
from possearch.world.grid import Grid
from possearch.world.sensor import range_grid

#: colours of the methods: Okabe & Ito's colour-blind-safe eight (yellow last, it is faint on
#: white), then Tol's wine, indigo, olive and a brown, and grey: any two at least 26 apart in
#: CIELAB (CIE76 delta E; the closest pair is the two blues)
PALETTE: tuple[str, ...] = (
    "#000000", "#0072B2", "#D55E00", "#009E73", "#E69F00", "#CC79A7", "#332288", "#56B4E9",
    "#882255", "#999933", "#661100", "#999999", "#F0E442",
)  # fmt: skip
#: the paper's methods and the robust maps keep their colour in every report
COLOURS = {
    "possibilistic": "#000000",
    "bayes-true": "#0072B2",
    "bayes-mid": "#D55E00",
    "bayes-lo": "#E69F00",
    "bayes-hi": "#009E73",
    "possibilistic-profile": "#CC79A7",
    "possibilistic-shared": "#332288",
}
#: a marker per method, in the order of the report's methods
MARKERS: tuple[str, ...] = ("o", "s", "^", "D", "v", "P", "X", "*", "h", "<", ">", "p", "d")
#: line styles of the planners, in order of appearance in a report (greedy always solid)
DASHES: tuple[Any, ...] = ("--", ":", "-.", (0, (5, 1)), (0, (1, 1)), (0, (3, 1, 1, 1, 1, 1)))


class Style(NamedTuple):
    """How one method is drawn: its colour, its planner's line style and its marker."""

    colour: str
    dash: Any
    marker: str


def styles(names: list[str]) -> dict[str, Style]:
    """A distinct colour and marker per method and a line style per planner, fixed by the
    order of ``names`` (pass a report's whole list of methods, so that every figure of the
    report draws a method alike): the paper's methods keep their colours of
    :data:`COLOURS`, the others take the free colours of :data:`PALETTE` in order; greedy is
    solid. Beyond 13 methods colours repeat, each with another marker."""
    fixed = [COLOURS[n] for n in dict.fromkeys(names) if n in COLOURS]
    free = iter([c for c in PALETTE if c not in fixed] + list(PALETTE) * len(names))
    dash: dict[str, Any] = {"greedy": "-"}
    out: dict[str, Style] = {}
    for name in dict.fromkeys(names):
        planner = name.partition(":")[2] or "greedy"
        if planner not in dash:
            dash[planner] = DASHES[(len(dash) - 1) % len(DASHES)]
        colour = COLOURS.get(name) or next(free)
        n, m = len(out), len(MARKERS)
        out[name] = Style(colour, dash[planner], MARKERS[(n + n // m) % m])
    return out


def outside_legend(ax: Any, fontsize: float = 7, **kw: Any) -> Any:
    """The legend right of the axes, outside the data."""
    return ax.legend(loc="upper left", bbox_to_anchor=(1.02, 1.0), borderaxespad=0.0,
                     fontsize=fontsize, **kw)  # fmt: skip


def marks(n: int, i: int) -> tuple[int, int]:
    """``markevery`` for curve ``i`` of ``n`` points: about ten markers, staggered per curve
    so that curves on top of each other still show each one's marker."""
    step = max(1, n // 10)
    return ((i * step) // 7 % step, step)


def ink(colour: str) -> str:
    """Black or white, whichever reads on ``colour`` (its relative luminance)."""
    from matplotlib.colors import to_rgb

    r, g, b = (c / 12.92 if c <= 0.04045 else ((c + 0.055) / 1.055) ** 2.4 for c in to_rgb(colour))
    return "k" if 0.2126 * r + 0.7152 * g + 0.0722 * b > 0.18 else "w"


def save(fig: Any, path: Path, dpi: int) -> None:
    """``fig.savefig`` to a temporary name, renamed into place (never half a PNG)."""
    with atomic_target(path) as tmp:
        fig.savefig(tmp, dpi=dpi, bbox_inches="tight")


def available() -> bool:
    """Whether matplotlib (the ``[plot]`` extra) is installed: found, not imported (its
    import is a tenth of a warm ``possearch run``; the painter's processes import it)."""
    import importlib.util

    try:
        return importlib.util.find_spec("matplotlib") is not None
    except (ImportError, ValueError):
        return False


def plot_scenario(
    ax: Any,
    scenario: Scenario,
    targets: NDArray[np.float64],
    paths: dict[str, NDArray[np.float64]] | None = None,
    background: NDArray[np.float64] | None = None,
    background_label: str = "",
    methods: list[str] | None = None,
) -> list[Any]:
    """Figure 1: the area, the target regions, the true targets, trajectories (km), each
    drawn in its method's :func:`styles` (``methods``: the report's list; a path named
    ``METHOD drone D`` takes its method's style, its start labelled D)."""
    from matplotlib.patches import Rectangle

    g = world(scenario).grid
    drawn: list[Any] = []
    if background is not None:
        im = ax.imshow(
            screen(background, g.ny, g.nx),
            origin="lower",
            extent=(0, g.width_m / 1e3, 0, g.height_m / 1e3),
            cmap="viridis",
            vmin=0.0,
            vmax=1.0,
            interpolation="nearest",
        )
        ax.figure.colorbar(im, ax=ax, label=background_label, shrink=0.8)
        drawn.append(im)
    if scenario.targets.placement == "corners":
        c = scenario.targets.corner_m / 1e3
        for x0, y0 in ((0.0, g.height_m / 1e3 - c), (g.width_m / 1e3 - c, 0.0)):
            r = Rectangle((x0, y0), c, c, fill=False, ls="--", ec="grey", lw=1)
            ax.add_patch(r)
            drawn.append(r)
    drawn.append(
        ax.scatter(
            targets[:, 0] / 1e3,
            targets[:, 1] / 1e3,
            s=8,
            marker="s",
            c="k",
            label="true targets",
            zorder=3,
        )
    )
    look = styles(list(methods if methods is not None else paths or {}))
    for name, p in (paths or {}).items():
        method, _, drone = name.partition(" drone ")
        st = look.get(method) or look[name]
        (line,) = ax.plot(p[:, 0] / 1e3, p[:, 1] / 1e3, lw=1.2, label=name, color=st.colour,
                          ls=st.dash, marker=st.marker, ms=4, markevery=[0])  # fmt: skip
        if drone:
            ax.annotate(drone, (p[0, 0] / 1e3, p[0, 1] / 1e3), fontsize=6, color=st.colour,
                        xytext=(3, 3), textcoords="offset points")  # fmt: skip
        drawn.append(line)
    ax.set_xlim(0, g.width_m / 1e3)
    ax.set_ylim(0, g.height_m / 1e3)
    ax.set_aspect("equal")
    ax.set_xlabel("x (km, east)")
    ax.set_ylabel("y (km, north)")
    outside_legend(ax)
    return drawn


def plot_pd(ax: Any, scenario: Scenario) -> list[Any]:
    """Figure 2: the Pd band, the true curve and the mid-point curve versus range."""
    s = scenario.sensor
    d = range_grid(s.max_range_m, 801)
    band = world(scenario).band
    lo, hi = band.bounds(d)
    drawn = [
        ax.fill_between(d / 1e3, lo, hi, color="tab:green", alpha=0.35, label="Pd band"),
        ax.plot(d / 1e3, world(scenario).true_curve(d), "r-", lw=2, label="true Pd")[0],
        ax.plot(d / 1e3, band.mid(d), "b--", lw=1.5, label="mid-point Pd")[0],
    ]
    ax.set_xlabel("range (km)")
    ax.set_ylabel("probability of detection")
    ax.set_ylim(0, 1.02)
    ax.set_xlim(0, s.max_range_m / 1e3)
    ax.legend()
    return drawn


def plot_ospa(
    ax: Any,
    k: NDArray,
    bands: dict[str, tuple[NDArray, NDArray, NDArray]],
    cutoff_m: float,
    xlabel: str = "step k",
    methods: list[str] | None = None,
) -> list[Any]:
    """Figure 3: mean OSPA versus k (or any x) with a 95 % band per curve (km), each curve in
    its :func:`styles` (``methods``: the report's list, default the curves')."""
    drawn = []
    look = styles(list(methods if methods is not None else bands))
    for i, (name, (mean, lo, hi)) in enumerate(bands.items()):
        st = look[name]
        (line,) = ax.plot(k, mean / 1e3, lw=1.6, label=name, color=st.colour, ls=st.dash,
                          marker=st.marker, ms=4, markevery=marks(len(k), i))  # fmt: skip
        drawn.append(line)
        drawn.append(ax.fill_between(k, lo / 1e3, hi / 1e3, alpha=0.2, color=line.get_color()))
    ax.axhline(cutoff_m / 1e3, color="grey", lw=0.8, ls=":")
    ax.set_xlabel(xlabel)
    ax.set_ylabel("mean OSPA (km)")
    ax.set_xlim(k[0], k[-1])
    ax.set_ylim(0, cutoff_m / 1e3 * 1.05)
    outside_legend(ax)
    return drawn


def compare_figure(
    seconds: NDArray,
    bands: dict[str, tuple[NDArray, NDArray, NDArray]],
    cutoff_m: float,
    title: str,
    path: Path,
) -> None:
    """Mean OSPA against elapsed time of several experiments' methods, one figure."""
    plt = _plt()
    fig, ax = plt.subplots(figsize=(7.5, 4.8))
    plot_ospa(ax, seconds / 3600.0, bands, cutoff_m, "elapsed time (h)")
    ax.set_title(title, fontsize=10)
    save(fig, path, dpi=110)
    plt.close(fig)


#: maps are drawn with at most this many pixels on a side (block means beyond)
SCREEN = 1200
#: labels longer than this are cut
LABEL = 80


def screen(values: NDArray, ny: int, nx: int) -> NDArray[np.float64]:
    """A ``(ny, nx)`` map reduced to at most :data:`SCREEN` pixels a side by block means
    (NaN cells ignored), so a 5e7-cell area draws like a small one."""
    m = values.reshape(ny, nx)
    f = max(1, -(-max(ny, nx) // SCREEN))
    if f == 1:
        return m
    py, px = -ny % f, -nx % f
    padded = np.pad(m.astype(np.float64), ((0, py), (0, px)), constant_values=np.nan)
    blocks = padded.reshape(padded.shape[0] // f, f, padded.shape[1] // f, f)
    with np.errstate(all="ignore"), warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)  # an all-NaN (inactive) block
        return np.nanmean(blocks, axis=(1, 3))


def label(text: str) -> str:
    """A title cut to :data:`LABEL` characters."""
    return text if len(text) <= LABEL else text[: LABEL - 3] + "..."


def plot_map(ax: Any, grid: Grid, values: NDArray[np.float64], title: str) -> Any:
    """A map over the cells; inactive cells are left blank."""
    shown = np.where(grid.active, values, np.nan) if grid.mask is not None else values
    im = ax.imshow(
        screen(shown, grid.ny, grid.nx),
        origin="lower",
        extent=(0, grid.width_m / 1e3, 0, grid.height_m / 1e3),
        vmin=0.0,
        vmax=1.0,
        cmap="viridis",
        interpolation="nearest",
    )
    ax.set_title(label(title), fontsize=9)
    ax.set_xlabel("x (km)")
    ax.set_ylabel("y (km)")
    ax.figure.colorbar(im, ax=ax, shrink=0.8)
    return im


def presence_maps(belief_maps: dict[str, NDArray[np.float64]]) -> dict[str, NDArray]:
    """The maps a user reads: threat map, or necessity and possibility of presence."""
    titles = {
        "P": "threat map P",
        "necessity": "necessity of presence 1 - Pi0",
        "possibility": "possibility of presence Pi1",
    }
    return {titles[k]: v for k, v in presence_layers(belief_maps).items()}


def mission_figures(result: Any, scenario: Scenario, out: Path) -> list[str]:
    """``scenario.png``, ``pd.png`` and ``maps.png`` of one mission."""
    return [f(*args) for f, args in figure_jobs(result, scenario, out)]


def figure_jobs(result: Any, scenario: Scenario, out: Path) -> list[tuple[Any, tuple]]:
    """The three figures of :func:`mission_figures` as ``(function, arguments)`` of plain
    data, each drawn on its own (a :class:`Painter` draws them side by side)."""
    paths = (
        {result.method: result.path}
        if result.n_drones == 1
        else {f"{result.method} drone {i}": path for i, path in enumerate(result.paths)}
    )
    title = label(f"{scenario.name}: {result.method}, {result.n_steps} steps")
    maps = presence_maps(result.belief.maps())
    return [
        (scenario_png, (scenario, result.targets, paths, title, out / "scenario.png")),
        (pd_png, (scenario, out / "pd.png")),
        (maps_png, (result.grid, maps, list(result.paths), result.targets, out / "maps.png")),
    ]


def scenario_png(scenario: Scenario, targets, paths, title: str, path: Path) -> str:
    plt = _plt()
    fig, ax = plt.subplots(figsize=(7, 6.3))
    plot_scenario(ax, scenario, targets, paths)
    ax.set_title(title)
    save(fig, path, dpi=110)
    plt.close(fig)
    return path.name


def pd_png(scenario: Scenario, path: Path) -> str:
    plt = _plt()
    fig, ax = plt.subplots(figsize=(6, 4))
    plot_pd(ax, scenario)
    save(fig, path, dpi=110)
    plt.close(fig)
    return path.name


def maps_png(grid: Any, maps: dict[str, Any], paths: list, targets, path: Path) -> str:
    plt = _plt()
    fig, axes = plt.subplots(1, len(maps), figsize=(6.5 * len(maps), 5.5), squeeze=False)
    for ax, (title, values) in zip(axes[0], maps.items(), strict=True):
        plot_map(ax, grid, values, title)
        for p in paths:
            ax.plot(p[:, 0] / 1e3, p[:, 1] / 1e3, "w-", lw=0.8)
        ax.scatter(targets[:, 0] / 1e3, targets[:, 1] / 1e3, s=6, c="r", marker="s")
    save(fig, path, dpi=100)
    plt.close(fig)
    return path.name


def animate(
    frames: list[NDArray[np.float32]],
    poses: list[NDArray[np.float64]],
    scenario: Scenario,
    targets: NDArray[np.float64],
    title: str,
    path: Path,
    fps: int = 10,
) -> None:
    """A GIF of the presence map and the drones, one frame per step.

    ``poses[0]`` holds the start positions ``(n_drones, 2)``, ``poses[k]`` those after step k.
    """
    from matplotlib.animation import FuncAnimation, PillowWriter

    plt = _plt()
    g = world(scenario).grid
    fig, ax = plt.subplots(figsize=(6, 5.4))
    im = plot_map(ax, g, frames[0].astype(np.float64), title)
    ax.scatter(targets[:, 0] / 1e3, targets[:, 1] / 1e3, s=5, c="r", marker="s")
    xy = np.asarray(poses, dtype=np.float64).reshape(len(poses), -1, 2) / 1e3
    trails = [ax.plot([], [], "-", lw=0.8)[0] for _ in range(xy.shape[1])]
    dots = [ax.plot([], [], "o", ms=4, color=t.get_color())[0] for t in trails]

    def draw(i: int):
        im.set_data(screen(frames[i], g.ny, g.nx))
        for d, (trail, dot) in enumerate(zip(trails, dots, strict=True)):
            trail.set_data(xy[: i + 2, d, 0], xy[: i + 2, d, 1])
            dot.set_data([xy[i + 1, d, 0]], [xy[i + 1, d, 1]])
        ax.set_title(f"{title}, k = {i + 1}", fontsize=9)
        return [im, *trails, *dots]

    anim = FuncAnimation(fig, draw, frames=len(frames), blit=False)
    with atomic_target(path) as tmp:
        anim.save(str(tmp), writer=PillowWriter(fps=fps))
    plt.close(fig)


def band_possibility_figure(
    poss: NDArray[np.float64],
    ts: NDArray[np.float64],
    scenario: Scenario,
    path: Path,
    family: str = "",
) -> None:
    """possibilistic-shared: the possibility of each band position t after every step
    (a heatmap over steps), with the true position when the scenario sets one."""
    plt = _plt()
    fig, ax = plt.subplots(figsize=(7, 3.8))
    im = ax.imshow(poss.T, origin="lower", aspect="auto", cmap="viridis", vmin=0, vmax=1,
                   extent=(0.5, poss.shape[0] + 0.5, ts[0] - 0.025, ts[-1] + 0.025),
                   interpolation="nearest")  # fmt: skip
    t_true = scenario.sensor.band_position
    if t_true is not None:
        ax.axhline(t_true, color="r", ls="--", lw=1, label=f"true t = {t_true:g}")
        ax.legend(loc="upper right", fontsize=7)
    ax.set_xlabel("step k")
    ax.set_ylabel(label(f"band position t ({family})"))
    ax.set_title("possibility of each band position", fontsize=9)
    fig.colorbar(im, ax=ax, shrink=0.8)
    save(fig, path, dpi=100)
    plt.close(fig)
