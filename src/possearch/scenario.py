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
import tomllib
import types
import typing
import warnings
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import tomli_w

from possearch.errors import ConfigError
from possearch.grid import Grid
from possearch.motion import ActionSet
from possearch.sensor import (
    Band,
    Curve,
    GaussianCurve,
    SensorTruth,
    TableCurve,
    first_outside_band,
    is_non_increasing,
)

#: the largest map accepted: 2 maps x 8 bytes x 5e7 cells = 800 MB for the possibilistic state
MAX_CELLS = 50_000_000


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
    width_m: float = field(metadata=rule(gt=0, help="east-west extent of S"))
    height_m: float = field(metadata=rule(gt=0, help="north-south extent of S"))
    cell_size_m: float = field(metadata=rule(gt=0, help="side of a square cell"))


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


@dataclass(frozen=True)
class DroneConfig:
    speed_mps: float = field(metadata=rule(gt=0, help="constant ground speed"))
    start_x_m: float = field(metadata=rule(help="start position, east"))
    start_y_m: float = field(metadata=rule(help="start position, north"))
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

    @property
    def actions(self) -> ActionSet:
        return ActionSet(
            tuple(math.radians(w) for w in self.turn_rates_deg_s),
            tuple(float(d) for d in self.durations_s),
            float(self.scan_interval_s),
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
    tau_by_method: dict[str, float] = field(
        default_factory=dict, metadata=rule(ge=0.0, le=1.0, help="per-method tau overrides")
    )

    def tau_for(self, method: str) -> float:
        return self.tau_by_method.get(method, self.tau)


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
    name: str = field(default="custom", metadata=rule(help="scenario name"))
    description: str = field(default="", metadata=rule(help="free text"))

    # -- derived objects ---------------------------------------------------------------
    @property
    def grid(self) -> Grid:
        return Grid(
            round(self.area.width_m / self.area.cell_size_m),
            round(self.area.height_m / self.area.cell_size_m),
            float(self.area.cell_size_m),
        )

    @property
    def truth(self) -> SensorTruth:
        s = self.sensor
        return SensorTruth(
            s.pd_true.curve(),
            float(s.false_alarm),
            float(s.max_range_m),
            float(s.sigma_range_m),
            math.radians(s.sigma_bearing_deg),
            float(s.altitude_m),
        )

    # -- cross-field rules -------------------------------------------------------------
    def validate(self) -> Scenario:
        a, s, d, t = self.area, self.sensor, self.drone, self.targets
        for key, extent in (("width_m", a.width_m), ("height_m", a.height_m)):
            n = extent / a.cell_size_m
            if abs(n - round(n)) > 1e-9 * max(1.0, n) or round(n) < 1:
                raise ConfigError(
                    f"area.{key}",
                    "not a whole number of cells",
                    extent,
                    f"a positive multiple of area.cell_size_m = {a.cell_size_m:g}",
                )
        n_cells = round(a.width_m / a.cell_size_m) * round(a.height_m / a.cell_size_m)
        if n_cells > MAX_CELLS:
            raise ConfigError(
                "area.cell_size_m",
                f"too many cells ({n_cells:.3g}): the maps would not fit in memory",
                a.cell_size_m,
                f"at most {MAX_CELLS:.0e} cells (larger cells or a smaller area)",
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
            at = is_non_increasing(curve_cfg.curve(), s.max_range_m)
            if at is not None:
                raise ConfigError(
                    f"sensor.{key}", f"Pd increases with range at {at:g} m", "", "non-increasing"
                )
        out = first_outside_band(s.pd_true.curve(), s.band, s.max_range_m)
        if out is not None:
            dd = np.array([out])
            raise ConfigError(
                "sensor.pd_true",
                f"true curve leaves the band [min(pd_a, pd_b), max(pd_a, pd_b)] at {out:g} m",
                float(s.pd_true.curve()(dd)[0]),
                f"within [{float(s.band.lo(dd)[0]):.6g}, {float(s.band.hi(dd)[0]):.6g}]",
            )
        tail = float(s.pd_true.curve()(np.array([s.max_range_m]))[0])
        if tail > 0.01:
            warnings.warn(
                f"sensor.pd_true is {tail:.3g} at max_range_m = {s.max_range_m:g}: "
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
        g = self.grid
        if not bool(g.contains(np.array(d.start_x_m), np.array(d.start_y_m))):
            raise ConfigError(
                "drone.start_x_m",
                "start outside the area",
                (d.start_x_m, d.start_y_m),
                f"0 <= x <= {g.width_m:g}, 0 <= y <= {g.height_m:g}",
            )
        ex, ey, _ = d.actions.end_poses(
            d.start_x_m, d.start_y_m, math.radians(d.start_heading_deg), d.speed_mps
        )
        if not np.any(g.contains(ex, ey)):
            raise ConfigError(
                "drone.start_heading_deg",
                "no admissible first action: every action leaves the area",
                d.start_heading_deg,
                "a heading and start from which some action ends inside S",
            )
        self._check_targets(g, t)
        unknown = set(self.search.tau_by_method) - set(_known_methods())
        if unknown:
            name = sorted(unknown)[0]
            raise ConfigError(
                f"search.tau_by_method.{name}",
                "unknown method" + _suggest(name, _known_methods()),
                name,
                "one of " + ", ".join(_known_methods()),
            )
        return self

    @staticmethod
    def _check_targets(g: Grid, t: TargetsConfig) -> None:
        if t.placement == "uniform":
            if t.count > g.n_cells:
                raise ConfigError(
                    "targets.count", "more targets than cells", t.count, f"<= {g.n_cells}"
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
        if math.ceil(t.count / 2) > k * k:
            raise ConfigError(
                "targets.count",
                "too many targets for the corner squares (one per cell)",
                t.count,
                f"<= {2 * k * k}",
            )

    # -- TOML --------------------------------------------------------------------------
    def to_dict(self) -> dict[str, Any]:
        return _to_plain(self)

    def to_toml(self) -> str:
        return tomli_w.dumps(self.to_dict())

    def replace(self, **sections: Any) -> Scenario:
        """A copy with whole sections or top-level fields replaced, validated again."""
        return dataclasses.replace(self, **sections).validate()


def _known_methods() -> list[str]:
    from possearch.methods import method_names

    return method_names()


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


def _type_name(tp: Any) -> str:
    return {float: "a number", int: "a whole number", str: "a string", bool: "true or false"}.get(
        tp, str(tp)
    )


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
        return tuple(_check_scalar(f"{key}[{i}]", v, elem, meta) for i, v in enumerate(value))
    if origin is dict:
        if not isinstance(value, dict):
            raise ConfigError(key, "wrong type", value, "a table")
        elem = typing.get_args(tp)[1]
        return {str(k): _check_scalar(f"{key}.{k}", v, elem, meta) for k, v in value.items()}
    return _check_scalar(key, value, tp, meta)


def from_dict(data: dict[str, Any]) -> Scenario:
    """Build and validate a :class:`Scenario` from plain data (e.g. parsed TOML).

    A top-level ``preset = "NAME"`` starts from that preset and overrides it key by key.
    """
    from possearch.presets import preset_dict

    data = dict(data)
    base = data.pop("preset", None)
    if base is not None:
        if not isinstance(base, str):
            raise ConfigError("preset", "wrong type", base, "a preset name")
        data = _merge(preset_dict(base), data)
    return _build(Scenario, data, "").validate()


def _merge(base: dict[str, Any], over: dict[str, Any]) -> dict[str, Any]:
    out = dict(base)
    for k, v in over.items():
        if isinstance(v, dict) and isinstance(out.get(k), dict):
            out[k] = _merge(out[k], v)
        else:
            out[k] = v
    return out


def load_toml(path: str | Path) -> Scenario:
    """Read a scenario from a TOML file (a full config, or ``preset = ...`` plus overrides)."""
    p = Path(path)
    try:
        text = p.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise ConfigError("--config", "file not found", str(p), "an existing TOML file") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise ConfigError(
            "--config", f"cannot read file: {exc}", str(p), "a readable UTF-8 file"
        ) from None
    return loads_toml(text, str(p))


def loads_toml(text: str, source: str = "<string>") -> Scenario:
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(source, f"not valid TOML: {exc}", None, "") from None
    return from_dict(data)


def field_help(cls: type) -> dict[str, str]:
    """The help text of each field (for docs and ``--help``)."""
    return {f.name: f.metadata.get("help", "") for f in dataclasses.fields(cls)}
