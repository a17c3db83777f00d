"""The world a scenario describes, built from its config: grid, truth, starts, priors, geo frame.

A :class:`~possearch.config.schema.Scenario` is schema only (STYLE 19): it holds the values a
user gave. Everything derived from them -- the grid and its mask, the true sensor, what the
searcher knows of it, the prior interval per cell, the drones' start poses and actions, the
geographic frame of a polygon area -- is built here, once per scenario, by :func:`world`::

    w = world(scenario)
    w.grid, w.truth, w.knowledge, w.prior_interval, w.start_poses(), w.actions

The files a config names (masks, priors) are read here too, with one-line errors that name
the key (:class:`~possearch.errors.ConfigError`).
"""

from __future__ import annotations

import math
from functools import cached_property
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import NDArray

from possearch.errors import ConfigError
from possearch.files import ARRAY_BYTES, InputFileError, regular_size
from possearch.world import targets as world_targets
from possearch.world.airspace import (
    Airspace,
    cells_geometry,
    grown_mask_edges,
    grown_polygon_edges,
)
from possearch.world.drift import DriftSource
from possearch.world.drift import bank as drift_bank
from possearch.world.drift import model as drift_model
from possearch.world.drift import truth_model as drift_truth
from possearch.world.grid import Grid
from possearch.world.motion import ActionSet
from possearch.world.sensor import (
    Band,
    Curve,
    GaussianCurve,
    SensorKnowledge,
    SensorTruth,
    TableCurve,
    band_member,
)

if TYPE_CHECKING:
    from possearch.geo.area import GeoFrame

#: the largest map accepted: 2 maps x 8 bytes x 5e7 cells = 800 MB for the possibilistic state
MAX_CELLS = 50_000_000

Prior = tuple[NDArray[np.float64], NDArray[np.float64]]


def curve(cfg: Any) -> Curve:
    """The detection curve of a ``[sensor.pd_*]`` table (eq. 18, or a table in range)."""
    if cfg.kind == "gaussian":
        assert cfg.mu_m is not None and cfg.sigma_m is not None
        return GaussianCurve(cfg.mu_m, cfg.sigma_m)
    return TableCurve(cfg.range_m, cfg.pd)


def band(sensor: Any) -> Band:
    """The searcher's band ``[min(pd_a, pd_b), max(pd_a, pd_b)]`` (SPEC §2.1)."""
    return Band.from_pair(curve(sensor.pd_a), curve(sensor.pd_b))


def true_curve(sensor: Any) -> Curve:
    """The simulator's curve: ``pd_true``, or member ``band_position`` of the band (§10.4)."""
    if sensor.band_position is None:
        return curve(sensor.pd_true)
    a, b = curve(sensor.pd_a), curve(sensor.pd_b)
    return band_member(a, b, sensor.band_position, sensor.band_family, sensor.max_range_m)


def actions(drone: Any) -> ActionSet:
    """The action set Omega x Delta of a ``[drone]`` table (SPEC §5), in radians."""
    return ActionSet(
        tuple(math.radians(w) for w in drone.turn_rates_deg_s),
        tuple(float(d) for d in drone.durations_s),
        float(drone.scan_interval_s),
    )


class World:
    """What one scenario describes, built on first use (see the module's docstring)."""

    def __init__(self, scenario: Any) -> None:
        self.scenario = scenario

    @cached_property
    def geo(self) -> GeoFrame | None:
        """Where a polygon area lies on the Earth (SPEC §10.9); None for a rectangle."""
        a = self.scenario.area
        if a.polygon_file is None:
            return None
        from possearch.geo.area import load_area  # the optional [geo] extra

        return load_area(a.polygon_file, float(a.cell_size_m), a.epsg, MAX_CELLS)

    @cached_property
    def placement(self) -> GeoFrame | None:
        """Where the grid lies on the Earth, for coordinates in WGS84: a polygon area's
        frame, or a rectangle placed by ``area.origin_lon`` / ``origin_lat`` (SPEC §11.3);
        None for a rectangle without an origin."""
        if self.geo is not None:
            return self.geo
        a = self.scenario.area
        if a.origin_lon is None or a.origin_lat is None:
            return None
        from possearch.geo.area import place_rectangle  # the optional [geo] extra

        g = self.grid
        return place_rectangle(float(a.origin_lon), float(a.origin_lat), g.nx, g.ny, g.cell_m)

    @cached_property
    def airspace(self) -> Airspace | None:
        """The no-fly zones (``area.no_fly_file``; with ``planner.stay_over_active`` the
        inactive cells as well) and the exact test of paths against them (SPEC §11.3);
        None without zones."""
        sc = self.scenario
        path = sc.area.no_fly_file
        g = self.grid
        cells = np.zeros((g.ny, g.nx), dtype=bool)
        if sc.planner.stay_over_active:
            cells |= ~g.active.reshape(g.ny, g.nx)
        zones = None
        if path is not None and path.lower().endswith(".npy"):
            cells |= self._mask(path, "area.no_fly_file")
        elif path is not None:
            frame = self.placement
            if frame is None:
                raise ConfigError(
                    "area.no_fly_file", "GeoJSON zones need the area on the Earth", path,
                    "area.origin_lon / origin_lat or area.polygon_file (or a .npy cell mask)",
                )  # fmt: skip
            from possearch.geo.area import no_fly_zones  # the optional [geo] extra

            zones = no_fly_zones(path, frame)
        if zones is None and not cells.any():
            return None
        # the paths are tested against the zones grown by the chords' largest distance from
        # the flown arc: then neither the chords written nor the arc flown enter a zone
        margin = float(sc.plan.max_chord_error_m)
        if zones is None:  # cells only: their union's edges need no shapely
            edges, zones_wkb = grown_mask_edges(cells, g.cell_m, margin), None
            try:
                import shapely
            except ImportError:
                pass
            else:  # for the exports and the viewer
                zones_wkb = shapely.to_wkb(cells_geometry(cells, g.cell_m))
        else:
            import shapely  # present: the GeoJSON zones needed it

            union = shapely.union_all([zones, cells_geometry(cells, g.cell_m)])
            edges, zones_wkb = grown_polygon_edges(union, margin), shapely.to_wkb(union)
        d = sc.drone
        return Airspace(edges, zones_wkb, self.actions, float(d.speed_mps), margin)

    @cached_property
    def searched_scans(self) -> NDArray[np.float64]:
        """The report-free scans of the searches already flown (``prior.searched_file``),
        ``(n, 4)`` of ``(x_m, y_m, altitude_m, range_factor)`` in grid metres, in file
        order; empty without the file (SPEC §11.3; :mod:`possearch.geo.searched`)."""
        p, sc = self.scenario.prior, self.scenario
        if p.searched_file is None:
            return np.zeros((0, 4))
        frame = self.placement
        if frame is None:
            raise ConfigError(
                "prior.searched_file", "earlier searches need the area on the Earth",
                p.searched_file, "area.origin_lon / origin_lat or area.polygon_file",
            )  # fmt: skip
        from possearch.geo.searched import read_tracks, scan_positions  # the [geo] extra

        speed = p.searched_speed_mps or sc.drone.speed_mps
        alt = sc.sensor.altitude_m if p.searched_altitude_m is None else p.searched_altitude_m
        out = []
        for t in read_tracks(p.searched_file, p.searched_spacing_m, p.searched_spacing_s,
                             float(speed), float(alt), float(p.searched_range_factor)):  # fmt: skip
            x, y = frame.to_local(t.lonlat[:, 0], t.lonlat[:, 1])
            xy = np.column_stack([np.atleast_1d(x), np.atleast_1d(y)])
            if not t.points:
                assert t.spacing_m is not None
                xy = scan_positions(xy, t.spacing_m)
            n = xy.shape[0]
            out.append(np.column_stack([xy, np.full(n, t.altitude_m), np.full(n, t.range_factor)]))
        return np.concatenate(out)

    @cached_property
    def raster_prior(self) -> Prior | None:
        """``(lo, hi)`` of a raster prior on the grid, ``(ny, nx)``, NaN where no data."""
        p = self.scenario.prior
        if p.raster is None:
            return None
        if self.geo is None:
            raise ConfigError(
                "prior.raster", "needs a geographic area", p.raster, "area.polygon_file"
            )
        from possearch.geo.raster import resample  # the optional [geo] extra

        lo = resample("prior.raster", p.raster, self.geo)
        hi = lo if p.raster_hi is None else resample("prior.raster_hi", p.raster_hi, self.geo)
        return lo, hi

    @property
    def extent(self) -> tuple[float, float]:
        """``(width_m, height_m)`` of the grid (a polygon's: its box in whole cells)."""
        if self.geo is not None:
            return self.geo.nx * self.geo.cell_m, self.geo.ny * self.geo.cell_m
        a = self.scenario.area
        assert a.width_m is not None and a.height_m is not None
        return float(a.width_m), float(a.height_m)

    @cached_property
    def grid(self) -> Grid:
        a, geo = self.scenario.area, self.geo
        if geo is not None:
            mask = geo.mask.copy()
            if self.raster_prior is not None:  # cells without prior data are not searched
                lo, hi = self.raster_prior
                mask &= np.isfinite(lo) & np.isfinite(hi)
            return Grid(geo.nx, geo.ny, geo.cell_m, mask)
        width, height = self.extent
        return Grid(
            round(width / a.cell_size_m),
            round(height / a.cell_size_m),
            float(a.cell_size_m),
            None if a.mask_file is None else self._mask(a.mask_file),
        )

    @cached_property
    def band(self) -> Band:
        return band(self.scenario.sensor)

    @cached_property
    def true_curve(self) -> Curve:
        return true_curve(self.scenario.sensor)

    @cached_property
    def truth(self) -> SensorTruth:
        """What the simulator knows: the true curve and F, the noise (SPEC §2)."""
        s = self.scenario.sensor
        return SensorTruth(
            self.true_curve,
            float(s.false_alarm),
            float(s.max_range_m),
            float(s.sigma_range_m),
            math.radians(s.sigma_bearing_deg),
            float(s.altitude_m),
        )

    @cached_property
    def knowledge(self) -> SensorKnowledge:
        """What every searcher knows of the sensor: the band, the F interval, the detection
        model and the sensing geometry (SPEC §2)."""
        s = self.scenario.sensor
        lo, hi = s.fa_interval
        return SensorKnowledge(self.band, lo, hi, s.detection_model, s.max_range_m,
                               s.altitude_m)  # fmt: skip

    @cached_property
    def actions(self) -> ActionSet:
        return actions(self.scenario.drone)

    @cached_property
    def prior_interval(self) -> Prior | None:
        """``(p_lo, p_hi)`` per cell (flat), or None for ignorance everywhere (SPEC §10.3)."""
        p = self.scenario.prior
        n = self.grid.n_cells
        if p.file is not None:
            return self._prior_file(p.file)
        if self.raster_prior is not None:
            # inactive cells are never searched: their values are not checked (SPEC §10.9)
            lo, hi = (np.where(self.grid.active, np.nan_to_num(v.reshape(-1), nan=0.0), 0.0)
                      for v in self.raster_prior)  # fmt: skip
            key = "prior.raster" if self.raster_prior[0] is self.raster_prior[1] else "prior"
            return check_prior_values(key, lo, hi, self.grid, p.raster or "")
        if p.lo == 0.0 and p.hi == 1.0:
            return None
        return np.full(n, float(p.lo)), np.full(n, float(p.hi))

    @property
    def start_xy(self) -> tuple[float, float]:
        """The configured start in grid metres (from ``start_lon`` / ``start_lat`` if given)."""
        d = self.scenario.drone
        if d.start_lon is not None and d.start_lat is not None and self.geo is not None:
            x, y = self.geo.to_local(d.start_lon, d.start_lat)
            return float(x), float(y)
        return float(d.start_x_m or 0.0), float(d.start_y_m or 0.0)

    @property
    def home_xy(self) -> tuple[float, float] | None:
        """The configured home in grid metres (``home_lon`` / ``home_lat`` through the
        placement), or None: each drone's home is then its start (SPEC §11.3)."""
        d = self.scenario.drone
        if d.home_lon is not None and d.home_lat is not None:
            frame = self.placement
            if frame is None:
                raise ConfigError("drone.home_lon", "needs the area on the Earth", d.home_lon,
                                  "area.origin_lon / origin_lat or area.polygon_file")  # fmt: skip
            x, y = frame.to_local(d.home_lon, d.home_lat)
            return float(x), float(y)
        if d.home_x_m is not None and d.home_y_m is not None:
            return float(d.home_x_m), float(d.home_y_m)
        return None

    @property
    def lkp_xy(self) -> tuple[float, float]:
        """The drift's last known position in grid metres (SPEC §12.1)."""
        dr = self.scenario.drift
        if dr.lkp_lon is not None and dr.lkp_lat is not None:
            frame = self.placement
            if frame is None:
                raise ConfigError("drift.lkp_lon", "needs the area on the Earth", dr.lkp_lon,
                                  "area.origin_lon / origin_lat or area.polygon_file")  # fmt: skip
            x, y = frame.to_local(dr.lkp_lon, dr.lkp_lat)
            return float(x), float(y)
        return float(dr.lkp_x_m or 0.0), float(dr.lkp_y_m or 0.0)

    @cached_property
    def drift(self) -> DriftSource | None:
        """Where a drift mission's sample paths come from (SPEC §12.1); None for static
        targets. Ensemble files are read here, once per scenario."""
        dr = self.scenario.drift
        if dr is None:
            return None
        if dr.ensemble_file is None:
            lkp = self.lkp_xy
            return DriftSource(drift_model(dr, lkp), members=tuple(drift_bank(dr, lkp)),
                               truth_model=drift_truth(dr, self.scenario.truth, lkp))  # fmt: skip
        from possearch.world.ensemble_file import read_ensemble

        key = "drift.ensemble_file"
        table, t0 = read_ensemble(dr.ensemble_file, key, self.placement, dr.lkp_time_s,
                                  dr.ensemble_t0)  # fmt: skip
        truth = None
        if dr.truth_file is not None:
            truth, _ = read_ensemble(dr.truth_file, "drift.truth_file", self.placement,
                                     dr.lkp_time_s, t0)  # fmt: skip
        return DriftSource(None, table, truth, file_key=key, file_path=dr.ensemble_file)

    def start_poses(self) -> NDArray[np.float64]:
        """Every drone's configured start ``(x_m, y_m, heading_rad)``, shape ``(N, 3)``."""
        d = self.scenario.drone
        if d.starts:
            return np.array([[x, y, math.radians(h)] for x, y, h in d.starts], dtype=np.float64)
        x, y = self.start_xy
        return world_targets.formation(
            self.grid, x, y, math.radians(d.start_heading_deg), d.count, d.formation
        )

    # -- files ------------------------------------------------------------------------------
    def _mask(self, path: str, key: str = "area.mask_file") -> NDArray[np.bool_]:
        arr = load_array(key, path)
        width, height = self.extent
        cell = self.scenario.area.cell_size_m
        ny, nx = round(height / cell), round(width / cell)
        if arr.shape != (ny, nx):
            raise ConfigError(
                key, f"shape {arr.shape} does not match the grid", path, f"({ny}, {nx})"
            )
        if arr.dtype.kind != "b" and not np.all((arr == 0) | (arr == 1)):
            raise ConfigError(key, "values other than 0 / 1 (True / False)", path, "a boolean mask")
        return arr.astype(bool)

    def _prior_file(self, path: str) -> Prior:
        key = "prior.file"
        arr = load_array(key, path).astype(np.float64)
        g = self.grid
        if arr.shape == (g.ny, g.nx):
            lo = hi = arr.reshape(-1)
        elif arr.shape == (2, g.ny, g.nx):
            lo, hi = arr[0].reshape(-1), arr[1].reshape(-1)
        else:
            raise ConfigError(
                key,
                f"shape {arr.shape} does not match the grid",
                path,
                f"({g.ny}, {g.nx}) or (2, {g.ny}, {g.nx})",
            )
        return check_prior_values(key, lo, hi, g, path)


def world(scenario: Any) -> World:
    """The :class:`World` of ``scenario``, built once per scenario object (kept on the
    object as a cache: a scenario pickles and compares without it)."""
    w = scenario.__dict__.get("_world")
    if w is None:
        w = World(scenario)
        object.__setattr__(scenario, "_world", w)  # a cache, not a field of the frozen record
    return w


def admissibility(scenario: Any) -> str:
    """The admissibility rule a mission flies (SPEC §11.3): ``planner.admissibility``, where
    ``auto`` (the default) is ``reachable`` wherever no-fly zones exist and ``spec`` (SPEC §5)
    elsewhere. (``spec`` with zones is refused when the scenario is checked.)"""
    rule = str(scenario.planner.admissibility)
    if rule == "auto":
        return "reachable" if world(scenario).airspace is not None else "spec"
    return rule


def load_array(key: str, path: str) -> NDArray:
    """A numeric ``.npy`` array (no pickles), or a one-line error naming ``key``."""
    try:
        regular_size(path, ARRAY_BYTES)
        with open(path, "rb") as fh:
            arr = np.load(fh, allow_pickle=False)
    except InputFileError as exc:
        expected = "an existing .npy file" if exc.problem == "file not found" else "a .npy file"
        raise ConfigError(key, exc.problem, path, expected) from None
    except (OSError, ValueError, EOFError) as exc:
        reason = " ".join(str(exc).split())[:120]
        raise ConfigError(key, f"not a readable .npy array ({reason})", path, "") from None
    if not isinstance(arr, np.ndarray) or arr.dtype.kind not in "biuf":
        raise ConfigError(key, "not a numeric array", path, "bool, integer or float values")
    return arr


def check_prior_values(
    key: str, lo: NDArray[np.float64], hi: NDArray[np.float64], g: Grid, path: str
) -> Prior:
    """Both bounds probabilities and ``lo <= hi`` at every cell, else a one-line error."""
    for name, v in (("value", lo), ("value", hi)):
        bad = ~np.isfinite(v) | (v < 0.0) | (v > 1.0)
        if bad.any():
            n = int(np.argmax(bad))
            raise ConfigError(
                key,
                f"probability outside [0, 1] at cell {n} (row {n // g.nx}, column {n % g.nx})",
                float(v[n]),
                f"0 <= {name} <= 1",
            )
    bad = lo > hi
    if bad.any():
        n = int(np.argmax(bad))
        raise ConfigError(
            key,
            f"lower prior above the upper at cell {n} (row {n // g.nx}, column {n % g.nx})",
            (float(lo[n]), float(hi[n])),
            "p_lo <= p_hi",
        )
    return np.array(lo), np.array(hi)
