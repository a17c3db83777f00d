"""Validated scenario configuration: frozen dataclasses, TOML in and out (SPEC §7).

Every field carries its rule in ``metadata``; :func:`from_dict` checks types, ranges and
unknown keys (suggesting the nearest valid one), and :meth:`Scenario.validate` checks the
rules that span fields (a band that holds the true curve, a start inside the area, an
admissible first action, targets that fit their regions, ...). Every failure is a
:class:`~possearch.errors.ConfigError` naming the dotted key and the value.

The numbers of the presets live in :mod:`possearch.presets`, not here.
"""

from __future__ import annotations

import dataclasses
import difflib
import math
import os
import tomllib
import types
import typing
import warnings
from dataclasses import dataclass, field
from functools import cached_property
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
import tomli_w
from numpy.typing import NDArray

from possearch.config.overrides import MAX_DEPTH, merge, sets_to_dict
from possearch.config.presets import preset_dict
from possearch.errors import ConfigError
from possearch.world import targets as world_targets
from possearch.world._tables import MAX_TABLE
from possearch.world.grid import Grid
from possearch.world.motion import ActionSet
from possearch.world.sensor import (
    BAND_FAMILIES,
    Band,
    Curve,
    GaussianCurve,
    SensorTruth,
    TableCurve,
    band_member,
    first_outside_band,
    gaussian_table_nodes,
    is_non_increasing,
)

if TYPE_CHECKING:
    from possearch.geo.area import GeoFrame

#: the largest map accepted: 2 maps x 8 bytes x 5e7 cells = 800 MB for the possibilistic state
MAX_CELLS = 50_000_000
#: the most scans one action may hold (scan_interval_s against the longest duration)
MAX_SCANS_PER_ACTION = 1_000
#: the largest sensing box (cells visited per scan and candidate action): 4e6 cells is about
#: 10 ms of compiled work per candidate, 0.2 s per decision step of 18 actions
MAX_BOX_CELLS = 4_000_000


def rule(
    *,
    ge: float | None = None,
    gt: float | None = None,
    le: float | None = None,
    lt: float | None = None,
    choices: tuple[str, ...] | None = None,
    nonempty: bool = False,
    help: str = "",
) -> dict[str, Any]:
    """Field metadata: the allowed values of a config key."""
    return {
        "ge": ge,
        "gt": gt,
        "le": le,
        "lt": lt,
        "choices": choices,
        "nonempty": nonempty,
        "help": help,
    }


@dataclass(frozen=True)
class AreaConfig:
    width_m: float | None = field(
        default=None, kw_only=True, metadata=rule(gt=0, help="east-west extent of S")
    )
    height_m: float | None = field(
        default=None, kw_only=True, metadata=rule(gt=0, help="north-south extent of S")
    )
    cell_size_m: float = field(metadata=rule(gt=0, help="side of a square cell"))
    mask_file: str | None = field(
        default=None,
        metadata=rule(help=".npy boolean (ny, nx) array of active cells, row 0 southern"),
    )
    polygon_file: str | None = field(
        default=None,
        metadata=rule(help="GeoJSON (Multi)Polygon in WGS84, holes allowed (SPEC §10.9)"),
    )
    epsg: int | None = field(
        default=None,
        metadata=rule(ge=1, help="projected CRS of a polygon area (default: its UTM zone)"),
    )


@dataclass(frozen=True)
class PriorConfig:
    lo: float = field(default=0.0, metadata=rule(ge=0.0, le=1.0, help="lower prior of presence"))
    hi: float = field(default=1.0, metadata=rule(ge=0.0, le=1.0, help="upper prior of presence"))
    file: str | None = field(
        default=None,
        metadata=rule(help=".npy prior per cell: (ny, nx) precise or (2, ny, nx) [lo, hi]"),
    )
    raster: str | None = field(
        default=None,
        metadata=rule(help="GeoTIFF prior (any CRS), averaged over each cell; nodata: inactive"),
    )
    raster_hi: str | None = field(
        default=None, metadata=rule(help="GeoTIFF upper prior: [raster, raster_hi] intervals")
    )


@dataclass(frozen=True)
class TargetsConfig:
    count: int = field(metadata=rule(ge=0, help="number of true targets"))
    placement: str = field(
        default="corners",
        metadata=rule(
            choices=("corners", "uniform"),
            help="corners: half in the NW and half in the SE corner square; uniform: anywhere",
        ),
    )
    corner_m: float = field(default=25000.0, metadata=rule(gt=0, help="side of a corner square"))


@dataclass(frozen=True)
class CurveConfig:
    kind: str = field(default="gaussian", metadata=rule(choices=("gaussian", "table")))
    mu_m: float | None = field(default=None, metadata=rule(help="eq. 18: range of 50 % Pd"))
    sigma_m: float | None = field(default=None, metadata=rule(gt=0, help="eq. 18: spread"))
    range_m: tuple[float, ...] = field(default=(), metadata=rule(ge=0, help="table ranges"))
    pd: tuple[float, ...] = field(default=(), metadata=rule(ge=0.0, le=1.0, help="table Pd values"))

    def curve(self) -> Curve:
        if self.kind == "gaussian":
            assert self.mu_m is not None and self.sigma_m is not None
            return GaussianCurve(self.mu_m, self.sigma_m)
        return TableCurve(self.range_m, self.pd)

    def check(self, key: str) -> None:
        if self.kind == "gaussian":
            for name in ("mu_m", "sigma_m"):
                if getattr(self, name) is None:
                    raise ConfigError(f"{key}.{name}", "missing", None, "a number (metres)")
            if self.range_m or self.pd:
                raise ConfigError(
                    f"{key}.range_m", "only for kind = 'table'", self.range_m, "no table"
                )
            return
        if self.mu_m is not None or self.sigma_m is not None:
            raise ConfigError(f"{key}.mu_m", "only for kind = 'gaussian'", self.mu_m, "absent")
        if len(self.range_m) < 2 or len(self.range_m) != len(self.pd):
            raise ConfigError(
                f"{key}.pd",
                "a table needs two or more points, as many Pd values as ranges",
                f"{len(self.range_m)} ranges, {len(self.pd)} values",
                "equal lengths >= 2",
            )
        if any(b <= a for a, b in zip(self.range_m, self.range_m[1:], strict=False)):
            raise ConfigError(f"{key}.range_m", "not increasing", self.range_m, "increasing")
        if any(b > a for a, b in zip(self.pd, self.pd[1:], strict=False)):
            raise ConfigError(
                f"{key}.pd", "Pd increases with range", self.pd, "non-increasing values"
            )


@dataclass(frozen=True)
class SensorConfig:
    max_range_m: float = field(
        metadata=rule(gt=0, le=1e8, help="instrumented range; nothing beyond")
    )
    false_alarm: float = field(metadata=rule(ge=0.0, le=1.0, help="true F per cell per scan"))
    sigma_range_m: float = field(metadata=rule(ge=0, help="range noise std"))
    sigma_bearing_deg: float = field(metadata=rule(ge=0, help="bearing noise std"))
    pd_true: CurveConfig = field(metadata=rule(help="true Pd curve (simulator only)"))
    pd_a: CurveConfig = field(metadata=rule(help="first curve spanning the Pd band"))
    pd_b: CurveConfig = field(metadata=rule(help="second curve spanning the Pd band"))
    false_alarm_lo: float | None = field(
        default=None,
        metadata=rule(ge=0.0, le=1.0, help="searcher's lower F (default: false_alarm)"),
    )
    false_alarm_hi: float | None = field(
        default=None,
        metadata=rule(ge=0.0, le=1.0, help="searcher's upper F (default: false_alarm)"),
    )
    band_position: float | None = field(
        default=None,
        metadata=rule(
            ge=0.0, le=1.0, help="true curve = member t of band_family (replaces pd_true)"
        ),
    )
    band_family: str = field(
        default="mixture",
        metadata=rule(
            choices=BAND_FAMILIES,
            help="mixture: (1-t) lo + t hi; parameters: eq. 18 with interpolated (mu, sigma)",
        ),
    )
    altitude_m: float = field(default=0.0, metadata=rule(ge=0, help="flight height"))
    detection_model: str = field(
        default="combined",
        metadata=rule(
            choices=("combined", "paper"), help="cell-level Pd: 1-(1-D)(1-F) or D (SPEC §2.4)"
        ),
    )

    @property
    def fa_interval(self) -> tuple[float, float]:
        lo = self.false_alarm if self.false_alarm_lo is None else self.false_alarm_lo
        hi = self.false_alarm if self.false_alarm_hi is None else self.false_alarm_hi
        return lo, hi

    @property
    def band(self) -> Band:
        return Band.from_pair(self.pd_a.curve(), self.pd_b.curve())

    def true_curve(self) -> Curve:
        """The simulator's curve: ``pd_true``, or member ``band_position`` of the band."""
        if self.band_position is None:
            return self.pd_true.curve()
        a, b = self.pd_a.curve(), self.pd_b.curve()
        return band_member(a, b, self.band_position, self.band_family, self.max_range_m)


@dataclass(frozen=True)
class DroneConfig:
    speed_mps: float = field(metadata=rule(gt=0, help="constant ground speed"))
    start_x_m: float | None = field(
        default=None, kw_only=True, metadata=rule(help="start position, east")
    )
    start_y_m: float | None = field(
        default=None, kw_only=True, metadata=rule(help="start position, north")
    )
    start_lon: float | None = field(
        default=None,
        kw_only=True,
        metadata=rule(ge=-180.0, le=180.0, help="start longitude (geographic areas)"),
    )
    start_lat: float | None = field(
        default=None,
        kw_only=True,
        metadata=rule(ge=-90.0, le=90.0, help="start latitude (geographic areas)"),
    )
    start_heading_deg: float = field(metadata=rule(help="counter-clockwise from east"))
    turn_rates_deg_s: tuple[float, ...] = field(
        metadata=rule(nonempty=True, help="turn rates of the action set, positive = left")
    )
    durations_s: tuple[float, ...] = field(
        metadata=rule(gt=0, nonempty=True, help="durations of the action set")
    )
    scan_interval_s: float = field(
        default=0.0, metadata=rule(ge=0, help="0: one scan at the end of each action")
    )
    start_jitter_m: float = field(default=0.0, metadata=rule(ge=0, help="start position std"))
    start_jitter_deg: float = field(default=0.0, metadata=rule(ge=0, help="start heading std"))
    count: int = field(default=1, metadata=rule(ge=1, le=64, help="drones in the fleet"))
    formation: str = field(
        default="line",
        metadata=rule(
            choices=("line", "spread"),
            help="line: along the edge nearest the start; spread: around the perimeter",
        ),
    )
    starts: tuple[tuple[float, ...], ...] = field(
        default=(), metadata=rule(help="explicit start poses [[x_m, y_m, heading_deg], ...]")
    )

    @property
    def n_drones(self) -> int:
        return len(self.starts) if self.starts else self.count

    @property
    def actions(self) -> ActionSet:
        return ActionSet(
            tuple(math.radians(w) for w in self.turn_rates_deg_s),
            tuple(float(d) for d in self.durations_s),
            float(self.scan_interval_s),
        )


@dataclass(frozen=True)
class FleetConfig:
    coordination: str = field(
        default="sequential",
        metadata=rule(
            choices=("sequential", "independent"),
            help="sequential: each drone plans on the shared map (SPEC §10.5); "
            "independent: on a map of its own scans only",
        ),
    )
    min_separation_m: float = field(
        default=0.0,
        metadata=rule(ge=0, le=1e7, help="no scan pose closer than this to another drone"),
    )


@dataclass(frozen=True)
class SearchConfig:
    zeta: float = field(
        metadata=rule(ge=0.0, le=1.0, help="hypothesised-report threshold (eq. 17)")
    )
    tau: float = field(metadata=rule(ge=0.0, le=1.0, help="estimate threshold (SPEC §6)"))
    max_steps: int = field(metadata=rule(ge=1, help="decision steps per mission"))
    stop_epsilon: float = field(
        default=0.0, metadata=rule(ge=0, help="stop when the gain falls below; 0 = off")
    )
    bayes_reward: str = field(
        default="exact", metadata=rule(choices=("exact", "single"), help="Bayes reward")
    )
    tie_tolerance: float = field(default=1e-9, metadata=rule(ge=0, help="relative tie band"))
    poss_reward: str = field(
        default="hypothesis",
        metadata=rule(
            choices=("hypothesis", "checking"),
            help="possibilistic reward: the paper's hypothesised report (eq. 17), or both "
            "outcomes weighted by their possibilities (docs/robust.md)",
        ),
    )
    profile_family: str = field(
        default="auto",
        metadata=rule(
            choices=("auto", "mixture", "parameters"),
            help="the curves possibilistic-profile/-shared assume span the band (SPEC §10.8); "
            "auto: parameters for two eq. 18 band curves, else mixture",
        ),
    )
    profile_points: int = field(
        default=21, metadata=rule(ge=2, le=201, help="band positions t = 0..1 profiled")
    )
    profile_fa_points: int = field(
        default=5, metadata=rule(ge=2, le=51, help="F values profiled when F is an interval")
    )
    poss_reward_by_method: dict[str, str] = field(
        default_factory=dict,
        metadata=rule(choices=("hypothesis", "checking"), help="per-method poss_reward"),
    )
    tau_by_method: dict[str, float] = field(
        default_factory=dict, metadata=rule(ge=0.0, le=1.0, help="per-method tau overrides")
    )


@dataclass(frozen=True)
class PlannerConfig:
    admissibility: str = field(
        default="spec",
        metadata=rule(
            choices=("spec", "reachable"),
            help="spec: end pose inside S (SPEC §5); reachable: and some reach_steps "
            "further actions stay inside (SPEC §10.7)",
        ),
    )
    reach_steps: int = field(
        default=3, metadata=rule(ge=1, le=5, help="look-ahead of the reachable rule")
    )
    discount: float = field(
        default=1.0, metadata=rule(gt=0.0, le=1.0, help="lookahead: gamma of sum gamma^j R_j")
    )
    depth: int = field(
        default=3, metadata=rule(ge=1, le=10, help="mcts: the longest action sequence in the tree")
    )
    iterations: int = field(
        default=1000, metadata=rule(ge=1, le=10_000_000, help="mcts: iterations per decision")
    )
    exploration: float = field(
        default=1.0 / math.sqrt(2.0),
        metadata=rule(ge=0.0, help="mcts: UCB1 constant on returns scaled to about 1"),
    )
    lane_heading_deg: float | None = field(
        default=None,
        metadata=rule(help="lawnmower lanes' direction (default: the longer side of S)"),
    )
    lane_spacing_m: float | None = field(
        default=None,
        metadata=rule(
            gt=0, help="lawnmower lane spacing (default: 2 x the lower curve's 50 % range)"
        ),
    )


@dataclass(frozen=True)
class OspaConfig:
    cutoff_m: float = field(metadata=rule(gt=0, help="OSPA cut-off c"))
    order: float = field(metadata=rule(ge=1, help="OSPA order p"))


@dataclass(frozen=True)
class Scenario:
    """A complete, validated search scenario (SPEC §7). Build with :func:`from_dict`."""

    area: AreaConfig
    targets: TargetsConfig
    sensor: SensorConfig
    drone: DroneConfig
    search: SearchConfig
    ospa: OspaConfig
    prior: PriorConfig = field(default_factory=PriorConfig)
    fleet: FleetConfig = field(default_factory=FleetConfig)
    planner: PlannerConfig = field(default_factory=PlannerConfig)
    name: str = field(default="custom", metadata=rule(help="scenario name"))
    description: str = field(default="", metadata=rule(help="free text"))

    # -- derived objects (built once per scenario) --------------------------------------
    @cached_property
    def geo(self) -> GeoFrame | None:
        """Where a polygon area lies on the Earth (SPEC §10.9); None for a rectangle."""
        a = self.area
        if a.polygon_file is None:
            return None
        from possearch.geo.area import load_area

        return load_area(a.polygon_file, float(a.cell_size_m), a.epsg, MAX_CELLS)

    @cached_property
    def raster_prior(self) -> tuple[NDArray[np.float64], NDArray[np.float64]] | None:
        """``(lo, hi)`` of a raster prior on the grid, ``(ny, nx)``, NaN where no data."""
        p = self.prior
        if p.raster is None:
            return None
        if self.geo is None:
            raise ConfigError(
                "prior.raster", "needs a geographic area", p.raster, "area.polygon_file"
            )
        from possearch.geo.raster import resample

        lo = resample("prior.raster", p.raster, self.geo)
        hi = lo if p.raster_hi is None else resample("prior.raster_hi", p.raster_hi, self.geo)
        return lo, hi

    @property
    def extent(self) -> tuple[float, float]:
        """``(width_m, height_m)`` of the grid (a polygon's: its box in whole cells)."""
        if self.geo is not None:
            return self.geo.nx * self.geo.cell_m, self.geo.ny * self.geo.cell_m
        a = self.area
        assert a.width_m is not None and a.height_m is not None
        return float(a.width_m), float(a.height_m)

    @cached_property
    def grid(self) -> Grid:
        a, geo = self.area, self.geo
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
            None if a.mask_file is None else _load_mask(a.mask_file, self),
        )

    @cached_property
    def true_curve(self) -> Curve:
        return self.sensor.true_curve()

    @cached_property
    def truth(self) -> SensorTruth:
        s = self.sensor
        return SensorTruth(
            self.true_curve,
            float(s.false_alarm),
            float(s.max_range_m),
            float(s.sigma_range_m),
            math.radians(s.sigma_bearing_deg),
            float(s.altitude_m),
        )

    @cached_property
    def prior_interval(self) -> tuple[NDArray[np.float64], NDArray[np.float64]] | None:
        """``(p_lo, p_hi)`` per cell (flat), or None for ignorance everywhere (SPEC §10.3)."""
        p = self.prior
        n = self.grid.n_cells
        if p.file is not None:
            return _load_prior(p.file, self)
        if self.raster_prior is not None:
            lo, hi = (np.nan_to_num(v, nan=0.0).reshape(-1) for v in self.raster_prior)
            key = "prior.raster" if self.raster_prior[0] is self.raster_prior[1] else "prior"
            return _check_prior_values(key, lo, hi, self.grid, p.raster or "")
        if p.lo == 0.0 and p.hi == 1.0:
            return None
        return np.full(n, float(p.lo)), np.full(n, float(p.hi))

    def start_poses(self) -> NDArray[np.float64]:
        """Every drone's configured start ``(x_m, y_m, heading_rad)``, shape ``(N, 3)``."""
        d = self.drone
        if d.starts:
            return np.array([[x, y, math.radians(h)] for x, y, h in d.starts], dtype=np.float64)
        x, y = self.start_xy
        return world_targets.formation(
            self.grid,
            x,
            y,
            math.radians(d.start_heading_deg),
            d.count,
            d.formation,
        )

    @property
    def start_xy(self) -> tuple[float, float]:
        """The configured start in grid metres (from ``start_lon`` / ``start_lat`` if given)."""
        d = self.drone
        if d.start_lon is not None and d.start_lat is not None and self.geo is not None:
            x, y = self.geo.to_local(d.start_lon, d.start_lat)
            return float(x), float(y)
        return float(d.start_x_m or 0.0), float(d.start_y_m or 0.0)

    # -- cross-field rules -------------------------------------------------------------
    def validate(self) -> Scenario:
        a, s, d, t = self.area, self.sensor, self.drone, self.targets
        self._check_area()
        width, height = self.extent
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
        for key in ("pd_true", "pd_a", "pd_b"):
            curve_cfg: CurveConfig = getattr(s, key)
            curve_cfg.check(f"sensor.{key}")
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
            at = is_non_increasing(curve_cfg.curve(), s.max_range_m)
            if at is not None:
                raise ConfigError(
                    f"sensor.{key}", f"Pd increases with range at {at:g} m", "", "non-increasing"
                )
        gaussian_band = (s.pd_a.kind, s.pd_b.kind) == ("gaussian",) * 2
        for key, family in (("sensor.band_family", s.band_family),
                            ("search.profile_family", self.search.profile_family)):  # fmt: skip
            if family == "parameters" and not gaussian_band:
                raise ConfigError(
                    key,
                    "needs both band curves of kind 'gaussian' (it interpolates mu and sigma)",
                    family,
                    "'mixture', or gaussian pd_a and pd_b",
                )
        true_key = "sensor.pd_true" if s.band_position is None else "sensor.band_position"
        true = s.true_curve()
        out = first_outside_band(true, s.band, s.max_range_m)
        if out is not None:
            dd = np.array([out])
            raise ConfigError(
                true_key,
                f"true curve leaves the band [min(pd_a, pd_b), max(pd_a, pd_b)] at {out:g} m",
                float(true(dd)[0]),
                f"within [{float(s.band.lo(dd)[0]):.6g}, {float(s.band.hi(dd)[0]):.6g}]",
            )
        tail = float(true(np.array([s.max_range_m]))[0])
        if tail > 0.01:
            warnings.warn(
                f"the true curve ({true_key}) is {tail:.3g} at max_range_m = {s.max_range_m:g}: "
                "the range cut shapes the results (SPEC §2.2)",
                UserWarning,
                stacklevel=2,
            )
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
        self._check_prior()
        g = self.grid
        if g.n_active == 0:
            if self.raster_prior is not None:
                raise ConfigError(
                    "prior.raster", "no data over any cell of the area", self.prior.raster,
                    "a raster that covers the polygon",
                )  # fmt: skip
            raise ConfigError(
                "area.mask_file", "no active cell", self.area.mask_file, "at least one True cell"
            )
        self._check_starts(g, d)
        self._check_targets(g, t)
        return self

    def _check_area(self) -> None:
        a, d = self.area, self.drone
        if a.polygon_file is not None:
            for key in ("width_m", "height_m", "mask_file"):
                if getattr(a, key) is not None:
                    raise ConfigError(
                        f"area.{key}", "given with area.polygon_file", getattr(a, key),
                        "leave it out: the polygon sets the grid",
                    )  # fmt: skip
            self.geo  # noqa: B018 - reads and checks the polygon
        else:
            if a.epsg is not None:
                raise ConfigError("area.epsg", "only with area.polygon_file", a.epsg, "absent")
            for key in ("width_m", "height_m"):
                if getattr(a, key) is None:
                    raise ConfigError(
                        f"area.{key}", "missing", None, "metres (or area.polygon_file)"
                    )
        lon, lat = d.start_lon, d.start_lat
        if (lon is None) != (lat is None):
            key = "drone.start_lat" if lat is None else "drone.start_lon"
            raise ConfigError(key, "missing", None, "both start_lon and start_lat")
        if lon is not None:
            if self.geo is None:
                raise ConfigError(
                    "drone.start_lon", "needs a geographic area", lon, "area.polygon_file"
                )
            if d.start_x_m is not None or d.start_y_m is not None:
                raise ConfigError(
                    "drone.start_x_m", "given with drone.start_lon", d.start_x_m, "one of them"
                )
            x, y = self.start_xy
            if not self.geo.contains(x, y):
                raise ConfigError(
                    "drone.start_lon",
                    "start outside the area polygon",
                    (lon, lat),
                    "a longitude, latitude inside area.polygon_file",
                )
        elif not d.starts and (d.start_x_m is None or d.start_y_m is None):
            key = "drone.start_x_m" if d.start_x_m is None else "drone.start_y_m"
            raise ConfigError(key, "missing", None, "metres (or drone.start_lon / start_lat)")
        p = self.prior
        if p.raster_hi is not None and p.raster is None:
            raise ConfigError("prior.raster_hi", "without prior.raster", p.raster_hi, "both")
        if p.raster is not None and (p.file is not None or (p.lo, p.hi) != (0.0, 1.0)):
            raise ConfigError(
                "prior.raster", "given with prior.file or prior.lo / hi", p.raster, "one prior"
            )

    def _check_starts(self, g: Grid, d: DroneConfig) -> None:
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
        poses = self.start_poses()
        for i, (x, y, th) in enumerate(poses):
            where = f"{key}[{i}]" if d.starts else key
            if not bool(g.contains(np.array(x), np.array(y))):
                raise ConfigError(
                    where,
                    "start outside the area",
                    (float(x), float(y)),
                    f"0 <= x <= {g.width_m:g}, 0 <= y <= {g.height_m:g}",
                )
            ex, ey, _ = d.actions.end_poses(float(x), float(y), float(th), d.speed_mps)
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

    def _check_prior(self) -> None:
        p = self.prior
        if p.file is not None:
            if (p.lo, p.hi) != (0.0, 1.0):
                raise ConfigError("prior.file", "given with prior.lo / prior.hi", p.file, "one")
            self.prior_interval  # noqa: B018 - loads and validates the file
        elif p.raster is not None:
            self.prior_interval  # noqa: B018 - resamples and validates the raster(s)
        elif p.lo > p.hi:
            raise ConfigError("prior.lo", "above prior.hi", p.lo, f"<= {p.hi:g}")

    @staticmethod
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

    # -- TOML --------------------------------------------------------------------------
    def to_dict(self) -> dict[str, Any]:
        return _to_plain(self)

    def to_toml(self) -> str:
        return tomli_w.dumps(self.to_dict())

    def replace(self, **sections: Any) -> Scenario:
        """A copy with whole sections or top-level fields replaced, validated again."""
        return dataclasses.replace(self, **sections).validate()


def _suggest(name: str, options: typing.Iterable[str]) -> str:
    close = difflib.get_close_matches(name, list(options), n=1)
    return f"; did you mean {close[0]!r}?" if close else ""


def _to_plain(obj: Any) -> Any:
    if dataclasses.is_dataclass(obj) and not isinstance(obj, type):
        out: dict[str, Any] = {}
        for f in dataclasses.fields(obj):
            v = _to_plain(getattr(obj, f.name))
            if v is None or v == ():
                continue
            out[f.name] = v
        return out
    if isinstance(obj, tuple):
        return [_to_plain(v) for v in obj]
    if isinstance(obj, dict):
        return {k: _to_plain(v) for k, v in obj.items()}
    return obj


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


def _build(cls: type, data: Any, prefix: str) -> Any:
    """Build dataclass ``cls`` from a plain mapping, checking every key (no coercion)."""
    if not isinstance(data, dict):
        raise ConfigError(prefix or "config", "wrong type", data, "a table")
    hints = typing.get_type_hints(cls)
    fields = {f.name: f for f in dataclasses.fields(cls)}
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


def _convert(key: str, value: Any, tp: Any, meta: dict[str, Any]) -> Any:
    origin = typing.get_origin(tp)
    if isinstance(tp, type) and dataclasses.is_dataclass(tp):
        return _build(tp, value, key)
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


def from_dict(
    data: dict[str, Any],
    overrides: dict[str, Any] | None = None,
    base_dir: str | Path | None = None,
) -> Scenario:
    """Build and validate a :class:`Scenario` from plain data (e.g. parsed TOML).

    A top-level ``preset = "NAME"`` starts from that preset and overrides it key by key;
    ``overrides`` (from ``--set``) come last. Relative file names (``area.mask_file``,
    ``prior.file``) are resolved against ``base_dir`` (default: the working directory).
    """
    _check_depth(data, "config", 0)
    data = dict(data)
    base = data.pop("preset", None)
    own = merge(data, overrides) if overrides else data
    if base is not None:
        if not isinstance(base, str):
            raise ConfigError("preset", "wrong type", base, "a preset name")
        data = _geographic_replaces(merge(preset_dict(base), data), own)
    if overrides:
        data = merge(data, overrides)
    data = _resolve_files(data, Path(base_dir) if base_dir is not None else Path.cwd())
    return _build(Scenario, data, "").validate()


#: keys a geographic config sets, and the preset keys they replace (not merge with)
_REPLACES = {
    ("area", "polygon_file"): ("width_m", "height_m", "mask_file"),
    ("drone", "start_lon"): ("start_x_m", "start_y_m"),
}


def _geographic_replaces(merged: dict[str, Any], own: dict[str, Any]) -> dict[str, Any]:
    """A polygon (or a lon/lat start) on top of a preset drops the preset's rectangle (or
    metre start) unless the config itself also gives those keys (which is then refused)."""
    for (section, key), dropped in _REPLACES.items():
        mine = own.get(section)
        if isinstance(mine, dict) and key in mine and isinstance(merged.get(section), dict):
            table = dict(merged[section])
            for k in dropped:
                if k not in mine:
                    table.pop(k, None)
            merged = {**merged, section: table}
    return merged


def load_preset(name: str) -> Scenario:
    return from_dict(preset_dict(name))


def load_config(
    preset: str | None = None,
    path: str | Path | None = None,
    sets: typing.Sequence[str] = (),
    overrides: dict[str, Any] | None = None,
) -> Scenario:
    """The scenario of a preset (default ``paper``) or a TOML file, with ``--set`` overrides
    and then ``overrides`` (a nested table, e.g. one point of a sweep)."""
    over = merge(sets_to_dict(sets), overrides or {})
    if path is not None:
        p = Path(path)
        return loads_toml(_read(p), str(p), over, p.resolve().parent)
    return from_dict({"preset": preset or "paper"}, over)


def _check_depth(value: Any, key: str, depth: int) -> None:
    if depth > MAX_DEPTH:
        raise ConfigError(key, f"nested deeper than {MAX_DEPTH} levels", "...", "a flat config")
    if isinstance(value, dict):
        for k, v in value.items():
            _check_depth(v, f"{key}.{k}" if depth else str(k), depth + 1)
    elif isinstance(value, list):
        for v in value:
            _check_depth(v, key, depth + 1)


_FILE_KEYS = (
    ("area", "mask_file"),
    ("area", "polygon_file"),
    ("prior", "file"),
    ("prior", "raster"),
    ("prior", "raster_hi"),
)


def _resolve_files(data: dict[str, Any], base: Path) -> dict[str, Any]:
    for section, key in _FILE_KEYS:
        table = data.get(section)
        if isinstance(table, dict) and isinstance(table.get(key), str):
            value = table[key]
            if value and not os.path.isabs(value):
                data = merge(data, {section: {key: str((base / value).resolve())}})
    return data


def _load_array(key: str, path: str) -> NDArray:
    try:
        with open(path, "rb") as fh:
            arr = np.load(fh, allow_pickle=False)
    except FileNotFoundError:
        raise ConfigError(key, "file not found", path, "an existing .npy file") from None
    except (OSError, ValueError, EOFError) as exc:
        reason = " ".join(str(exc).split())[:120]
        raise ConfigError(key, f"not a readable .npy array ({reason})", path, "") from None
    if not isinstance(arr, np.ndarray) or arr.dtype.kind not in "biuf":
        raise ConfigError(key, "not a numeric array", path, "bool, integer or float values")
    return arr


def _load_mask(path: str, sc: Scenario) -> NDArray[np.bool_]:
    key = "area.mask_file"
    arr = _load_array(key, path)
    width, height = sc.extent
    ny = round(height / sc.area.cell_size_m)
    nx = round(width / sc.area.cell_size_m)
    if arr.shape != (ny, nx):
        raise ConfigError(key, f"shape {arr.shape} does not match the grid", path, f"({ny}, {nx})")
    if arr.dtype.kind != "b" and not np.all((arr == 0) | (arr == 1)):
        raise ConfigError(key, "values other than 0 / 1 (True / False)", path, "a boolean mask")
    return arr.astype(bool)


def _load_prior(path: str, sc: Scenario) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    key = "prior.file"
    arr = _load_array(key, path).astype(np.float64)
    g = sc.grid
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
    return _check_prior_values(key, lo, hi, g, path)


def _check_prior_values(
    key: str, lo: NDArray[np.float64], hi: NDArray[np.float64], g: Grid, path: str
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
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


def _read(p: Path) -> str:
    try:
        return p.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise ConfigError("--config", "file not found", str(p), "an existing TOML file") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise ConfigError(
            "--config", f"cannot read file: {exc}", str(p), "a readable UTF-8 file"
        ) from None


def load_toml(path: str | Path) -> Scenario:
    """Read a scenario from a TOML file (a full config, or ``preset = ...`` plus overrides)."""
    return load_config(path=path)


def loads_toml(
    text: str,
    source: str = "<string>",
    overrides: dict[str, Any] | None = None,
    base_dir: str | Path | None = None,
) -> Scenario:
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(source, f"not valid TOML: {exc}", None, "") from None
    except RecursionError:
        raise ConfigError(source, "nested too deeply", None, "a flat config") from None
    return from_dict(data, overrides, base_dir)
