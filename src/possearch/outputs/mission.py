"""A mission's files, written by library functions (what ``possearch run`` writes).

::

    from possearch.outputs import fly_and_write
    result, written = fly_and_write(scenario, "possibilistic", seed=0, out=Path("run"))

or, around a mission flown by other means, :class:`MissionRecorder` as its ``on_step`` and
:func:`write_mission` afterwards. Every file comes from one writer registered in
:mod:`possearch.outputs.registry` (kind ``"mission"``); a new format is one more writer.

The files (SPEC §8, §10.9, §11.3): ``steps.csv`` (one row per drone per step; lon/lat columns
on an area placed on the Earth: a polygon, or a rectangle with ``area.origin_lon`` /
``origin_lat``; the accounting columns of SPEC §11.2), ``targets.csv`` (with each target's
first detection: step ``detected_k``, 0 for never, and clock time ``detected_s``),
``estimates.csv`` (the final estimates: cell, centre, lon/lat where geographic, presence
and each map layer), ``summary.json`` (provenance, the echo of the thresholds, the final
values, per-drone and fleet totals, the sweep widths, the path's length and coverage, the
detection steps' quartiles, the config; NaN values as null), ``history.npz`` (what
``possearch view`` draws), ``maps.tif`` and ``mission.geojson`` and the flight plans of the
flown path (``mission.plan``, ``.waypoints``, ``.kml``, ``.gpx``; :mod:`possearch.outputs.
flightplan`) on an area placed on the Earth,
``band_possibility.csv`` (``possibilistic-shared``), and with matplotlib the figures
(``scenario.png``, ``pd.png``, ``maps.png``, ``band_possibility.png``, ``mission.gif``).
"""

from __future__ import annotations

import csv
import json
import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from possearch.accounting import mission_coverage, sweep_widths
from possearch.belief.base import GridBelief
from possearch.config.schema import Scenario
from possearch.files import atomic_target, atomic_write_text
from possearch.methods import parse_method, tau_for
from possearch.mission.batch import fly
from possearch.provenance import git_commit
from possearch.records import STEP_COLUMNS, MissionResult, estimate_cells, presence_layers
from possearch.report.viewer import MissionHistory
from possearch.version import __version__
from possearch.world.build import world
from possearch.world.endurance import BLOCKED, PHASES, RETURN
from possearch.writers import register_writer, writers


class MissionRecorder:
    """What a mission's outputs need from its steps, collected as its ``on_step``: the
    viewer's history, the band possibility of ``possibilistic-shared`` and, with
    ``animate``, the presence frames and poses of the animation. ``hook`` (if given) is
    called first at every step (the command line checks for signals there)."""

    def __init__(
        self,
        scenario: Scenario,
        steps: int,
        animate: bool = False,
        hook: Callable[[], None] | None = None,
    ) -> None:
        self.history = MissionHistory(world(scenario).grid.n_cells, steps)
        self.band: list[NDArray[np.float64]] = []
        #: a drift's ensemble regions (SPEC §12.6): (hour, 50 % cells, 90 % cells) at the
        #: first step at or after each whole hour of the mission, and at its start
        self.regions: list[tuple[float, NDArray[np.int64], NDArray[np.int64]]] = []
        self.frames: list[NDArray[np.float32]] = []
        self.poses: list[NDArray[np.float64]] = []
        self.animate = animate
        self.hook = hook

    def __call__(self, k: int, belief: GridBelief, poses: NDArray[np.float64]) -> None:
        if self.hook is not None:
            self.hook()
        self.history.add(belief, k)
        t = float(getattr(belief, "time", 0.0))
        if belief.region(t, 0.5) is not None:
            hour = math.floor(t / 3600.0)
            if not self.regions or hour > self.regions[-1][0]:
                r50, r90 = belief.region(t, 0.5), belief.region(t, 0.9)
                self.regions.append((float(hour), r50, r90))  # type: ignore[arg-type]
        band = getattr(belief, "band_possibility", None)  # possibilistic-shared only
        if band is not None:
            self.band.append(band())
        if self.animate:
            self.frames.append(belief.presence_map().astype(np.float32))
            self.poses.append(poses[:, :2].copy())


@dataclass
class MissionOutput:
    """What the mission writers read: the result, its scenario and seed, the recorder."""

    out: Path
    result: MissionResult
    scenario: Scenario
    seed: int
    recorder: MissionRecorder
    figures: bool = True
    run: int = 0
    #: draws the figures in other processes (:class:`possearch.report.plotting.Painter`)
    painter: Any = None
    #: lines for the user (figures skipped, ...), filled by the writers
    notes: list[str] = field(default_factory=list)

    @property
    def method(self) -> str:
        return self.result.method


def write_csv(path: Path, header: Sequence[str], rows: Any) -> None:
    """A CSV file written atomically, floats as ``repr`` (they read back bit for bit)."""
    with atomic_target(path) as tmp, open(tmp, "w", encoding="utf-8", newline="") as fh:
        w = csv.writer(fh, lineterminator="\n")
        w.writerow(header)
        for row in rows:
            w.writerow([repr(v) if isinstance(v, float) else v for v in row])


def write_mission(
    out: Path,
    result: MissionResult,
    scenario: Scenario,
    seed: int,
    recorder: MissionRecorder,
    figures: bool = True,
    only: Sequence[str] | None = None,
    run: int = 0,
    painter: Any = None,
) -> tuple[list[str], list[str]]:
    """Every registered mission writer (or those named in ``only``) into ``out``; returns
    the files written and the notes for the user. ``out`` is created if missing."""
    out.mkdir(parents=True, exist_ok=True)
    ctx = MissionOutput(out, result, scenario, seed, recorder, figures, run, painter)
    if painter is not None and figures and (only is None or "figures" in only):
        _start_figures(ctx)  # drawn beside while this process writes the tables
    written: list[str] = []
    for w in writers("mission"):
        if only is None or w.name in only:
            written += w.write(ctx)
    return written, ctx.notes


def fly_and_write(
    scenario: Scenario,
    method: str,
    seed: int,
    out: Path,
    steps: int | None = None,
    stop: bool = False,
    figures: bool = True,
    animate: bool = False,
    hook: Callable[[], None] | None = None,
) -> tuple[MissionResult, list[str], list[str]]:
    """Fly run 0 of ``method`` with ``seed`` and write its files into ``out`` (the library
    form of ``possearch run``). ``stop``: keep the stopping rule of SPEC §4.4 on."""
    name = parse_method(method).name
    n = steps if steps is not None else scenario.search.max_steps
    recorder = MissionRecorder(scenario, n, animate, hook)
    res = fly(scenario, name, seed, 0, steps, stop_epsilon=None if stop else 0.0,
              on_step=recorder)  # fmt: skip
    written, notes = write_mission(out, res, scenario, seed, recorder, figures)
    return res, written, notes


# -- the built-in writers -----------------------------------------------------------------------
def _steps(ctx: MissionOutput) -> list[str]:
    res = ctx.result
    header = list(STEP_COLUMNS)
    cols = [res.columns[c].tolist() for c in STEP_COLUMNS]
    geo = world(ctx.scenario).placement
    if geo is not None:  # longitude and latitude beside the metres (SPEC §10.9)
        lon, lat = geo.to_lonlat(res.columns["x_m"], res.columns["y_m"])
        at = header.index("y_m") + 1
        header[at:at] = ["lon", "lat"]
        cols[at:at] = [lon.tolist(), lat.tolist()]
    blocked = res.phase.size and bool(np.any(res.phase == BLOCKED))
    if ctx.scenario.drone.endurance_s is not None or blocked:  # each row's phase (SPEC §11.3)
        at = header.index("duration_s") + 1
        header.insert(at, "phase")
        cols.insert(at, [PHASES[p] for p in res.phase.tolist()])
    if ctx.scenario.drift is not None:  # SPEC §12.6's names for a drift's counts
        header += ["objects_detected", "objects_located"]
        cols += [res.columns["targets_detected"].tolist(), res.columns["true_positives"].tolist()]
    write_csv(ctx.out / "steps.csv", header, zip(*cols, strict=True))
    return ["steps.csv"]


def _truth(ctx: MissionOutput) -> list[str]:
    """``truth.csv`` of a drift mission: each object's position at the start (k = 0) and at
    every step's time (SPEC §12.6)."""
    res = ctx.result
    track = res.truth_track
    if not track.size:
        return []
    steps, n_obj, _ = track.shape
    k = np.repeat(np.arange(steps), n_obj)
    obj = np.tile(np.arange(n_obj), steps)
    t = np.repeat(res.truth_times, n_obj)
    xy = track.reshape(-1, 2)
    header = ["k", "object", "time_s", "x_m", "y_m"]
    cols: list[list[Any]] = [k.tolist(), obj.tolist(), t.tolist(), xy[:, 0].tolist(),
                             xy[:, 1].tolist()]  # fmt: skip
    geo = world(ctx.scenario).placement
    if geo is not None:
        lon, lat = geo.to_lonlat(xy[:, 0], xy[:, 1])
        header += ["lon", "lat"]
        cols += [np.asarray(lon).tolist(), np.asarray(lat).tolist()]
    write_csv(ctx.out / "truth.csv", header, zip(*cols, strict=True))
    return ["truth.csv"]


def _targets(ctx: MissionOutput) -> list[str]:
    res = ctx.result
    rows = zip(res.targets[:, 0].tolist(), res.targets[:, 1].tolist(), res.detected_k.tolist(),
               res.detected_s.tolist(), strict=True)  # fmt: skip
    write_csv(ctx.out / "targets.csv", ("x_m", "y_m", "detected_k", "detected_s"), rows)
    return ["targets.csv"]


def _estimates(ctx: MissionOutput) -> list[str]:
    """``estimates.csv``: the final estimates (SPEC §6), one row per cell: its index, centre
    (metres, and lon/lat on a geographic area), presence and every map layer's value."""
    res = ctx.result
    cells = estimate_cells(res)
    xy = res.grid.centres[cells]
    header = ["cell", "x_m", "y_m"]
    cols: list[list[Any]] = [cells.tolist(), xy[:, 0].tolist(), xy[:, 1].tolist()]
    geo = world(ctx.scenario).placement
    if geo is not None:
        lon, lat = geo.to_lonlat(xy[:, 0], xy[:, 1])
        header += ["lon", "lat"]
        cols += [lon.tolist(), lat.tolist()]
    header.append("presence")
    cols.append(res.belief.presence_map()[cells].tolist())
    for name, layer in res.belief.maps().items():
        header.append(name)
        cols.append(np.asarray(layer, dtype=np.float64)[cells].tolist())
    write_csv(ctx.out / "estimates.csv", header, zip(*cols, strict=True))
    return ["estimates.csv"]


def search_theory(res: MissionResult, scenario: Scenario) -> dict[str, Any]:
    """The accounting of SPEC §11.2 a mission's summary holds beside its final step's
    columns: the sweep widths of the scenario, the path's length and coverage, and the
    first detection of each true target."""
    w = world(scenario)
    length, c_true, c_lo, c_hi = mission_coverage(w, res.columns["duration_s"])
    k = res.detected_k
    found = k[k > 0]
    return {
        "sweep_width_m": [
            {"scan_spacing_m": s, "true": t, "band_lo": lo, "band_hi": hi}
            for s, (t, lo, hi) in sweep_widths(w).items()
        ],
        "path_length_m": length,
        "coverage": {"true": c_true, "band_lo": c_lo, "band_hi": c_hi},
        "targets": int(k.size),
        "detected": int(found.size),
        "first_detection_step": {
            "median": float(np.median(found)) if found.size else None,
            "q1": float(np.percentile(found, 25)) if found.size else None,
            "q3": float(np.percentile(found, 75)) if found.size else None,
        },
    }


def summary(ctx: MissionOutput) -> dict[str, Any]:
    """The content of ``summary.json``."""
    res, sc = ctx.result, ctx.scenario
    return {
        "possearch_version": __version__,
        "git_commit": git_commit(),
        "method": res.method,
        "seed": ctx.seed,
        "run": ctx.run,
        "steps": res.n_steps,
        "drones": res.n_drones,
        "starts": [
            {"x_m": float(x), "y_m": float(y), "heading_rad": float(h)} for x, y, h in res.starts
        ],
        "echo": {
            "tau": tau_for(sc, res.method),
            "zeta": sc.search.zeta,
            "detection_model": sc.sensor.detection_model,
            "tie_rule": f"rewards within {sc.search.tie_tolerance:g} * |best| tie; "
            "first in (turn rate, duration) order wins",
        },
        "final": {c: (None if v != v else v) for c, v in res.final().items()},  # NaN: null
        "per_drone": [_drone_summary(res, i) for i in range(res.n_drones)],
        "fleet": {
            "drones": res.n_drones,
            "reports": int(res.columns["n_reports"].sum()),
            "elapsed_s": float(res.fleet("elapsed_s")[-1]) if res.n_steps else 0.0,
            "planner_evaluations": int(res.columns["planner_evaluations"].sum()),
        },
        "endurance": _endurance(res, sc),
        # a drone held because no action from its pose kept clear of the zones (SPEC §11.3)
        "airspace_blocked": bool(np.any(res.phase == BLOCKED)) if res.phase.size else False,
        "impossible_observations": res.belief.impossible,
        "search_theory": search_theory(res, sc),
        "drift": _drift_summary(res, sc),
        "config": sc.to_dict(),
    }


def _drift_summary(res: MissionResult, sc: Scenario) -> dict[str, Any] | None:
    """A drift mission's objects (SPEC §12.6): detected, located, the time to first
    detection of each, the POS the belief predicted, the ensemble's resamplings."""
    dr = sc.drift
    if dr is None:
        return None
    b = res.belief
    last = res.final()
    return {
        "source": "ensemble_file" if dr.ensemble_file is not None else f"model ({dr.category})",
        "particles": int(getattr(b, "n_particles", 0)),
        "objects": int(res.detected_k.size),
        "objects_detected": int(last.get("targets_detected", 0)),
        "objects_located": int(last.get("true_positives", 0)),
        "located_estimates": int(last.get("n_estimates", 0)),
        "first_detection_s": [None if v != v else float(v) for v in res.detected_s.tolist()],
        "first_detection_step": [int(v) if v else None for v in res.detected_k.tolist()],
        "predicted_pos": None if last.get("pos") != last.get("pos") else last.get("pos"),
        "resamplings": int(getattr(b, "resamplings", 0)),
    }


def _drone_summary(res: MissionResult, i: int) -> dict[str, Any]:
    rows = res.columns["drone"] == i
    out: dict[str, Any] = {
        "drone": i,
        "reports": int(res.columns["n_reports"][rows].sum()),
        "flight_time_s": float(res.columns["time_s"][rows][-1]) if rows.any() else 0.0,
        "planner_evaluations": int(res.columns["planner_evaluations"][rows].sum()),
    }
    if res.time_home_s:  # with endurance (SPEC §11.3)
        phase = res.phase[rows]
        time_s = res.columns["time_s"][rows]
        ret = np.flatnonzero(phase == RETURN)
        out["return_started_s"] = (
            float(time_s[ret[0]] - res.columns["duration_s"][rows][ret[0]]) if ret.size else None
        )
        out["time_home_s"] = res.time_home_s[i]
    return out


def _endurance(res: MissionResult, sc: Scenario) -> dict[str, Any] | None:
    """Flight time, distance and the time home of each drone, against the endurance
    (SPEC §11.3): ``endurance_exceeded`` when a drone's flight time passed
    ``endurance_s - reserve_s`` (its return overran, or it was not home by the end)."""
    d = sc.drone
    if d.endurance_s is None:
        return None
    budget = float(d.endurance_s) - float(d.reserve_s)
    drones: list[dict[str, Any]] = []
    exceeded = False
    for i in range(res.n_drones):
        rows = res.columns["drone"] == i
        t = float(res.columns["time_s"][rows][-1]) if rows.any() else 0.0
        exceeded |= t > budget + 1e-9
        home = res.time_home_s[i]
        drones.append({"drone": i, "flight_time_s": t, "distance_m": t * d.speed_mps,
                       "time_home_s": home, "home": home is not None})  # fmt: skip
    return {
        "endurance_s": float(d.endurance_s),
        "reserve_s": float(d.reserve_s),
        "drones": drones,
        "endurance_exceeded": exceeded,
        "all_home": all(x["home"] for x in drones),
    }


def _summary(ctx: MissionOutput) -> list[str]:
    atomic_write_text(ctx.out / "summary.json", json.dumps(summary(ctx), indent=2) + "\n")
    return ["summary.json"]


def _history(ctx: MissionOutput) -> list[str]:
    ctx.recorder.history.save(ctx.out / "history.npz", ctx.result, ctx.scenario)
    return ["history.npz"]


def _geo(ctx: MissionOutput) -> list[str]:
    """``maps.tif`` and ``mission.geojson`` of a mission on an area placed on the Earth
    (a polygon area, or a rectangle with ``area.origin_lon`` / ``origin_lat``)."""
    sc, res = ctx.scenario, ctx.result
    w = world(sc)
    geo = w.placement
    if geo is None:
        return []
    from possearch.geo.export import (  # the optional [geo] extra
        mission_features,
        no_fly_feature,
        region_feature,
        write_maps_tif,
        write_mission_geojson,
    )

    g = w.grid
    layers = presence_layers(res.belief.maps())
    write_maps_tif(ctx.out / "maps.tif", geo, layers, g.active)
    estimates = estimate_cells(res)
    props = {"scenario": sc.name, "method": res.method, "seed": ctx.seed, "steps": res.n_steps}
    collection = mission_features(geo, res.paths, res.targets, estimates, layers,
                                  g.centres, props)  # fmt: skip
    air = w.airspace
    if air is not None and air.zones_wkb is not None:  # the no-fly zones (SPEC §11.3)
        collection["features"].append(no_fly_feature(geo, air.zones_wkb))
    for hour, r50, r90 in ctx.recorder.regions:  # a drift's ensemble regions (SPEC §12.6)
        for level, cells in ((0.5, r50), (0.9, r90)):
            collection["features"].append(region_feature(geo, g, cells, hour, level))
    write_mission_geojson(ctx.out / "mission.geojson", collection)
    return ["maps.tif", "mission.geojson"]


def _flight_plans(ctx: MissionOutput) -> list[str]:
    """The flown path as flight plans (SPEC §11.3), when the area lies on the Earth."""
    if world(ctx.scenario).placement is None:
        return []
    from possearch.outputs.flightplan import flight_plans, write_flight_plans

    return write_flight_plans(ctx.out, flight_plans(ctx.result, ctx.scenario))


def _band(ctx: MissionOutput) -> list[str]:
    band = ctx.recorder.band
    if not band:
        return []
    ts = ctx.result.belief.ts
    write_csv(ctx.out / "band_possibility.csv", ["k", *(f"t={t:g}" for t in ts)],
              ([k + 1, *map(float, row)] for k, row in enumerate(band)))  # fmt: skip
    return ["band_possibility.csv"]


def _start_figures(ctx: MissionOutput) -> None:
    """Hand the figures to the painter's processes now: they draw while this one writes the
    tables (:func:`_figures` then collects them, in their order)."""
    from possearch.report import plotting  # the optional [plot] extra

    if plotting.available():
        ctx.painter.start(plotting.figure_jobs(ctx.result, ctx.scenario, ctx.out))


def _figures(ctx: MissionOutput) -> list[str]:
    if not ctx.figures:
        return []
    from possearch.report import plotting  # the optional [plot] extra

    if not plotting.available():
        ctx.notes.append("figures skipped: pip install 'possearch[plot]'")
        return []
    res, sc, rec = ctx.result, ctx.scenario, ctx.recorder
    jobs = plotting.figure_jobs(res, sc, ctx.out)
    if ctx.painter is not None:
        written = ctx.painter.draw(jobs)
    else:
        written = [f(*args) for f, args in jobs]
    if rec.band:
        path = ctx.out / "band_possibility.png"
        b = res.belief
        plotting.band_possibility_figure(np.asarray(rec.band), b.ts, sc, path, b.family)
        written.append("band_possibility.png")
    if rec.animate:
        plotting.animate(rec.frames, [res.starts[:, :2], *rec.poses], sc, res.targets,
                         f"{res.method} presence", ctx.out / "mission.gif")  # fmt: skip
        written.append("mission.gif")
    return written


# the built-in files: stage 0, the figures at stage 2 (what packages add comes between)
for _name, _write, _what in (
    ("steps", _steps, "steps.csv: one row per drone per step"),
    ("targets", _targets, "targets.csv: the true targets and their first detection"),
    ("estimates", _estimates, "estimates.csv: the final estimates and their values"),
    ("truth", _truth, "truth.csv: a drift's objects at every step"),
    ("summary", _summary, "summary.json: provenance and totals"),
    ("history", _history, "history.npz: what possearch view draws"),
    ("geo", _geo, "maps.tif and mission.geojson (geographic areas)"),
    ("flightplan", _flight_plans, "mission.plan, .waypoints, .kml, .gpx (area on Earth)"),
    ("band", _band, "band_possibility.csv (possibilistic-shared)"),
):
    register_writer("mission", _name, _write, _what, stage=0)
register_writer("mission", "figures", _figures, "scenario, Pd, maps (and the animation)", stage=2)
