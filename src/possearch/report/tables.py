"""Aggregating an experiment database into tables, figures and ``report.md``.

Everything here reads the database alone, so ``possearch report DIR`` re-creates the
outputs of ``possearch experiment`` byte for byte (figures aside, which depend on the
matplotlib version). Confidence bands are ``mean +- t(0.975, n-1) s / sqrt(n)`` (SPEC §7.1).
"""

from __future__ import annotations

import csv
import itertools
import os
import signal
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from possearch._process import born_as_children, fork_context
from possearch.config.scenario import Scenario, loads_toml
from possearch.errors import ExperimentError
from possearch.experiment.store import DB_NAME, IDENTITY_KEYS, Store
from possearch.files import atomic_target, atomic_write_text, own_directory
from possearch.methods import tau_for
from possearch.records import STEP_COLUMNS
from possearch.report import accounting, drift, plotting, plotting_studies
from possearch.report.maps import write_mean_maps
from possearch.stats import mean_band, on_time_grid
from possearch.world.build import world
from possearch.writers import StudyOutput, register_writer, writers

CHECKPOINTS = (50, 100, 150, 220)
#: the per-step columns the report reads
REPORTED = (
    "ospa_m",
    "true_positives",
    "false_positives",
    "targets_detected",
    "elapsed_s",
    "planner_evaluations",
    *accounting.COLUMNS,
)
#: points of the elapsed-time axis
TIME_POINTS = 241


@dataclass
class ExperimentData:
    """What the database holds, as arrays: ``metric[method][column]`` is ``(runs, steps)``."""

    scenario: Scenario
    meta: dict[str, str]
    methods: list[str]
    runs: list[int]  # runs complete for every method (the paired set)
    steps: int
    metric: dict[str, dict[str, NDArray[np.float64]]]
    run_rows: list[dict]
    store: Store
    point: int = 0

    @property
    def k(self) -> NDArray[np.int64]:
        return np.arange(1, self.steps + 1)


def open_store(out: Path, check: bool = True) -> tuple[Store, dict[str, str]]:
    """The store of an experiment or sweep directory, with its provenance checked (and,
    unless ``check`` is False, every run: :meth:`Store.open_readonly`)."""
    store = Store.open_readonly(out / DB_NAME, check)
    meta = store.meta()
    missing = [k for k in IDENTITY_KEYS if k not in meta]
    if missing:
        store.conn.close()
        raise ExperimentError(f"{out}: database lacks provenance ({', '.join(missing)})")
    return store, meta


def load(
    out: Path,
    store: Store | None = None,
    point: int = 0,
    points: list[tuple[str, str]] | None = None,
    done: set[tuple[int, str, int]] | None = None,
    check: bool = True,
) -> ExperimentData:
    """One point of a store as arrays (an experiment's only point by default); a sweep's
    report passes the store's ``points`` and ``done`` read once for all its points."""
    if store is None:
        store, meta = open_store(out, check)
        if meta["kind"] != "experiment":
            store.conn.close()
            raise ExperimentError(
                f"{out}: holds a {meta['kind']}, not an experiment (report it with "
                f"'possearch report {out}')"
            )
    meta = store.meta()
    label, toml = (points if points is not None else store.points())[point]
    scenario = loads_toml(toml, f"{out}/{DB_NAME}:points[{point}]")
    methods = meta["methods"].split(",")
    steps = int(meta["steps"])
    done_here = {(m, r) for p, m, r in (done if done is not None else store.done()) if p == point}
    stray = {m for m, _ in done_here} - set(methods)
    if stray:
        raise ExperimentError(
            f"{out}: database mixes runs of methods not in its config: {sorted(stray)}"
        )
    runs = sorted({r for _, r in done_here if all((m, r) in done_here for m in methods)})
    rows = store.runs(point)
    for r in rows:
        if r["n_steps"] != steps:
            raise ExperimentError(
                f"{out}: run {r['run']} of {r['method']} has {r['n_steps']} steps, "
                f"the experiment {steps}"
            )
    metric = {m: store.metrics(m, runs, steps, REPORTED, point) for m in methods}
    return ExperimentData(scenario, meta, methods, runs, steps, metric, rows, store, point)


def time_curves(
    data: ExperimentData, end_s: float | None = None
) -> tuple[NDArray[np.float64], dict[str, NDArray[np.float64]]]:
    """Each run's OSPA against the fleet's elapsed time, per method: ``(runs, points)``.

    The time axis runs from 0 to ``end_s`` (default: the shortest run's final elapsed
    time, so every run contributes at every point); before its first step a run's OSPA is
    the cut-off c (no estimate yet).
    """
    finals = [data.metric[m]["elapsed_s"][:, -1].min() for m in data.methods]
    end = float(min(finals)) if end_s is None else float(end_s)
    grid = np.linspace(0.0, end, TIME_POINTS)
    c = data.scenario.ospa.cutoff_m
    curves = {
        m: on_time_grid(data.metric[m]["elapsed_s"], data.metric[m]["ospa_m"], grid, c)
        for m in data.methods
    }
    return grid, curves


def time_bands(
    data: ExperimentData, end_s: float | None = None
) -> tuple[NDArray[np.float64], dict[str, tuple[NDArray, NDArray, NDArray]]]:
    """Mean OSPA with 95 % bands against the fleet's elapsed time (:func:`time_curves`)."""
    grid, curves = time_curves(data, end_s)
    return grid, {m: mean_band(v) for m, v in curves.items()}


def _fmt(v: float) -> str:
    return f"{v:.6f}"


def write_mean_ospa(data: ExperimentData, path: Path) -> None:
    header = ["k"] + [f"{m}{s}" for m in data.methods for s in ("", "_lo", "_hi")]
    bands = [mean_band(data.metric[m]["ospa_m"]) for m in data.methods]
    lines = [",".join(header)]
    for j, k in enumerate(data.k if data.runs else []):
        row = [str(k)] + [_fmt(b[i][j]) for b in bands for i in range(3)]
        lines.append(",".join(row))
    atomic_write_text(path, "\n".join(lines) + "\n")


def method_pairs(methods: list[str]) -> list[tuple[str, str]]:
    return list(itertools.combinations(methods, 2))


def write_diff_ospa(data: ExperimentData, path: Path) -> None:
    pairs = method_pairs(data.methods)
    header = ["k"] + [f"{a}-{b}{s}" for a, b in pairs for s in ("", "_lo", "_hi")]
    bands = [mean_band(data.metric[a]["ospa_m"] - data.metric[b]["ospa_m"]) for a, b in pairs]
    lines = [",".join(header)]
    for j, k in enumerate(data.k if data.runs else []):
        lines.append(",".join([str(k)] + [_fmt(b[i][j]) for b in bands for i in range(3)]))
    atomic_write_text(path, "\n".join(lines) + "\n")


def write_steps(data: ExperimentData, path: Path) -> None:
    write_steps_of(data.store, data.scenario, path)


def write_steps_of(store: Store, scenario: Scenario, path: Path) -> None:
    """``steps.csv``: every step row of the store's point 0, by method, run, k, drone."""
    # the csv module writes a float as str(), its shortest round-trip repr: the values read
    # back exactly (and it does so in C, 3x faster than joining in Python)
    header = ["method", "run", *STEP_COLUMNS]
    geo = world(scenario).geo
    with atomic_target(path) as tmp, open(tmp, "w", encoding="utf-8", newline="") as fh:
        w = csv.writer(fh, lineterminator="\n")
        if geo is None:
            w.writerow(header)
            w.writerows(store.step_text())
            return
        # a geographic area: longitude and latitude beside the metres (SPEC §10.9)
        at = header.index("y_m") + 1
        w.writerow([*header[:at], "lon", "lat", *header[at:]])
        rows = list(store.steps())
        if rows:
            xy = np.array([(r[at - 2], r[at - 1]) for r in rows], dtype=np.float64)
            lon, lat = geo.to_lonlat(xy[:, 0], xy[:, 1])
            w.writerows((*r[:at], float(a), float(b), *r[at:])
                        for r, a, b in zip(rows, lon, lat, strict=True))  # fmt: skip


def checkpoints(steps: int) -> list[int]:
    ks = [k for k in CHECKPOINTS if k <= steps]
    if steps not in ks:
        ks.append(steps)
    return ks


#: the mean OSPA "leaves c" when it falls below LEAVE * c: a single false estimate among
#: n targets lowers OSPA by at most c/n (1.25 % for the paper's 80 targets), which is noise
LEAVE = 0.99


def first_below(mean: NDArray[np.float64], cutoff: float) -> int | None:
    """First k at which the mean OSPA falls below ``LEAVE * c`` (leaves c), or None."""
    below = np.nonzero(mean < cutoff * LEAVE)[0]
    return int(below[0]) + 1 if below.size else None


def write_report(data: ExperimentData, path: Path) -> None:
    sc = data.scenario
    c = sc.ospa.cutoff_m
    n = len(data.runs)
    lines: list[str] = []
    add = lines.append
    add(f"# possearch experiment report: {sc.name}\n")
    add(
        f"{n} paired runs x {data.steps} steps, methods {', '.join(data.methods)}; "
        f"seed {data.meta['seed']}; possearch {data.meta['version']} "
        f"(commit {data.meta['git_commit'][:12]}). Estimates: presence above tau "
        f"(tau = {sc.search.tau:g}; per method: "
        + ", ".join(f"{m} {tau_for(sc, m):g}" for m in data.methods)
        + f"); zeta = {sc.search.zeta:g}; detection model '{sc.sensor.detection_model}'; "
        f"ties within {sc.search.tie_tolerance:g} relative go to the first action "
        "(SPEC §5). Bands are 95 % t-intervals over runs; differences are paired.\n"
    )
    if n == 0:
        add("No run is complete for every method yet.\n")
        atomic_write_text(path, "\n".join(lines))
        return
    add("## Results at checkpoints\n")
    add("| k | method | mean OSPA (km) | 95 % CI (km) | true pos. | false pos. | detected |")
    add("|---|---|---|---|---|---|---|")
    ks = checkpoints(data.steps)
    for k in ks:
        for m in data.methods:
            mean, lo, hi = mean_band(data.metric[m]["ospa_m"][:, k - 1 : k])
            tp = data.metric[m]["true_positives"][:, k - 1].mean()
            fp = data.metric[m]["false_positives"][:, k - 1].mean()
            det = data.metric[m]["targets_detected"][:, k - 1].mean()
            add(
                f"| {k} | {m} | {mean[0] / 1e3:.2f} | [{lo[0] / 1e3:.2f}, {hi[0] / 1e3:.2f}] "
                f"| {tp:.1f} | {fp:.1f} | {det:.1f} |"
            )
    add("")
    add(
        f"First k at which the mean OSPA leaves the cut-off c = {c / 1e3:g} km "
        f"(falls below {LEAVE:g} c):\n"
    )
    leave = {}
    for m in data.methods:
        mean = data.metric[m]["ospa_m"].mean(axis=0)
        leave[m] = first_below(mean, c)
        add(f"- {m}: {leave[m] if leave[m] is not None else 'never'}")
    add("")
    add("## Paired differences of OSPA (first minus second, km)\n")
    add("| k | pair | mean diff | 95 % CI | significant |")
    add("|---|---|---|---|---|")
    for k in ks:
        for a, b in method_pairs(data.methods):
            d = data.metric[a]["ospa_m"][:, k - 1 : k] - data.metric[b]["ospa_m"][:, k - 1 : k]
            mean, lo, hi = mean_band(d)
            sig = "yes" if (lo[0] > 0 or hi[0] < 0) else "no"
            add(
                f"| {k} | {a} - {b} | {mean[0] / 1e3:+.2f} | "
                f"[{lo[0] / 1e3:+.2f}, {hi[0] / 1e3:+.2f}] | {sig} |"
            )
    add("")
    lines.extend(accounting.section(data, ks))
    if sc.drift is not None:
        lines.extend(drift.section(data, ks))
    lines.extend(endurance_section(data))
    lines.extend(decision_cost(data))
    lines.extend(paper_claims(data))
    lines.extend(scenario_table(sc))
    atomic_write_text(path, "\n".join(lines) + "\n")


def endurance_section(data: ExperimentData) -> list[str]:
    """With ``drone.endurance_s`` (SPEC §11.3): drone 0's flight time, distance and when it
    was home, per method. A drone home holds (steps of zero duration) to the last step, so
    "home" is a run whose last step has zero duration; its time home is its final flight
    time."""
    d = data.scenario.drone
    if d.endurance_s is None:
        return []
    budget = float(d.endurance_s) - float(d.reserve_s)
    out = ["## Endurance and the return home\n"]
    out.append(
        f"Endurance {d.endurance_s:g} s, reserve {d.reserve_s:g} s (drone 0 of each run): "
        "its flight time at the end (the time home for a run that is home), the distance "
        f"flown at {d.speed_mps:g} m/s, the share of runs home by the last step, and those "
        f"over the endurance less the reserve ({budget:g} s).\n"
    )
    out.append("| method | flight time (h) [95 %] | distance (km) | home | over |")
    out.append("|---|---|---|---|---|")
    for m in data.methods:
        cols = data.store.metrics(m, data.runs, data.steps, ("time_s", "duration_s"), data.point)
        t = cols["time_s"][:, -1]
        home = cols["duration_s"][:, -1] == 0.0
        mean, lo, hi = mean_band(t[:, None])
        out.append(
            f"| {m} | {mean[0] / 3600:.2f} [{lo[0] / 3600:.2f}, {hi[0] / 3600:.2f}] | "
            f"{t.mean() * d.speed_mps / 1e3:.1f} | {home.mean():.0%} | "
            f"{np.count_nonzero(t > budget + 1e-9)} of {t.size} |"
        )
    out.append("")
    return out


def decision_cost(data: ExperimentData) -> list[str]:
    """What each method's planner scored per decision (``planner_evaluations``: actions
    for greedy, scans of sequences for lookahead, tree scans for mcts), over all steps."""
    out = ["## Cost of the decisions\n"]
    out.append(
        "Candidates scored per decision (greedy: actions; lookahead-N: scans of the "
        "sequences; mcts: scans of the tree's iterations; lawnmower: actions scored by "
        "distance to its next waypoint), over every step of every run; a count, so it does "
        "not depend on the machine.\n"
    )
    out.append("| method | mean | max | total |")
    out.append("|---|---|---|---|")
    for m in data.methods:
        e = data.metric[m]["planner_evaluations"]
        out.append(f"| {m} | {e.mean():.1f} | {e.max():.0f} | {e.sum():.0f} |")
    out.append("")
    return out


def _diff_at(data: ExperimentData, a: str, b: str, k: int) -> tuple[float, float, float]:
    d = data.metric[a]["ospa_m"][:, k - 1 : k] - data.metric[b]["ospa_m"][:, k - 1 : k]
    mean, lo, hi = mean_band(d)
    return float(mean[0]), float(lo[0]), float(hi[0])


def paper_claims(data: ExperimentData) -> list[str]:
    """The paper's qualitative claims (SPEC §7), each checked against these numbers."""
    out = ["## The paper's claims, checked against these runs\n"]
    c = data.scenario.ospa.cutoff_m
    k = data.steps
    ms = set(data.methods)
    first = {m: float(data.metric[m]["ospa_m"][:, 0].mean()) for m in data.methods}
    at_c = all(v >= LEAVE * c for v in first.values())
    out.append(
        f"1. *All curves start at c = {c / 1e3:g} km* (within {100 * (1 - LEAVE):g} %: one "
        "false estimate lowers OSPA by up to c/n): "
        + ("holds" if at_c else "does not hold")
        + " (mean OSPA at k = 1: "
        + ", ".join(f"{m} {v / 1e3:.2f} km" for m, v in first.items())
        + ")."
    )
    need = {"bayes-true", "possibilistic", "bayes-mid"}
    if not need <= ms:
        out.append(
            "\nThe remaining claims compare possibilistic, bayes-true and bayes-mid; "
            "this experiment does not run all three.\n"
        )
        return out
    final = {m: float(data.metric[m]["ospa_m"][:, k - 1].mean()) for m in data.methods}
    best = min(final, key=lambda m: final[m])
    d_tp = _diff_at(data, "bayes-true", "possibilistic", k)
    out.append(
        f"2. *Bayes-matched is best* (at k = {k}): "
        + ("holds" if best == "bayes-true" else f"does not hold: {best} is lowest")
        + " (mean OSPA "
        + ", ".join(f"{m} {v / 1e3:.2f} km" for m, v in final.items())
        + f"); bayes-true minus possibilistic = {d_tp[0] / 1e3:+.2f} km, "
        f"95 % CI [{d_tp[1] / 1e3:+.2f}, {d_tp[2] / 1e3:+.2f}]"
        + (", significant." if d_tp[1] > 0 or d_tp[2] < 0 else ", not significant.")
    )
    gap = final["possibilistic"] - final["bayes-true"]
    mid_gap = final["bayes-mid"] - final["bayes-true"]
    close = abs(gap) < abs(mid_gap)
    out.append(
        "3. *Possibilistic is close to Bayes-matched* (closer than bayes-mid is): "
        + ("holds" if close else "does not hold")
        + f": possibilistic minus bayes-true {gap / 1e3:+.2f} km, bayes-mid minus bayes-true "
        f"{mid_gap / 1e3:+.2f} km."
    )
    d_pm = _diff_at(data, "bayes-mid", "possibilistic", k)
    d_mt = _diff_at(data, "bayes-mid", "bayes-true", k)
    worse = d_pm[1] > 0 and d_mt[1] > 0
    out.append(
        "4. *Bayes-mismatched is clearly worse* than both: "
        + ("holds" if worse else "does not hold")
        + f" (bayes-mid minus possibilistic {d_pm[0] / 1e3:+.2f} km, CI "
        f"[{d_pm[1] / 1e3:+.2f}, {d_pm[2] / 1e3:+.2f}]; bayes-mid minus bayes-true "
        f"{d_mt[0] / 1e3:+.2f} km, CI [{d_mt[1] / 1e3:+.2f}, {d_mt[2] / 1e3:+.2f}])."
    )
    tp = {m: float(data.metric[m]["true_positives"][:, k - 1].mean()) for m in data.methods}
    fp = {m: float(data.metric[m]["false_positives"][:, k - 1].mean()) for m in data.methods}
    out.append(
        f"\nWhy (mean counts at k = {k}): "
        + "; ".join(f"{m} {tp[m]:.1f} true / {fp[m]:.1f} false positives" for m in data.methods)
        + ". OSPA charges every false estimate up to c, so a method that finds many targets "
        "can still score worse if it also keeps many false-alarm cells.\n"
    )
    return out


ASSUMED = {
    "targets.corner_m",
    "sensor.max_range_m",
    "sensor.altitude_m",
    "sensor.detection_model",
    "sensor.pd_true",
    "sensor.pd_a",
    "sensor.pd_b",
    "drone.speed_mps",
    "drone.start_x_m",
    "drone.start_y_m",
    "drone.start_heading_deg",
    "drone.formation",
    "drone.scan_interval_s",
    "search.tau",
    "search.bayes_reward",
    "search.tie_tolerance",
}


def scenario_table(sc: Scenario) -> list[str]:
    out = [
        "## Scenario\n",
        "Values marked *assumption* are not published in the paper; they are the documented "
        "defaults of SPEC §7.\n",
        "| key | value | source |",
        "|---|---|---|",
    ]

    def walk(d: dict, prefix: str) -> None:
        for key, v in d.items():
            full = f"{prefix}{key}"
            if isinstance(v, dict) and full not in ASSUMED and v:
                walk(v, full + ".")
                continue
            if isinstance(v, dict):
                v = ", ".join(f"{a} = {b}" for a, b in v.items())
            src = "*assumption*" if full in ASSUMED else "config"
            if full == "sensor.pd_true" and sc.sensor.band_position is not None:
                src = "*not used*: `sensor.band_position` sets the true curve"
            out.append(f"| `{full}` | {v} | {src} |")

    walk(sc.to_dict(), "")
    out.append("")
    out.extend(accounting.width_table(sc))
    return out


def write_outputs(
    out: Path,
    figures: bool = True,
    time_axis: bool = False,
    checked: bool = False,
    painter: Any = None,
) -> list[str]:
    """Write every table, figure and the report of the experiment in ``out``.

    ``time_axis``: Fig. 3 puts mean OSPA against the fleet's elapsed time, not the step.
    ``checked``: the caller has just written (or checked) every run of the store, so the
    integrity scan is not repeated. ``painter``: a :class:`possearch.report.plotting.Painter`
    whose process has loaded matplotlib already (``possearch experiment`` makes it before
    the runs), else the figures are drawn by a process forked now. Returns the names of the
    files written, and a note when figures were skipped.
    """
    with own_directory(out):
        return _write_outputs(out, figures, time_axis, checked, painter)


def _write_outputs(out: Path, figures: bool, time_axis: bool, checked: bool,
                   painter: Any) -> list[str]:  # fmt: skip
    # steps.csv is most of the report's time (an experiment's 66 000 rows formatted): once
    # the database is known whole, a forked process writes it from its own connection while
    # this one reads the rest and writes the other tables (and another draws the figures)
    stepping = _fork_beside(_steps_child, (out,), "writing steps.csv") if checked else None
    helpers = [p for p in (stepping,) if p is not None]
    try:
        data = load(out, check=not checked)
    except BaseException:
        _stop(helpers)
        raise
    try:
        figure_names = ["fig1_scenario.png", "fig2_pd.png", "fig3_ospa.png", "fig4_pos.png",
                        "fig5_efficiency.png"]  # fmt: skip
        skipped = figures and data.runs and not plotting.available()
        drawing = painted = None
        if figures and data.runs and not skipped and painter is not None:
            painted = _paint(painter, data, out, time_axis)
        elif figures and data.runs and not skipped:
            drawing = _draw_beside(data, out, time_axis)
            if drawing is not None:
                helpers.append(drawing)
        if stepping is None and fork_context() is not None:
            # now that the database is checked
            stepping = _fork_beside(_steps_child, (out,), "writing steps.csv")
            if stepping is not None:
                helpers.append(stepping)
        # every registered writer, by stage; those run beside (steps.csv in a child, the
        # figures by the painter or a child) are only named here
        ctx = StudyOutput(out, data, figures)
        written = []
        for w in writers("experiment"):
            if w.name == "figures":
                continue
            if w.name == "steps" and stepping is not None:
                written.append("steps.csv")
                continue
            written += w.write(ctx)
        if stepping is not None:
            helpers.remove(stepping)
            stepping.wait()
        if painted is not None:
            try:
                painted.get()
            except Exception as exc:  # noqa: BLE001 - in one line, as the forked child's
                raise ExperimentError(f"drawing the figures failed ({exc})") from None
            written += figure_names
        elif drawing is not None:
            helpers.remove(drawing)
            drawing.wait()
            written += figure_names
        elif figures and data.runs and not skipped:
            written += figure_names  # drawn here, in turn (no fork)
        if skipped:
            written.append("(figures skipped: pip install 'possearch[plot]')")
        return written
    finally:
        _stop(helpers)  # those not waited for (something failed): stopped, quietly
        data.store.close()


def _draw_beside(data: ExperimentData, out: Path, time_axis: bool) -> Any:
    """Draw the figures in a forked process while this one writes the tables.

    The figures need only arrays the parent has already read (no database connection is
    used across the fork), so on two cores the report costs about what its slower half
    costs. Without ``fork`` (not Linux) they are drawn here, in turn.
    """
    paths = plotting_studies.experiment_paths(data)
    over_time = time_bands(data) if time_axis else None
    if fork_context() is None:
        plotting_studies.experiment_figures(data, paths, out, over_time)
        return None
    return _fork_beside(plotting_studies.experiment_figures, (data, paths, out, over_time),
                        "drawing the figures")  # fmt: skip


def _paint(painter: Any, data: ExperimentData, out: Path, time_axis: bool) -> Any:
    """The figures sent to a painter's process (the arrays, without the database)."""
    paths = plotting_studies.experiment_paths(data)
    over_time = time_bands(data) if time_axis else None
    bare = replace(data, store=None)  # type: ignore[arg-type]  # the figures read no database
    return painter.submit(plotting_studies.experiment_figures, bare, paths, out,
                          over_time)  # fmt: skip


class _Beside:
    """A forked process running ``target(*args)`` beside this one. It prints nothing: its
    error comes back through a pipe as one line, raised here by :meth:`wait` (so a report
    fails in one line, whichever process failed); :meth:`stop` ends it quietly, its
    temporary files removed."""

    def __init__(self, target: Any, args: tuple, what: str) -> None:
        self.what = what
        self.read, write = os.pipe()
        self.proc = fork_context().Process(  # type: ignore[union-attr]
            target=_beside_main, args=(target, args, write), daemon=True
        )
        # the child must be born with the children's dispositions: the parent may terminate
        # it at once (the tables failed), before any code of the child could set its own
        try:
            with born_as_children():
                self.proc.start()
        finally:
            os.close(write)

    def wait(self) -> None:
        self.proc.join()
        try:
            message = os.read(self.read, 4096).decode("utf-8", "replace").strip()
        finally:
            os.close(self.read)
        if self.proc.exitcode != 0:
            raise ExperimentError(message or f"{self.what} failed (exit {self.proc.exitcode})")

    def stop(self) -> None:
        self.proc.terminate()
        self.proc.join()
        os.close(self.read)


def _fork_beside(target: Any, args: tuple, what: str) -> _Beside | None:
    """:class:`_Beside`, or None where there is no fork."""
    if fork_context() is None:
        return None
    return _Beside(target, args, what)


def _stop(helpers: list[_Beside]) -> None:
    for h in helpers:
        h.stop()


def _beside_main(target: Any, args: tuple, write: int) -> None:
    signal.signal(signal.SIGTERM, _leave)  # stopped: unwind, removing temporary files
    try:
        target(*args)
    except _Stopped:
        os._exit(1)
    except BaseException as exc:  # noqa: BLE001 - raised by the parent, in one line
        text = str(exc) if isinstance(exc, ExperimentError) else f"{type(exc).__name__}: {exc}"
        os.write(write, " ".join(text.split()).encode("utf-8")[:4000])
        os._exit(1)
    os._exit(0)


class _Stopped(BaseException):
    pass


def _leave(signum: int, frame: Any) -> None:
    raise _Stopped


def _steps_child(out: Path) -> None:
    # its own connection (the parent's is never used across the fork); the database was
    # checked by the parent, or written by this very command
    store = Store.open_readonly(out / DB_NAME, check=False)
    try:
        _, toml = store.points()[0]
        write_steps_of(store, loads_toml(toml, f"{out}/{DB_NAME}:points[0]"), out / "steps.csv")
    finally:
        store.conn.close()


# -- the experiment's files as writers (possearch.writers; stage 0 the tables and the report,
# 2 the figures, which write_outputs runs beside the others where it can) --------------------
def _table(name: str, write: Any) -> Any:
    def run(ctx: StudyOutput) -> list[str]:
        write(ctx.data, ctx.out / name)
        return [name]

    return run


def _figures_here(ctx: StudyOutput) -> list[str]:
    """The five figures drawn in this process (write_outputs draws them beside)."""
    if not (ctx.figures and ctx.data.runs):
        return []
    if not plotting.available():
        return ["(figures skipped: pip install 'possearch[plot]')"]
    data = ctx.data
    plotting_studies.experiment_figures(data, plotting_studies.experiment_paths(data), ctx.out)
    return ["fig1_scenario.png", "fig2_pd.png", "fig3_ospa.png", "fig4_pos.png",
            "fig5_efficiency.png"]  # fmt: skip


for _name, _file, _write, _what in (
    ("mean_ospa", "mean_ospa.csv", write_mean_ospa, "mean OSPA per method and step, 95 % bands"),
    ("diff_ospa", "diff_ospa.csv", write_diff_ospa, "paired OSPA differences from the first"),
    ("mean_pos", "mean_pos.csv", accounting.write_mean_pos, "POS, the bound and efficiency"),
    ("diff_pos", "diff_pos.csv", accounting.write_diff_pos, "paired POS differences"),
    ("steps", "steps.csv", write_steps, "every step of every run"),
    ("report", "report.md", write_report, "the report"),
):
    register_writer("experiment", _name, _table(_file, _write), _what, stage=0,
                    beside=_name == "steps")  # fmt: skip
register_writer("experiment", "maps", lambda ctx: write_mean_maps(ctx.data, ctx.out),
                "each method's mean final maps as GeoTIFF (geographic areas)", stage=0)  # fmt: skip
register_writer("experiment", "figures", _figures_here, "figures 1-5", stage=2, beside=True)
