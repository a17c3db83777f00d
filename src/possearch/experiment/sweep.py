"""Sweeps: every combination of listed config values, one store, common random numbers.

A sweep is a grid of points; each point is a complete scenario (the base config with the
fixed overrides and one value of every axis), validated like a file before the first
mission. Run ``i`` of every point uses the same seed, so it has the same targets and start
jitter at every point that does not change them (common random numbers): differences
between points are paired, like differences between methods.

Grid files (``possearch sweep --grid FILE.toml``) and the built-in sweeps share one format::

    preset = "paper"            # or config = "scenario.toml" (relative to the grid file)
    methods = ["possibilistic", "bayes-true"]
    runs = 100                  # optional; also steps, seed
    [set]                       # fixed overrides, dotted keys
    "drone.start_jitter_m" = 5000.0
    [axes]                      # one axis per key: the Cartesian product of the lists
    "sensor.false_alarm" = [0.001, 0.005]
    [zip.curves]                # a zipped axis: equal-length lists that vary together
    "sensor.pd_a.mu_m" = [3000.0, 2500.0]
    "sensor.pd_b.mu_m" = [8000.0, 9000.0]

On the command line ``--set KEY=V1,V2,...`` makes an axis (one value: a fixed override).
The command line wins over the file: its ``--methods``, ``--runs``, ``--steps``, ``--seed``
replace the file's, its axes are added after the file's.
"""

from __future__ import annotations

import itertools
import json
import math
import tomllib
import warnings
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from possearch.config.load import (
    check_depth,
    parse_toml,
    read_config_text,
    scenario_of,
)
from possearch.config.overrides import merge, parse_value, split_set
from possearch.config.presets import PRESETS, SWEEPS, sweep_dict
from possearch.config.scenario import Scenario, load_config
from possearch.errors import ConfigError
from possearch.experiment.runner import (
    DEFAULT_METHODS,
    ExperimentOutcome,
    Point,
    run_points,
    store_meta,
)
from possearch.methods import check_tau_keys, parse_methods
from possearch.records import TaskFailure

#: the most points of one sweep (each is a scenario validated up front and a row per method)
MAX_POINTS = 10_000
#: the longest text of one --set list of values (10 000 short values fit)
MAX_VALUES_TEXT = 200_000
GRID_KEYS = ("description", "preset", "config", "methods", "runs", "steps", "seed", "set",
             "axes", "zip")  # fmt: skip


@dataclass(frozen=True)
class Axis:
    """One axis of a sweep: ``levels[i][j]`` is the value of ``keys[j]`` at level i."""

    name: str
    keys: tuple[str, ...]
    levels: tuple[tuple[Any, ...], ...]

    def label(self, i: int) -> str:
        return ", ".join(f"{k}={_show(v)}" for k, v in zip(self.keys, self.levels[i], strict=True))


@dataclass
class SweepPlan:
    """A validated sweep, ready to run: every point's scenario is built."""

    base: Scenario
    axes: tuple[Axis, ...]
    points: list[Point]
    levels: list[tuple[int, ...]]  # each point's level on every axis
    methods: list[str]
    runs: int
    steps: int
    seed: int
    warnings: list[str]

    @property
    def n_missions(self) -> int:
        return len(self.points) * len(self.methods) * self.runs

    def axes_json(self) -> str:
        return json.dumps(
            [{"name": a.name, "keys": list(a.keys), "levels": a.levels} for a in self.axes],
            sort_keys=True,
        )


def _show(v: Any) -> str:
    if isinstance(v, float):
        return f"{v:g}"
    return v if isinstance(v, str) else json.dumps(v)


def split_values(text: str) -> list[Any]:
    """``0.001,0.005`` -> [0.001, 0.005]; ``[1, 2]`` -> [[1, 2]]; ``line,spread`` -> two words.

    Values are TOML, separated by commas outside brackets, braces and quotes.
    """
    if len(text) > MAX_VALUES_TEXT:
        raise ConfigError(
            "--set",
            f"a list of values of {len(text)} characters, over the bound of {MAX_VALUES_TEXT}",
            text[:40] + "...",
            "a shorter list (or a --grid file)",
        )
    try:
        doc = tomllib.loads(f"v = [{text}]")
        if set(doc) == {"v"}:
            values = doc["v"]
            if len(values) > MAX_POINTS:
                raise ConfigError(
                    "--set",
                    f"{len(values)} values on one axis",
                    text[:40] + "...",
                    f"at most {MAX_POINTS} (the bound on a sweep's points)",
                )
            return list(values)
    except (tomllib.TOMLDecodeError, RecursionError):
        pass
    parts: list[str] = []
    cur: list[str] = []
    depth, quote = 0, ""
    for ch in text:
        if quote:
            quote = "" if ch == quote else quote
        elif ch in "\"'":
            quote = ch
        elif ch in "[{":
            depth += 1
        elif ch in "]}":
            depth -= 1
        elif ch == "," and depth == 0:
            parts.append("".join(cur))
            cur = []
            continue
        cur.append(ch)
    parts.append("".join(cur))
    return [parse_value(p.strip()) for p in parts]


def _nested(key: str, value: Any) -> dict[str, Any]:
    out: dict[str, Any] = {}
    node = out
    parts = key.split(".")
    for part in parts[:-1]:
        node = node.setdefault(part, {})
    node[parts[-1]] = value
    return out


def _check_key(key: Any, where: str) -> str:
    if not isinstance(key, str) or not key or any(not p.strip() for p in key.split(".")):
        raise ConfigError(where, "not a dotted config key", key, "like sensor.false_alarm")
    return key


def _axis_list(key: str, values: Any, where: str) -> tuple[Any, ...]:
    if not isinstance(values, list) or not values:
        raise ConfigError(f"{where}.{key}", "an axis needs a non-empty list", values, "[v1, ...]")
    if len(values) != len({json.dumps(v, sort_keys=True) for v in values}):
        raise ConfigError(f"{where}.{key}", "repeats a value", values, "distinct values")
    return tuple(values)


def axes_from_grid(data: dict[str, Any]) -> tuple[dict[str, Any], list[Axis]]:
    """The fixed overrides (nested) and the axes of a grid table."""
    fixed: dict[str, Any] = {}
    sets = data.get("set", {})
    if not isinstance(sets, dict):
        raise ConfigError("set", "wrong type", sets, "a table of dotted keys")
    for key, value in sets.items():
        fixed = merge(fixed, _nested(_check_key(key, "set"), value))
    axes: list[Axis] = []
    table = data.get("axes", {})
    if not isinstance(table, dict):
        raise ConfigError("axes", "wrong type", table, "a table of dotted keys and lists")
    for key, values in table.items():
        vals = _axis_list(_check_key(key, "axes"), values, "axes")
        axes.append(Axis(key, (key,), tuple((v,) for v in vals)))
    zips = data.get("zip", {})
    if not isinstance(zips, dict):
        raise ConfigError("zip", "wrong type", zips, "tables of equal-length lists")
    for name, table in zips.items():
        if not isinstance(table, dict) or not table:
            raise ConfigError(f"zip.{name}", "wrong type", table, "a table of lists")
        cols = {k: _axis_list(_check_key(k, f"zip.{name}"), v, f"zip.{name}")
                for k, v in table.items()}  # fmt: skip
        lengths = {len(v) for v in cols.values()}
        if len(lengths) != 1:
            raise ConfigError(
                f"zip.{name}", "lists of different lengths", sorted(lengths), "equal lengths"
            )
        axes.append(Axis(name, tuple(cols), tuple(zip(*cols.values(), strict=True))))
    return fixed, axes


def axes_from_sets(sets: Sequence[str]) -> tuple[dict[str, Any], list[Axis]]:
    """``--set KEY=V`` (fixed) and ``--set KEY=V1,V2`` (an axis)."""
    fixed: dict[str, Any] = {}
    axes: list[Axis] = []
    for item in sets:
        path, text = split_set(item)
        key = ".".join(path)
        values = split_values(text)
        if len(values) == 1:
            fixed = merge(fixed, _nested(key, values[0]))
        else:
            vals = _axis_list(key, values, "--set")
            axes.append(Axis(key, (key,), tuple((v,) for v in vals)))
    return fixed, axes


def read_grid(path: Path) -> dict[str, Any]:
    data = parse_toml(read_config_text(path, "--grid"), str(path))
    if "config" in data and isinstance(data["config"], str):
        data["config"] = str((path.resolve().parent / data["config"]).resolve())
    return data


def is_sweep_preset(name: str | None) -> bool:
    return name in SWEEPS


def plan_sweep(
    preset: str | None = None,
    config: Path | None = None,
    grid: Path | None = None,
    sets: Sequence[str] = (),
    methods: str | None = None,
    runs: int | None = None,
    steps: int | None = None,
    seed: int | None = None,
) -> SweepPlan:
    """Build and validate every point of a sweep (nothing runs)."""
    data: dict[str, Any] = {}
    if grid is not None:
        data = read_grid(grid)
    elif preset in SWEEPS:
        data = sweep_dict(preset)
        preset = None
    for key in data:
        if key not in GRID_KEYS:
            raise ConfigError(key, "unknown key of a sweep grid", data[key], ", ".join(GRID_KEYS))
    if preset is None and config is None:
        preset = data.get("preset")
        config = Path(data["config"]) if isinstance(data.get("config"), str) else None
        if preset is not None and not isinstance(preset, str):
            raise ConfigError("preset", "wrong type", preset, "a preset name")
        if preset is not None and preset not in PRESETS:
            load_config(preset)  # the unknown-preset error, with a suggestion
    fixed, axes = axes_from_grid(data)
    cli_fixed, cli_axes = axes_from_sets(sets)
    fixed = merge(fixed, cli_fixed)
    axes += cli_axes
    names = [k for a in axes for k in a.keys]
    dup = sorted({k for k in names if names.count(k) > 1})
    if dup:
        raise ConfigError(dup[0], "appears on two axes of the sweep", dup[0], "one axis per key")
    for key in names:  # a fixed value would be overridden by the axis, silently
        node: Any = fixed
        for part in key.split("."):
            node = node.get(part) if isinstance(node, dict) else None
        if node is not None and not isinstance(node, dict):
            raise ConfigError(
                key,
                "is an axis of the sweep and also set to one value",
                node,
                "either the axis or the fixed value (a new grid file for one point)",
            )
    n_points = math.prod(len(a.levels) for a in axes)
    if n_points > MAX_POINTS:
        raise ConfigError(
            "axes", f"{n_points} points in the sweep", n_points, f"at most {MAX_POINTS}"
        )
    caught: list[str] = []

    # the config file is read and parsed once, not once per point
    text = read_config_text(config) if config is not None else None
    parsed = parse_toml(text, str(config)) if text is not None else None
    if parsed is not None:
        check_depth(parsed, "config", 0)
    base_dir = config.resolve().parent if config is not None else None

    def build(over: dict[str, Any], where: str) -> Scenario:
        with warnings.catch_warnings(record=True) as ws:
            warnings.simplefilter("always")
            try:
                if parsed is None:
                    sc = load_config(preset, None, (), over)
                else:
                    # from_dict copies what it changes: the sections' tables suffice
                    data = {k: dict(v) if isinstance(v, dict) else v for k, v in parsed.items()}
                    sc = scenario_of(data, over, base_dir)  # its nesting: checked once
                check_tau_keys(sc)
            except ConfigError as exc:
                raise ConfigError(exc.key, exc.what, exc.got, exc.expected, where) from None
        caught.extend(f"{where}: {w.message}" for w in ws)
        return sc

    base = build(fixed, "the base config")
    points: list[Point] = []
    levels = list(itertools.product(*(range(len(a.levels)) for a in axes)))
    for idx in levels:
        over = fixed
        values: list[tuple[str, Any]] = []
        for a, i in zip(axes, idx, strict=True):
            for k, v in zip(a.keys, a.levels[i], strict=True):
                over = merge(over, _nested(k, v))
                values.append((k, v))
        label = "; ".join(a.label(i) for a, i in zip(axes, idx, strict=True))
        points.append(Point(label, build(over, f"sweep point {label or 'base'}"), tuple(values)))
    m = parse_methods(methods if methods is not None else ",".join(_methods(data)))
    n_runs = runs if runs is not None else _whole(data, "runs", 100, 1)
    n_steps = steps if steps is not None else _whole(data, "steps", base.search.max_steps, 1)
    n_seed = seed if seed is not None else _whole(data, "seed", 0, 0)
    return SweepPlan(base, tuple(axes), points, levels, m, n_runs, n_steps, n_seed, caught)


def _methods(data: dict[str, Any]) -> list[str]:
    m = data.get("methods", list(DEFAULT_METHODS))
    if not isinstance(m, list) or not all(isinstance(x, str) for x in m):
        raise ConfigError("methods", "wrong type", m, "a list of method names")
    return m


def _whole(data: dict[str, Any], key: str, default: int, lowest: int) -> int:
    v = data.get(key, default)
    if isinstance(v, bool) or not isinstance(v, int) or v < lowest:
        raise ConfigError(key, "not a whole number in range", v, f"an integer >= {lowest}")
    return v


def run_sweep(
    plan: SweepPlan,
    out: Path,
    workers: int = 1,
    resume: bool = False,
    scheduler: str | None = None,
    progress: Callable[[int, int], None] | None = None,
    on_failure: Callable[[TaskFailure], None] | None = None,
) -> ExperimentOutcome:
    """Run every (point, method, run) not yet in ``out/runs.sqlite``, run by run."""
    meta, rows = store_meta(
        "sweep", plan.base, plan.points, plan.methods, plan.runs, plan.steps, plan.seed,
        plan.axes_json(),
    )  # fmt: skip
    return run_points(out, plan.points, meta, rows, plan.methods, plan.runs, plan.steps,
                      plan.seed, workers, resume, scheduler, progress, on_failure)  # fmt: skip
