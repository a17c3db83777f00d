"""The figures of an experiment (1-5: scenario, Pd, OSPA, POS, efficiency) and of a sweep,
drawn from the arrays their reports read (no database here); the mission figures and the
shared style are in :mod:`possearch.report.plotting`."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from possearch.report.plotting import (
    _plt,
    ink,
    label,
    marks,
    outside_legend,
    plot_ospa,
    plot_pd,
    plot_scenario,
    save,
    styles,
)
from possearch.stats import mean_band


def experiment_paths(data: Any) -> dict[str, NDArray[np.float64]]:
    """Every drone's path in the first paired run, per method (start, then end poses)."""
    run0 = data.runs[0]
    rows = {r["method"]: r for r in data.run_rows if r["run"] == run0}
    paths = {}
    for m in data.methods:
        starts = rows[m]["starts"]
        for d, xy in data.store.positions(m, run0).items():
            name = m if starts.shape[0] == 1 else f"{m} drone {d}"
            paths[name] = np.vstack([starts[d, :2], xy])
    return paths


def experiment_figures(
    data: Any,
    paths: dict[str, NDArray[np.float64]],
    out: Path,
    over_time: tuple[NDArray, dict] | None = None,
) -> None:
    """``fig1_scenario.png``, ``fig2_pd.png``, ``fig3_ospa.png`` and the accounting's
    ``fig4_pos.png`` and ``fig5_efficiency.png`` of an experiment.

    ``data``: a :class:`possearch.report.tables.ExperimentData` (not imported here: the
    report imports the figures, never the other way round); ``paths`` from
    :func:`experiment_paths`; ``over_time``: ``(seconds, bands)`` to draw Fig. 3 against
    elapsed time. Reads no database.
    """
    plt = _plt()
    sc = data.scenario
    run0 = data.runs[0]
    rows = {r["method"]: r for r in data.run_rows if r["run"] == run0}
    fig, ax = plt.subplots(figsize=(7, 6.3))
    plot_scenario(ax, sc, rows[data.methods[0]]["targets"], paths, methods=list(data.methods))
    ax.set_title(label(f"{sc.name}: run {run0}, end poses of each step"))
    save(fig, out / "fig1_scenario.png", dpi=110)
    plt.close(fig)
    fig, ax = plt.subplots(figsize=(6, 4))
    plot_pd(ax, sc)
    save(fig, out / "fig2_pd.png", dpi=110)
    plt.close(fig)
    fig, ax = plt.subplots(figsize=(7, 4.5))
    if over_time is None:
        bands = {m: mean_band(data.metric[m]["ospa_m"]) for m in data.methods}
        plot_ospa(ax, data.k, bands, sc.ospa.cutoff_m, methods=list(data.methods))
    else:
        seconds, bands = over_time
        plot_ospa(ax, seconds / 3600.0, bands, sc.ospa.cutoff_m, "elapsed time (h)",
                  methods=list(data.methods))  # fmt: skip
    ax.set_title(label(f"{sc.name}: mean OSPA over {len(data.runs)} runs, 95 % bands"))
    save(fig, out / "fig3_ospa.png", dpi=110)
    plt.close(fig)
    accounting_figures(data, out)


def accounting_figures(data: Any, out: Path) -> None:
    """``fig4_pos.png``: mean POS against k per method (95 % band), the band's mean
    ``[POS_lo, POS_hi]`` hatched, the bound ``POS*`` thin and the fraction of true targets
    detected dotted beside it; ``fig5_efficiency.png``: the mean efficiency ``POS / POS*``
    with its 95 % band (SPEC §11.2)."""
    plt = _plt()
    sc = data.scenario
    k = data.k
    look = styles(list(data.methods))
    fig, axes = plt.subplots(1, 2, figsize=(12, 4.5), sharey=True)
    handles = []
    for i, m in enumerate(data.methods):
        v = data.metric[m]
        st = look[m]
        every = marks(len(k), i)
        mean, lo, hi = mean_band(v["pos"])
        (line,) = axes[0].plot(k, mean, lw=1.6, color=st.colour, ls=st.dash, label=m,
                               marker=st.marker, ms=4, markevery=every)  # fmt: skip
        handles.append(line)
        axes[0].fill_between(k, lo, hi, alpha=0.25, color=st.colour)
        axes[0].fill_between(k, v["pos_lo"].mean(axis=0), v["pos_hi"].mean(axis=0),
                             alpha=0.08, color=st.colour, hatch="///", lw=0)  # fmt: skip
        axes[0].plot(k, v["pos_bound"].mean(axis=0), lw=0.8, color=st.colour, ls=(0, (1, 2)))
        counts = {r["run"]: r["targets"].shape[0] for r in data.run_rows if r["method"] == m}
        n = np.array([max(1, counts[r]) for r in data.runs], dtype=np.float64)
        axes[1].plot(k, mean, lw=1.2, color=st.colour, ls=st.dash, marker=st.marker, ms=4,
                     markevery=every, label=m)  # fmt: skip
        axes[1].plot(k, (v["targets_detected"] / n[:, None]).mean(axis=0), lw=1.6,
                     color=st.colour, ls=":")  # fmt: skip
    axes[0].set_title(label(f"{sc.name}: POS (band: [POS_lo, POS_hi]; dotted: bound POS*)"),
                      fontsize=9)  # fmt: skip
    axes[1].set_title("mean POS (marked) and the fraction of true targets detected (dotted)",
                      fontsize=9)  # fmt: skip
    for ax in axes:
        ax.set_xlabel("step k")
        ax.set_xlim(k[0], k[-1])
        ax.set_ylim(0, 1)
    axes[1].legend(handles=handles, loc="upper left", bbox_to_anchor=(1.02, 1.0),
                   borderaxespad=0.0, fontsize=7)  # fmt: skip
    axes[0].set_ylabel("probability")
    save(fig, out / "fig4_pos.png", dpi=110)
    plt.close(fig)
    fig, ax = plt.subplots(figsize=(7, 4.5))
    for i, m in enumerate(data.methods):
        st = look[m]
        mean, lo, hi = mean_band(data.metric[m]["efficiency"])
        ax.plot(k, mean, lw=1.6, color=st.colour, ls=st.dash, label=m, marker=st.marker, ms=4,
                markevery=marks(len(k), i))  # fmt: skip
        ax.fill_between(k, lo, hi, alpha=0.2, color=st.colour)
    ax.set_xlabel("step k")
    ax.set_ylabel("efficiency POS / POS*")
    ax.set_xlim(k[0], k[-1])
    ax.set_ylim(0, 1)
    outside_legend(ax)
    ax.set_title(label(f"{sc.name}: how well each path uses its effort, 95 % bands"), fontsize=9)
    save(fig, out / "fig5_efficiency.png", dpi=110)
    plt.close(fig)


def _axis_ticks(axis: dict[str, Any]) -> tuple[NDArray[np.float64], list[str], bool]:
    """x positions and labels of a sweep axis: its values when numeric, else 0, 1, ..."""
    levels = axis["levels"]
    texts = ["/".join(v if isinstance(v, str) else f"{v:g}" if isinstance(v, float) else str(v)
                      for v in lv) for lv in levels]  # fmt: skip
    numeric = all(
        len(lv) == 1 and isinstance(lv[0], int | float) and not isinstance(lv[0], bool)
        for lv in levels
    )
    x = (
        np.array([float(lv[0]) for lv in levels])
        if numeric
        else np.arange(len(levels), dtype=float)
    )
    return x, texts, numeric


def sweep_figures(
    axes: list[dict[str, Any]],
    levels: list[tuple[int, ...]],
    methods: list[str],
    final: dict[str, NDArray[np.float64]],
    regret: dict[str, NDArray[np.float64]],
    winners: list[str],
    out: Path,
) -> list[str]:
    """Figures of a sweep: lines with bands against the first axis that varies, in small
    multiples over the others (``sweep_ospa.png``, ``sweep_regret.png``); with exactly two
    varying axes also heatmaps of the winner and of each method's regret.

    ``final[m]`` / ``regret[m]``: ``(points, 3)`` mean, lower, upper (metres) per point in
    ``levels`` order; ``winners[p]``: the best method at point p. Computes nothing.
    """
    plt = _plt()
    look = styles(list(methods))
    varying = [i for i, a in enumerate(axes) if len(a["levels"]) > 1]
    index = {lv: p for p, lv in enumerate(levels)}
    written = []
    x_axis = varying[0] if varying else None
    panel_axes = varying[1:]
    panels = (
        [()] if not panel_axes else list(np.ndindex(*(len(axes[i]["levels"]) for i in panel_axes)))
    )
    n_rows = len(axes[panel_axes[0]]["levels"]) if panel_axes else 1
    n_cols = max(1, len(panels) // n_rows)
    for name, values, ylabel in (
        ("sweep_ospa.png", final, "final mean OSPA (km)"),
        ("sweep_regret.png", regret, "regret: OSPA minus the best (km)"),
    ):
        fig, grid = plt.subplots(
            n_rows, n_cols, figsize=(4.2 * n_cols + 1, 3.2 * n_rows + 0.6), squeeze=False,
            sharex=True, sharey=True,
        )  # fmt: skip
        for j, panel in enumerate(panels):
            ax = grid[j % n_rows][j // n_rows]
            fixed = dict(zip(panel_axes, panel, strict=True))
            if x_axis is None:
                pts = [0]
                x, texts = np.zeros(1), [""]
            else:
                x, texts, numeric = _axis_ticks(axes[x_axis])
                pts = []
                for i in range(len(x)):
                    lv = tuple(i if a == x_axis else fixed.get(a, 0) for a in range(len(axes)))
                    pts.append(index[lv])
            for m in methods:
                v = values[m][pts] / 1e3
                st = look[m]
                ax.plot(x, v[:, 0], marker=st.marker, ls=st.dash, ms=4, lw=1.3, label=m,
                        color=st.colour)  # fmt: skip
                ax.fill_between(x, v[:, 1], v[:, 2], color=st.colour, alpha=0.18)
            if x_axis is not None:
                ax.set_xticks(x, texts, fontsize=7)
            title = "; ".join(
                f"{axes[a]['name']} = {_axis_ticks(axes[a])[1][i]}" for a, i in fixed.items()
            )
            ax.set_title(label(title), fontsize=8)
            ax.grid(alpha=0.3)
        for ax in grid[-1]:
            ax.set_xlabel(label(axes[x_axis]["name"]) if x_axis is not None else "")
        for row in grid:
            row[0].set_ylabel(ylabel, fontsize=8)
        outside_legend(grid[0][-1])
        save(fig, out / name, dpi=100)
        plt.close(fig)
        written.append(name)
    if len(varying) == 2:
        written += _sweep_maps(axes, varying, index, levels, methods, regret, winners, out)
    return written


def _sweep_maps(axes, varying, index, levels, methods, regret, winners, out) -> list[str]:
    from matplotlib.colors import ListedColormap

    plt = _plt()
    a, b = varying
    xa, ta, _ = _axis_ticks(axes[a])
    xb, tb, _ = _axis_ticks(axes[b])
    rest = tuple(0 for _ in axes)

    def point(i: int, j: int) -> int:
        lv = list(rest)
        lv[a], lv[b] = i, j
        return index[tuple(lv)]

    look = styles(list(methods))
    colours = [look[m].colour for m in methods]
    win = np.array([[methods.index(winners[point(i, j)]) for i in range(len(xa))]
                    for j in range(len(xb))])  # fmt: skip
    fig, ax = plt.subplots(figsize=(1.2 * len(xa) + 3, 0.8 * len(xb) + 2))
    ax.imshow(win, cmap=ListedColormap(colours), vmin=-0.5, vmax=len(methods) - 0.5,
              origin="lower", aspect="auto")  # fmt: skip
    for j in range(len(xb)):
        for i in range(len(xa)):
            ax.text(i, j, methods[win[j, i]], ha="center", va="center", fontsize=7,
                    color=ink(colours[win[j, i]]))  # fmt: skip
    ax.set_xticks(range(len(xa)), ta)
    ax.set_yticks(range(len(xb)), tb)
    ax.set_xlabel(label(axes[a]["name"]))
    ax.set_ylabel(label(axes[b]["name"]))
    ax.set_title("best method (lowest final mean OSPA)", fontsize=9)
    save(fig, out / "sweep_winner.png", dpi=100)
    plt.close(fig)
    fig, grid = plt.subplots(1, len(methods), figsize=(3.2 * len(methods) + 1, 3.2), squeeze=False)
    top = max(float(np.max(regret[m][:, 0])) for m in methods) / 1e3 or 1.0
    for ax, m in zip(grid[0], methods, strict=True):
        r = np.array([[regret[m][point(i, j), 0] / 1e3 for i in range(len(xa))]
                      for j in range(len(xb))])  # fmt: skip
        im = ax.imshow(r, cmap="magma_r", vmin=0, vmax=top, origin="lower", aspect="auto")
        ax.set_xticks(range(len(xa)), ta, fontsize=7)
        ax.set_yticks(range(len(xb)), tb, fontsize=7)
        ax.set_title(label(f"{m}: regret (km)"), fontsize=8)
    fig.colorbar(im, ax=list(grid[0]), shrink=0.8)
    save(fig, out / "sweep_regret_map.png", dpi=100)
    plt.close(fig)
    return ["sweep_winner.png", "sweep_regret_map.png"]
