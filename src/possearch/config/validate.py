"""Validation of a scenario: every field against its rule, then the rules across fields.

:func:`build` makes a schema dataclass from plain data, checking every key (unknown keys get
the nearest valid one), type and range from the field's metadata; :func:`validate` checks
what spans fields (a band that holds the true curve, a start inside the area, an admissible
first action, targets that fit their regions, ...), building the world it needs through
:mod:`possearch.world.build`. Every failure is one :class:`~possearch.errors.ConfigError`
naming the dotted key and the value.
"""

from __future__ import annotations

import dataclasses
import difflib
import functools
import json
import math
import types
import typing
import warnings
from typing import Any

import numpy as np

from possearch.config.schema import (
    MAX_BOX_CELLS,
    MAX_SCANS_PER_ACTION,
    CurveConfig,
    DroneConfig,
    Scenario,
    TargetsConfig,
)
from possearch.config.validate_drift import _check_drift
from possearch.errors import ConfigError
from possearch.world import targets as world_targets
from possearch.world._tables import MAX_TABLE
from possearch.world.build import MAX_CELLS, curve, world
from possearch.world.grid import Grid
from possearch.world.sensor import first_outside_band, gaussian_table_nodes, is_non_increasing


def _suggest(name: str, options: typing.Iterable[str]) -> str:
    close = difflib.get_close_matches(name, list(options), n=1)
    return f"; did you mean {close[0]!r}?" if close else ""


def _check_scalar(key: str, value: Any, tp: Any, meta: dict[str, Any]) -> Any:
    if tp is float:
        if isinstance(value, bool) or not isinstance(value, int | float):
            raise ConfigError(key, "wrong type", value, "a number")
        value = float(value)
        if not math.isfinite(value):
            raise ConfigError(key, "not finite", value, "a finite number")
    elif tp is int:
        if isinstance(value, bool) or not isinstance(value, int):
            if isinstance(value, float) and value.is_integer():
                value = int(value)
            else:
                raise ConfigError(key, "wrong type", value, "a whole number")
    elif tp is str:
        if not isinstance(value, str):
            raise ConfigError(key, "wrong type", value, "a string")
    elif tp is bool:
        if not isinstance(value, bool):
            raise ConfigError(key, "wrong type", value, "true or false")
    if meta.get("choices") and value not in meta["choices"]:
        raise ConfigError(
            key,
            "not an allowed value" + _suggest(str(value), meta["choices"]),
            value,
            "one of " + ", ".join(repr(c) for c in meta["choices"]),
        )
    if isinstance(value, int | float) and not isinstance(value, bool):
        bounds = (
            ("ge", lambda v, b: v >= b, ">="),
            ("gt", lambda v, b: v > b, ">"),
            ("le", lambda v, b: v <= b, "<="),
            ("lt", lambda v, b: v < b, "<"),
        )
        for name, ok, sym in bounds:
            b = meta.get(name)
            if b is not None and not ok(value, b):
                rng = _range_text(meta)
                what = "probability outside [0, 1]" if rng == "0 <= value <= 1" else "out of range"
                raise ConfigError(key, what, value, rng or f"{sym} {b:g}")
    return value


def _range_text(meta: dict[str, Any]) -> str:
    lo = (f"{meta['ge']:g} <= " if meta.get("ge") is not None else "") + (
        f"{meta['gt']:g} < " if meta.get("gt") is not None else ""
    )
    hi = (f" <= {meta['le']:g}" if meta.get("le") is not None else "") + (
        f" < {meta['lt']:g}" if meta.get("lt") is not None else ""
    )
    return f"{lo}value{hi}" if lo or hi else ""


@functools.cache
def _shape(cls: type) -> tuple[dict[str, Any], dict[str, dataclasses.Field]]:
    """A config dataclass's resolved type hints and fields (resolving the hints is most of
    the cost of a build: a 10 000-point sweep builds 10 000 scenarios)."""
    return typing.get_type_hints(cls), {f.name: f for f in dataclasses.fields(cls)}


def build(cls: type, data: Any, prefix: str) -> Any:
    """Build dataclass ``cls`` from a plain mapping, checking every key (no coercion)."""
    if not isinstance(data, dict):
        raise ConfigError(prefix or "config", "wrong type", data, "a table")
    hints, fields = _shape(cls)
    for key in data:
        if key not in fields:
            full = f"{prefix}.{key}" if prefix else key
            raise ConfigError(
                full,
                "unknown key" + _suggest(key, fields),
                data[key],
                "one of " + ", ".join(fields),
            )
    kwargs: dict[str, Any] = {}
    for name, f in fields.items():
        key = f"{prefix}.{name}" if prefix else name
        if name not in data:
            if f.default is dataclasses.MISSING and f.default_factory is dataclasses.MISSING:
                raise ConfigError(key, "missing", None, f.metadata.get("help") or "a value")
            continue
        kwargs[name] = _convert(key, data[name], hints[name], dict(f.metadata))
    return cls(**kwargs)


#: built config sections (frozen dataclasses) by (class, key, contents): the points of a
#: sweep differ in a key or two and share every other section
_BUILT: dict[tuple[Any, ...], Any] = {}


def _convert(key: str, value: Any, tp: Any, meta: dict[str, Any]) -> Any:
    origin = typing.get_origin(tp)
    if isinstance(tp, type) and dataclasses.is_dataclass(tp):
        try:  # JSON text is a hashable stand-in of plain TOML data (1, 1.0, true differ)
            memo = (tp, key, json.dumps(value, allow_nan=True))
        except (TypeError, ValueError):  # no plain type: built (and refused) as usual
            return build(tp, value, key)
        if memo not in _BUILT:
            if len(_BUILT) > 4096:
                _BUILT.clear()
            _BUILT[memo] = build(tp, value, key)
        return _BUILT[memo]
    if origin in (typing.Union, types.UnionType):
        inner = [a for a in typing.get_args(tp) if a is not type(None)]
        return _convert(key, value, inner[0], meta)
    if origin is tuple:
        if not isinstance(value, list | tuple):
            raise ConfigError(key, "wrong type", value, "a list")
        if meta.get("nonempty") and not value:
            raise ConfigError(key, "empty", value, "at least one value")
        elem = typing.get_args(tp)[0]
        if typing.get_origin(elem) is tuple:
            return tuple(_convert(f"{key}[{i}]", v, elem, meta) for i, v in enumerate(value))
        return tuple(_check_scalar(f"{key}[{i}]", v, elem, meta) for i, v in enumerate(value))
    if origin is dict:
        if not isinstance(value, dict):
            raise ConfigError(key, "wrong type", value, "a table")
        elem = typing.get_args(tp)[1]
        return {str(k): _check_scalar(f"{key}.{k}", v, elem, meta) for k, v in value.items()}
    return _check_scalar(key, value, tp, meta)


#: (sensor config, profile family) pairs whose curves passed :func:`_check_curves`: the
#: curve checks evaluate every curve at thousands of ranges, and the 10 000 points of a
#: sweep usually share one sensor (its warnings are then given once, by the first)
_CURVES_CHECKED: set[tuple[Any, str]] = set()


def _check_curves(sc: Scenario) -> None:
    """The detection curves: valid, tabulable, non-increasing, the true one inside the
    band (else one line); a warning if the true curve is not near 0 at the range cut."""
    s, w = sc.sensor, world(sc)
    for key in ("pd_true", "pd_a", "pd_b"):
        curve_cfg: CurveConfig = getattr(s, key)
        check_curve(curve_cfg, f"sensor.{key}")
        if curve_cfg.kind == "gaussian" and curve_cfg.sigma_m is not None:
            nodes = gaussian_table_nodes(curve_cfg.sigma_m, s.max_range_m)
            if nodes > MAX_TABLE:
                raise ConfigError(
                    f"sensor.{key}.sigma_m",
                    f"too small for sensor.max_range_m = {s.max_range_m:g} (its eq. 18 "
                    f"table would need {nodes:.3g} nodes)",
                    curve_cfg.sigma_m,
                    f">= {s.max_range_m * 500 / (MAX_TABLE - 2):.3g}",
                )
        at = is_non_increasing(curve(curve_cfg), s.max_range_m)
        if at is not None:
            raise ConfigError(
                f"sensor.{key}", f"Pd increases with range at {at:g} m", "", "non-increasing"
            )
    gaussian_band = (s.pd_a.kind, s.pd_b.kind) == ("gaussian",) * 2
    for key, family in (("sensor.band_family", s.band_family),
                        ("search.profile_family", sc.search.profile_family)):  # fmt: skip
        if family == "parameters" and not gaussian_band:
            raise ConfigError(
                key,
                "needs both band curves of kind 'gaussian' (it interpolates mu and sigma)",
                family,
                "'mixture', or gaussian pd_a and pd_b",
            )
    true_key = "sensor.pd_true" if s.band_position is None else "sensor.band_position"
    true = w.true_curve
    out = first_outside_band(true, w.band, s.max_range_m)
    if out is not None:
        dd = np.array([out])
        raise ConfigError(
            true_key,
            f"true curve leaves the band [min(pd_a, pd_b), max(pd_a, pd_b)] at {out:g} m",
            float(true(dd)[0]),
            f"within [{float(w.band.lo(dd)[0]):.6g}, {float(w.band.hi(dd)[0]):.6g}]",
        )
    tail = float(true(np.array([s.max_range_m]))[0])
    if tail > 0.01:
        warnings.warn(
            f"the true curve ({true_key}) is {tail:.3g} at max_range_m = {s.max_range_m:g}: "
            "the range cut shapes the results (SPEC §2.2)",
            UserWarning,
            stacklevel=2,
        )


def validate(sc: Scenario) -> Scenario:
    a, s, d, t = sc.area, sc.sensor, sc.drone, sc.targets
    w = world(sc)
    _check_area(sc)
    width, height = w.extent
    for key, extent in (("width_m", width), ("height_m", height)):
        n = extent / a.cell_size_m
        if not math.isfinite(n) or n > MAX_CELLS:
            raise ConfigError(
                "area.cell_size_m",
                f"too many cells along area.{key} ({n:.3g})",
                a.cell_size_m,
                f"at most {MAX_CELLS:.0e} cells (larger cells or a smaller area)",
            )
        if abs(n - round(n)) > 1e-9 * max(1.0, n) or round(n) < 1:
            raise ConfigError(
                f"area.{key}",
                "not a whole number of cells",
                extent,
                f"a positive multiple of area.cell_size_m = {a.cell_size_m:g}",
            )
    n_cells = (width / a.cell_size_m) * (height / a.cell_size_m)
    if n_cells > MAX_CELLS:
        raise ConfigError(
            "area.cell_size_m",
            f"too many cells ({n_cells:.3g}): the maps would not fit in memory",
            a.cell_size_m,
            f"at most {MAX_CELLS:.0e} cells (larger cells or a smaller area)",
        )
    box = (2.0 * math.ceil(s.max_range_m / a.cell_size_m) + 2.0) ** 2
    if box > MAX_BOX_CELLS:
        raise ConfigError(
            "sensor.max_range_m",
            f"a sensing area of {box:.3g} cells per scan is out of proportion to a step",
            s.max_range_m,
            f"<= {(math.sqrt(MAX_BOX_CELLS) - 2) / 2 * a.cell_size_m:g} with "
            f"{a.cell_size_m:g} m cells (at most {MAX_BOX_CELLS:.0e} cells per scan)",
        )
    if d.scan_interval_s > 0:
        scans = max(d.durations_s) / d.scan_interval_s
        if scans > MAX_SCANS_PER_ACTION:
            raise ConfigError(
                "drone.scan_interval_s",
                f"{scans:.3g} scans in the longest action",
                d.scan_interval_s,
                f">= {max(d.durations_s) / MAX_SCANS_PER_ACTION:g} s (at most "
                f"{MAX_SCANS_PER_ACTION} scans per action), or 0 for one scan at its end",
            )
    reach = math.hypot(a.cell_size_m / math.sqrt(2.0), s.altitude_m)
    if s.max_range_m < reach:
        raise ConfigError(
            "sensor.max_range_m",
            "too short to cover a cell from every position",
            s.max_range_m,
            f">= {reach:g} (half a cell diagonal, slant)",
        )
    if (s, sc.search.profile_family) not in _CURVES_CHECKED:  # a sweep's points share it
        _check_curves(sc)
        if len(_CURVES_CHECKED) > 256:
            _CURVES_CHECKED.clear()
        _CURVES_CHECKED.add((s, sc.search.profile_family))
    lo, hi = s.fa_interval
    if lo > hi:
        raise ConfigError("sensor.false_alarm_lo", "above false_alarm_hi", lo, f"<= {hi:g}")
    if not lo <= s.false_alarm <= hi:
        raise ConfigError(
            "sensor.false_alarm",
            "true F outside the searcher's interval",
            s.false_alarm,
            f"within [{lo:g}, {hi:g}]",
        )
    _check_prior(sc)
    _check_drift(sc)
    g = w.grid
    if g.n_active == 0:
        if w.raster_prior is not None:
            raise ConfigError(
                "prior.raster", "no data over any cell of the area", sc.prior.raster,
                "a raster that covers the polygon",
            )  # fmt: skip
        raise ConfigError(
            "area.mask_file", "no active cell", sc.area.mask_file, "at least one True cell"
        )
    _check_starts(sc, g, d)
    _check_targets(g, t)
    w.searched_scans  # noqa: B018 - reads and checks the searches already flown
    for k1, k2 in (("home_x_m", "home_y_m"), ("home_lon", "home_lat")):
        if (getattr(d, k1) is None) != (getattr(d, k2) is None):
            key = f"drone.{k2}" if getattr(d, k2) is None else f"drone.{k1}"
            raise ConfigError(key, "missing", None, f"both drone.{k1} and drone.{k2}")
    if d.home_x_m is not None and d.home_lon is not None:
        raise ConfigError("drone.home_lon", "given with drone.home_x_m", d.home_lon, "one of them")
    if d.endurance_s is not None and d.reserve_s >= d.endurance_s:
        raise ConfigError("drone.reserve_s", "not below drone.endurance_s", d.reserve_s,
                          f"< {d.endurance_s:g}")  # fmt: skip
    home = w.home_xy
    if home is not None and not all(math.isfinite(v) for v in home):
        raise ConfigError("drone.home_lon", "cannot be projected", home, "a home near the area")
    check_waypoints(sc, sc.search.max_steps)
    air = w.airspace  # reads and checks the no-fly zones
    if air is not None:
        _check_airspace(sc, air, home)
    elif home is not None and d.endurance_s is not None:
        _check_home(sc, None, home)
    return sc


def check_waypoints(sc: Scenario, steps: int, key: str = "plan.max_chord_error_m") -> None:
    """On an area on the Earth (its missions write flight plans), refuse before any work a
    chord error that could make a plan of more waypoints than a MAVLink mission holds."""
    from possearch.config.schema import MAX_WAYPOINTS
    from possearch.world.flight import waypoints_bound

    a = sc.area
    if a.polygon_file is None and (a.origin_lon is None or a.origin_lat is None):
        return
    n = waypoints_bound(world(sc).actions, float(sc.drone.speed_mps),
                        float(sc.plan.max_chord_error_m), steps)  # fmt: skip
    if n > MAX_WAYPOINTS:
        raise ConfigError(
            key, f"up to {n} waypoints in a drone's plan over {steps} steps, over the "
            f"{MAX_WAYPOINTS} a MAVLink mission holds", sc.plan.max_chord_error_m,
            "a larger plan.max_chord_error_m or fewer steps",
        )  # fmt: skip


def _check_airspace(sc: Scenario, air: Any, home: tuple[float, float] | None) -> None:
    """The zones against the rule, the starts and home (SPEC §11.3)."""
    from possearch.world.airspace import point_inside

    d = sc.drone
    if sc.planner.admissibility == "spec":
        raise ConfigError(
            "planner.admissibility", "'spec' with no-fly zones (a drone facing a zone wider "
            "than its turning circle would have no admissible action)", "spec",
            "'reachable' or 'auto' (the default)",
        )  # fmt: skip
    margin = sc.plan.max_chord_error_m
    for n, (x, y, _) in enumerate(world(sc).start_poses()):
        if point_inside(float(x), float(y), air.edges):
            raise ConfigError(
                "drone.start_x_m" if not d.starts else f"drone.starts[{n}]",
                f"start inside a no-fly zone (or within plan.max_chord_error_m = {margin:g} m "
                "of one)", (float(x), float(y)),
                "a start outside area.no_fly_file's zones (and over active cells with "
                "planner.stay_over_active)",
            )  # fmt: skip
    if home is not None:
        if point_inside(float(home[0]), float(home[1]), air.edges):
            raise ConfigError(
                "drone.home_x_m" if d.home_x_m is not None else "drone.home_lon",
                f"home inside a no-fly zone (or within {margin:g} m of one)", home,
                "a home outside the zones",
            )  # fmt: skip
        if d.endurance_s is not None:
            _check_home(sc, air, home)


def _check_home(sc: Scenario, air: Any, home: tuple[float, float]) -> None:
    """A home that the return cannot reach from a start within the endurance is refused:
    no way round the zones to it, or the return bound from a start over the endurance."""
    from possearch.world.endurance import Homing

    d = sc.drone
    w = world(sc)
    key = "drone.home_x_m" if d.home_x_m is not None else "drone.home_lon"
    budget = float(d.endurance_s) - float(d.reserve_s)  # type: ignore[arg-type]
    homing = Homing(w.grid, home, w.actions, float(d.speed_mps), air)
    starts = w.start_poses()
    dist = homing.distance(starts[:, 0], starts[:, 1])
    if not np.all(homing.reaches(starts[:, 0], starts[:, 1])):
        raise ConfigError(key, "no way clear of the no-fly zones leads home", home,
                          "a home the drone can reach round the zones")  # fmt: skip
    need = homing.bound_s(starts[:, 0], starts[:, 1])
    if float(np.max(need)) > budget:
        raise ConfigError(
            key, f"home is {float(np.max(dist)) / 1000.0:.1f} km from a start: the return "
            f"bound {float(np.max(need)):.0f} s exceeds drone.endurance_s - drone.reserve_s = "
            f"{budget:g} s", home, "a home within the drone's endurance",
        )  # fmt: skip


def _check_area(sc: Scenario) -> None:
    a, d = sc.area, sc.drone
    w = world(sc)
    if a.polygon_file is not None:
        for key in ("width_m", "height_m", "mask_file"):
            if getattr(a, key) is not None:
                raise ConfigError(
                    f"area.{key}", "given with area.polygon_file", getattr(a, key),
                    "leave it out: the polygon sets the grid",
                )  # fmt: skip
        w.geo  # noqa: B018 - reads and checks the polygon
        for key in ("origin_lon", "origin_lat"):
            if getattr(a, key) is not None:
                raise ConfigError(
                    f"area.{key}", "given with area.polygon_file", getattr(a, key),
                    "leave it out: the polygon lies on the Earth already",
                )  # fmt: skip
    else:
        if a.epsg is not None:
            raise ConfigError("area.epsg", "only with area.polygon_file", a.epsg, "absent")
        if (a.origin_lon is None) != (a.origin_lat is None):
            key = "area.origin_lat" if a.origin_lat is None else "area.origin_lon"
            raise ConfigError(key, "missing", None, "both area.origin_lon and area.origin_lat")
        for key in ("width_m", "height_m"):
            if getattr(a, key) is None:
                raise ConfigError(f"area.{key}", "missing", None, "metres (or area.polygon_file)")
    lon, lat = d.start_lon, d.start_lat
    if (lon is None) != (lat is None):
        key = "drone.start_lat" if lat is None else "drone.start_lon"
        raise ConfigError(key, "missing", None, "both start_lon and start_lat")
    if lon is not None:
        if w.geo is None:
            raise ConfigError(
                "drone.start_lon", "needs a geographic area", lon, "area.polygon_file"
            )
        if d.start_x_m is not None or d.start_y_m is not None:
            raise ConfigError(
                "drone.start_x_m", "given with drone.start_lon", d.start_x_m, "one of them"
            )
        x, y = w.start_xy
        if not w.geo.contains(x, y):
            raise ConfigError(
                "drone.start_lon",
                "start outside the area polygon",
                (lon, lat),
                "a longitude, latitude inside area.polygon_file",
            )
    elif not d.starts and (d.start_x_m is None or d.start_y_m is None):
        key = "drone.start_x_m" if d.start_x_m is None else "drone.start_y_m"
        raise ConfigError(key, "missing", None, "metres (or drone.start_lon / start_lat)")
    p = sc.prior
    if p.raster_hi is not None and p.raster is None:
        raise ConfigError("prior.raster_hi", "without prior.raster", p.raster_hi, "both")
    if p.raster is not None and (p.file is not None or (p.lo, p.hi) != (0.0, 1.0)):
        raise ConfigError(
            "prior.raster", "given with prior.file or prior.lo / hi", p.raster, "one prior"
        )


#: (area, drone) sections whose starts were checked in this process (a sweep's points that
#: leave both alone share the check; the area's files are read by path, as the world is)
_STARTS_CHECKED: set[tuple[Any, Any]] = set()


def _check_starts(sc: Scenario, g: Grid, d: DroneConfig) -> None:
    memo = (sc.area, d)
    if memo in _STARTS_CHECKED:
        return
    _check_starts_once(sc, g, d)
    if len(_STARTS_CHECKED) > 256:
        _STARTS_CHECKED.clear()
    _STARTS_CHECKED.add(memo)


def _check_starts_once(sc: Scenario, g: Grid, d: DroneConfig) -> None:
    if d.starts:
        if d.count not in (1, len(d.starts)):
            raise ConfigError(
                "drone.count",
                "differs from the number of drone.starts",
                d.count,
                f"{len(d.starts)} (or leave it out)",
            )
        for i, pose in enumerate(d.starts):
            if len(pose) != 3:
                raise ConfigError(
                    f"drone.starts[{i}]", "not a pose", list(pose), "[x_m, y_m, heading_deg]"
                )
    key = "drone.starts" if d.starts else "drone.start_x_m"
    w = world(sc)
    poses = w.start_poses()
    for i, (x, y, th) in enumerate(poses):
        where = f"{key}[{i}]" if d.starts else key
        if not bool(g.contains(np.array(x), np.array(y))):
            raise ConfigError(
                where,
                "start outside the area",
                (float(x), float(y)),
                f"0 <= x <= {g.width_m:g}, 0 <= y <= {g.height_m:g}",
            )
        ex, ey, _ = w.actions.end_poses(float(x), float(y), float(th), d.speed_mps)
        if not np.any(g.contains(ex, ey)):
            raise ConfigError(
                "drone.starts" if d.starts else "drone.start_heading_deg",
                "no admissible first action: every action leaves the area",
                math.degrees(float(th)),
                "a heading and start from which some action ends inside S",
            )
    _, first = np.unique(np.round(poses[:, :2], 6), axis=0, return_index=True)
    if first.size < poses.shape[0]:
        dup = sorted(set(range(poses.shape[0])) - set(first.tolist()))[0]
        raise ConfigError(
            key, "two drones start at the same place", poses[dup, :2].tolist(), "distinct"
        )


def _check_prior(sc: Scenario) -> None:
    p = sc.prior
    w = world(sc)
    if p.file is not None:
        if (p.lo, p.hi) != (0.0, 1.0):
            raise ConfigError("prior.file", "given with prior.lo / prior.hi", p.file, "one")
        w.prior_interval  # noqa: B018 - loads and validates the file
    elif p.raster is not None:
        w.prior_interval  # noqa: B018 - resamples and validates the raster(s)
    elif p.lo > p.hi:
        raise ConfigError("prior.lo", "above prior.hi", p.lo, f"<= {p.hi:g}")


def _check_targets(g: Grid, t: TargetsConfig) -> None:
    if t.placement == "uniform":
        if t.count > g.n_active:
            raise ConfigError(
                "targets.count", "more targets than active cells", t.count, f"<= {g.n_active}"
            )
        return
    side = t.corner_m / g.cell_m
    if abs(side - round(side)) > 1e-9 * max(1.0, side):
        raise ConfigError(
            "targets.corner_m",
            "not a whole number of cells",
            t.corner_m,
            f"a multiple of area.cell_size_m = {g.cell_m:g}",
        )
    k = round(side)
    if 2 * k > g.nx and 2 * k > g.ny or k > g.nx or k > g.ny:
        raise ConfigError(
            "targets.corner_m",
            "corner squares do not fit apart in the area",
            t.corner_m,
            f"<= {min(g.width_m, g.height_m) / 2:g}",
        )
    for (cells, n), corner in zip(
        world_targets.corner_regions(g, t.corner_m, t.count),
        ("north-west", "south-east"),
        strict=True,
    ):
        if n > cells.size:
            raise ConfigError(
                "targets.count",
                f"too many targets for the active cells of the {corner} corner square "
                "(one per cell)",
                t.count,
                f"at most {cells.size} there",
            )


def check_curve(cfg: CurveConfig, key: str) -> None:
    """The rules of one ``[sensor.pd_*]`` table (eq. 18, or a table in range)."""
    if cfg.kind == "gaussian":
        for name in ("mu_m", "sigma_m"):
            if getattr(cfg, name) is None:
                raise ConfigError(f"{key}.{name}", "missing", None, "a number (metres)")
        if cfg.range_m or cfg.pd:
            raise ConfigError(f"{key}.range_m", "only for kind = 'table'", cfg.range_m, "no table")
        return
    if cfg.mu_m is not None or cfg.sigma_m is not None:
        raise ConfigError(f"{key}.mu_m", "only for kind = 'gaussian'", cfg.mu_m, "absent")
    if len(cfg.range_m) < 2 or len(cfg.range_m) != len(cfg.pd):
        raise ConfigError(
            f"{key}.pd",
            "a table needs two or more points, as many Pd values as ranges",
            f"{len(cfg.range_m)} ranges, {len(cfg.pd)} values",
            "equal lengths >= 2",
        )
    if any(b <= a for a, b in zip(cfg.range_m, cfg.range_m[1:], strict=False)):
        raise ConfigError(f"{key}.range_m", "not increasing", cfg.range_m, "increasing")
    if any(b > a for a, b in zip(cfg.pd, cfg.pd[1:], strict=False)):
        raise ConfigError(f"{key}.pd", "Pd increases with range", cfg.pd, "non-increasing values")
