"""The scenario's schema: frozen dataclasses, each field's rule in its metadata (SPEC §7).

Schema only (STYLE 19): the values a user gives, their types and their allowed ranges.
:mod:`possearch.config.validate` checks them (field by field from the metadata, then the
rules that span fields), :mod:`possearch.config.load` reads presets, TOML files, overrides
and files, and :mod:`possearch.world.build` builds the world they describe (grid, truth,
starts, priors). The numbers of the presets live in :mod:`possearch.config.presets`.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field
from typing import Any

import tomli_w

from possearch.world.sensor import BAND_FAMILIES

#: the most scans one action may hold (scan_interval_s against the longest duration)
MAX_SCANS_PER_ACTION = 1_000
#: the largest sensing box (cells visited per scan and candidate action): 4e6 cells is about
#: 10 ms of compiled work per candidate, 0.2 s per decision step of 18 actions
MAX_BOX_CELLS = 4_000_000


#: the most decision steps of a mission (search.max_steps, --steps): 100 000 steps of the
#: paper's actions are 70 days of flight; the bound is checked before any work
MAX_STEPS = 100_000
#: the most waypoints of one drone's flight plan: MAVLink's mission count is 16 bits
MAX_WAYPOINTS = 65_535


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
    no_fly_file: str | None = field(
        default=None,
        metadata=rule(
            help="no-fly zones: GeoJSON polygons in WGS84, or a .npy (ny, nx) mask, True = no-fly"
        ),
    )
    origin_lon: float | None = field(
        default=None,
        metadata=rule(ge=-180.0, le=180.0, help="a rectangle's south-west corner on the Earth"),
    )
    origin_lat: float | None = field(
        default=None,
        metadata=rule(ge=-80.0, le=84.0, help="(its UTM zone's axes are x and y; SPEC §11.3)"),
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
    searched_file: str | None = field(
        default=None,
        metadata=rule(help="earlier searches: GPX tracks or GeoJSON lines / points (WGS84)"),
    )
    searched_spacing_m: float | None = field(
        default=None, metadata=rule(gt=0, help="an earlier track scanned every this many metres")
    )
    searched_spacing_s: float | None = field(
        default=None, metadata=rule(gt=0, help="... or every this many seconds at searched_speed")
    )
    searched_speed_mps: float | None = field(
        default=None, metadata=rule(gt=0, help="the earlier search's speed (default: drone's)")
    )
    searched_altitude_m: float | None = field(
        default=None, metadata=rule(ge=0, help="its altitude (default: sensor.altitude_m)")
    )
    searched_range_factor: float = field(
        default=1.0,
        metadata=rule(gt=0, le=10, help="its sensor: this one's, scaled in range by this"),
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
    endurance_s: float | None = field(
        default=None, metadata=rule(gt=0, help="flight time available (default: unlimited)")
    )
    reserve_s: float = field(
        default=0.0, metadata=rule(ge=0, help="flight time kept in reserve at the return home")
    )
    home_x_m: float | None = field(default=None, metadata=rule(help="home, east (default: start)"))
    home_y_m: float | None = field(default=None, metadata=rule(help="home, north"))
    home_lon: float | None = field(
        default=None, metadata=rule(ge=-180.0, le=180.0, help="home longitude (area on Earth)")
    )
    home_lat: float | None = field(
        default=None, metadata=rule(ge=-90.0, le=90.0, help="home latitude")
    )

    @property
    def n_drones(self) -> int:
        return len(self.starts) if self.starts else self.count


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
    max_steps: int = field(metadata=rule(ge=1, le=MAX_STEPS, help="decision steps per mission"))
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
        default="auto",
        metadata=rule(
            choices=("auto", "spec", "reachable"),
            help="spec: end pose inside S (SPEC §5); reachable: and some reach_steps "
            "further actions stay inside (SPEC §10.7); auto: reachable where no-fly zones "
            "exist, else spec (SPEC §11.3)",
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
    stay_over_active: bool = field(
        default=False,
        metadata=rule(help="inactive cells are no-fly zones as well (SPEC §11.3)"),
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
    transit_below: float = field(
        default=1e-4,
        metadata=rule(
            ge=0,
            le=1,
            help="drift: transit to the ensemble when the best expected detections "
            "are below this x the unlocated mass (SPEC §12.5)",
        ),
    )


@dataclass(frozen=True)
class PlanConfig:
    altitude_m: float | None = field(
        default=None,
        metadata=rule(
            gt=0,
            le=1e5,
            help="waypoint altitude above home (default: sensor.altitude_m if positive, else 100)",
        ),
    )
    max_chord_error_m: float = field(
        default=25.0,
        metadata=rule(ge=0.1, le=1e6, help="largest distance of a waypoint leg from its arc"),
    )
    firmware: str = field(
        default="generic",
        metadata=rule(choices=("generic", "ardupilot", "px4"), help="the plan's firmwareType"),
    )
    vehicle: str = field(
        default="fixed-wing",
        metadata=rule(choices=("fixed-wing", "multirotor"), help="the plan's vehicleType"),
    )


@dataclass(frozen=True)
class DriftConfig:
    """A search object that drifts (SPEC §12.1); absent: the targets stand still."""

    category: str = field(
        default="piw",
        metadata=rule(
            choices=("piw", "life-raft-db", "life-raft-nb", "none"),
            help="leeway category (OpenDrift's OBJECTPROP: PIW-1, LIFE-RAFT-DB-10, "
            "LIFE-RAFT-NB-1; none: current only)",
        ),
    )
    lkp_x_m: float | None = field(default=None, metadata=rule(help="last known position, east"))
    lkp_y_m: float | None = field(default=None, metadata=rule(help="last known position, north"))
    lkp_lon: float | None = field(
        default=None, metadata=rule(ge=-180, le=180, help="last known position, longitude")
    )
    lkp_lat: float | None = field(
        default=None, metadata=rule(ge=-90, le=90, help="last known position, latitude")
    )
    lkp_sd_m: float = field(default=0.0, metadata=rule(ge=0, le=1e6, help="std of x0 per axis"))
    lkp_time_s: float = field(
        default=0.0, metadata=rule(le=0, ge=-30 * 86400.0, help="time of the LKP (s, <= 0)")
    )
    current_ms: tuple[float, ...] = field(
        default=(0.0, 0.0), metadata=rule(ge=-10, le=10, help="current [east, north], m/s")
    )
    current_sd_ms: float = field(
        default=0.0, metadata=rule(ge=0, le=10, help="std of the current per component, m/s")
    )
    wind_ms: float = field(default=0.0, metadata=rule(ge=0, le=60, help="wind speed U, m/s"))
    wind_to_deg: float = field(
        default=0.0,
        metadata=rule(ge=-360, le=360, help="direction the wind blows towards, clockwise from N"),
    )
    leeway_sd_ms: float | None = field(
        default=None,
        metadata=rule(ge=0, le=10, help="leeway perturbation std (default: the category's)"),
    )
    jibe_per_h: float = field(
        default=0.04, metadata=rule(ge=0, lt=1, help="probability of a jibe per hour")
    )
    diffusivity_m2s: float = field(
        default=0.0, metadata=rule(ge=0, le=1e4, help="random-walk diffusivity, m^2/s")
    )
    diffusion_dt_s: float = field(
        default=600.0, metadata=rule(gt=0, le=86400, help="node spacing of the random walk")
    )
    downwind_slope: float | None = field(
        default=None,
        metadata=rule(
            ge=-100, le=100, help="downwind leeway slope, % of U (default: the category's)"
        ),
    )
    crosswind_slope: float | None = field(
        default=None,
        metadata=rule(
            ge=0, le=100, help="crosswind leeway slope magnitude, % of U (default: the category's)"
        ),
    )
    # the drift box of possibilistic-drift and bayes-drift-mixture (SPEC §12.4): each pair
    # given spans one dimension of the box; its members are its corners and its centre
    current_lo_ms: tuple[float, ...] = field(
        default=(), metadata=rule(ge=-10, le=10, help="box: lowest current [east, north]")
    )
    current_hi_ms: tuple[float, ...] = field(
        default=(), metadata=rule(ge=-10, le=10, help="box: highest current [east, north]")
    )
    downwind_slope_lo: float | None = field(
        default=None, metadata=rule(ge=-100, le=100, help="box: lowest downwind slope, %")
    )
    downwind_slope_hi: float | None = field(
        default=None, metadata=rule(ge=-100, le=100, help="box: highest downwind slope, %")
    )
    crosswind_slope_lo: float | None = field(
        default=None, metadata=rule(ge=0, le=100, help="box: lowest crosswind slope, %")
    )
    crosswind_slope_hi: float | None = field(
        default=None, metadata=rule(ge=0, le=100, help="box: highest crosswind slope, %")
    )
    wind_lo_ms: float | None = field(
        default=None, metadata=rule(ge=0, le=60, help="box: lowest wind speed, m/s")
    )
    wind_hi_ms: float | None = field(
        default=None, metadata=rule(ge=0, le=60, help="box: highest wind speed, m/s")
    )
    wind_to_lo_deg: float | None = field(
        default=None, metadata=rule(ge=-360, le=360, help="box: lowest wind direction (to)")
    )
    wind_to_hi_deg: float | None = field(
        default=None, metadata=rule(ge=-360, le=360, help="box: highest wind direction (to)")
    )
    particles: int = field(
        default=5000, metadata=rule(ge=1, le=10_000_000, help="the belief's sample paths")
    )
    resample_below: float = field(
        default=0.5, metadata=rule(ge=0, le=1, help="resample when ESS < this x particles")
    )
    reward: str = field(
        default="detections",
        metadata=rule(
            choices=("detections", "entropy"),
            help="expected detections of the scan, or the expected entropy decrease (SPEC §12.5)",
        ),
    )
    bound_every: int = field(
        default=100,
        metadata=rule(
            ge=0,
            le=MAX_STEPS,
            help="the moving-object bound every this many steps "
            "and at the last (0: never; SPEC §12.6)",
        ),
    )
    poss_reward: str = field(
        default="detection",
        metadata=rule(
            choices=("detection", "epistemic"),
            help="possibilistic-drift: the best member's pi-weighted lower detection "
            "probability, or SPEC §4.3's epistemic reward on the cell maps (SPEC §12.4)",
        ),
    )
    ensemble_file: str | None = field(
        default=None, metadata=rule(help="CF trajectory netCDF (OpenDrift) instead of the model")
    )
    ensemble_t0: float | None = field(
        default=None,
        metadata=rule(help="the file's time (s since its epoch) at the mission start"),
    )
    truth_file: str | None = field(
        default=None, metadata=rule(help="an independent ensemble file for the truth")
    )


@dataclass(frozen=True)
class TruthDriftConfig:
    """How the truth's drift differs from the belief's nominal one (SPEC §12.4's wrong-drift
    regimes): each key given replaces the ``[drift]`` value for the truth alone."""

    category: str | None = field(
        default=None,
        metadata=rule(
            choices=("piw", "life-raft-db", "life-raft-nb", "none"),
            help="the truth's leeway category",
        ),
    )
    current_ms: tuple[float, ...] = field(
        default=(), metadata=rule(ge=-10, le=10, help="the truth's current [east, north]")
    )
    current_sd_ms: float | None = field(default=None, metadata=rule(ge=0, le=10))
    wind_ms: float | None = field(default=None, metadata=rule(ge=0, le=60))
    wind_to_deg: float | None = field(default=None, metadata=rule(ge=-360, le=360))
    downwind_slope: float | None = field(default=None, metadata=rule(ge=-100, le=100))
    crosswind_slope: float | None = field(default=None, metadata=rule(ge=0, le=100))
    leeway_sd_ms: float | None = field(default=None, metadata=rule(ge=0, le=10))
    jibe_per_h: float | None = field(default=None, metadata=rule(ge=0, lt=1))


@dataclass(frozen=True)
class TruthConfig:
    """The truth where it differs from what the searcher believes (SPEC §12.4)."""

    drift: TruthDriftConfig = field(default_factory=TruthDriftConfig)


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
    plan: PlanConfig = field(default_factory=PlanConfig)
    drift: DriftConfig | None = None
    truth: TruthConfig | None = None
    name: str = field(default="custom", metadata=rule(help="scenario name"))
    description: str = field(default="", metadata=rule(help="free text"))

    def __getstate__(self) -> dict[str, Any]:
        # the world built from it (possearch.world.build.world) is a cache, not state
        return {k: v for k, v in self.__dict__.items() if k != "_world"}

    # -- TOML --------------------------------------------------------------------------
    def to_dict(self) -> dict[str, Any]:
        return _to_plain(self)

    def to_toml(self) -> str:
        """``tomli_w.dumps(self.to_dict())``, assembled from each section's TOML (cached per
        section: a sweep's 10 000 points share all but a section or two; tested equal)."""
        scalars: dict[str, Any] = {}
        tables: list[str] = []
        for f in dataclasses.fields(self):
            v = getattr(self, f.name)
            if dataclasses.is_dataclass(v):
                tables.append(_section_toml(f.name, v))
            else:
                plain = _to_plain(v)
                if plain is not None and plain != ():
                    scalars[f.name] = plain
        return "\n".join(([tomli_w.dumps(scalars)] if scalars else []) + tables)


_SECTION_TOML: dict[tuple[str, Any], str] = {}


def _section_toml(name: str, section: Any) -> str:
    try:
        key = (name, section)
        hash(key)
    except TypeError:  # a section holding a dict (per-method tables): not cached
        return tomli_w.dumps({name: _to_plain(section)})
    if key not in _SECTION_TOML:
        if len(_SECTION_TOML) > 4096:
            _SECTION_TOML.clear()
        _SECTION_TOML[key] = tomli_w.dumps({name: _to_plain(section)})
    return _SECTION_TOML[key]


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
