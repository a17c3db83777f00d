"""Loading a scenario: presets, TOML files, ``--set`` overrides and the files they name.

:func:`load_config` is what the command line calls; :func:`from_dict` builds from plain data
(a parsed TOML document, a sweep point). Relative file names are resolved against the
config's directory; nesting is bounded before anything is built.
"""

from __future__ import annotations

import dataclasses
import os
import tomllib
import typing
import warnings
from pathlib import Path
from typing import Any

from possearch.config.overrides import MAX_DEPTH, merge, sets_to_dict
from possearch.config.presets import preset_dict
from possearch.config.schema import Scenario
from possearch.config.validate import build, validate
from possearch.errors import ConfigError
from possearch.files import CONFIG_BYTES, InputFileError, check_nesting, read_input_text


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
    check_depth(data, "config", 0)
    return scenario_of(data, overrides, base_dir)


def scenario_of(
    data: dict[str, Any],
    overrides: dict[str, Any] | None = None,
    base_dir: str | Path | None = None,
) -> Scenario:
    """:func:`from_dict` of data whose nesting is already checked (a sweep checks its parsed
    config once, not once per point)."""
    data = dict(data)
    search = data.get("search")
    if isinstance(search, dict) and "bound_every" in search:
        # 0.4 development wrote a search.bound_every that nothing read (the key is
        # drift.bound_every): databases made then still load, and a file is told
        data["search"] = {k: v for k, v in search.items() if k != "bound_every"}
        warnings.warn("search.bound_every is ignored (it never had an effect); the moving "
                      "object's bound is drift.bound_every", stacklevel=2)  # fmt: skip
    base = data.pop("preset", None)
    own = merge(data, overrides) if overrides else data
    if base is not None:
        if not isinstance(base, str):
            raise ConfigError("preset", "wrong type", base, "a preset name")
        data = _geographic_replaces(merge(preset_dict(base), data), own)
    if overrides:
        data = merge(data, overrides)
    data = _resolve_files(data, Path(base_dir) if base_dir is not None else Path.cwd())
    return validate(build(Scenario, data, ""))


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


def replace(scenario: Scenario, **sections: Any) -> Scenario:
    """A copy with whole sections or top-level fields replaced, validated again."""
    return validate(dataclasses.replace(scenario, **sections))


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
        return loads_toml(read_config_text(p), str(p), over, p.resolve().parent)
    return from_dict({"preset": preset or "paper"}, over)


def check_depth(value: Any, key: str, depth: int) -> None:
    if depth > MAX_DEPTH:
        raise ConfigError(key, f"nested deeper than {MAX_DEPTH} levels", "...", "a flat config")
    if isinstance(value, dict):
        for k, v in value.items():
            check_depth(v, f"{key}.{k}" if depth else str(k), depth + 1)
    elif isinstance(value, list):
        for v in value:
            check_depth(v, key, depth + 1)


_FILE_KEYS = (
    ("area", "mask_file"),
    ("area", "polygon_file"),
    ("prior", "file"),
    ("prior", "raster"),
    ("prior", "raster_hi"),
    ("prior", "searched_file"),
    ("area", "no_fly_file"),
    ("drift", "ensemble_file"),
    ("drift", "truth_file"),
)


def _resolve_files(data: dict[str, Any], base: Path) -> dict[str, Any]:
    for section, key in _FILE_KEYS:
        table = data.get(section)
        if isinstance(table, dict) and isinstance(table.get(key), str):
            value = table[key]
            if value and not os.path.isabs(value):
                data = merge(data, {section: {key: str((base / value).resolve())}})
    return data


def read_config_text(p: Path, key: str = "--config") -> str:
    try:
        return read_input_text(p, CONFIG_BYTES)
    except InputFileError as exc:
        expected = "an existing TOML file" if exc.problem == "file not found" else "a TOML file"
        raise ConfigError(key, exc.problem, str(p), expected) from None


def load_toml(path: str | Path) -> Scenario:
    """Read a scenario from a TOML file (a full config, or ``preset = ...`` plus overrides)."""
    return load_config(path=path)


def loads_toml(
    text: str,
    source: str = "<string>",
    overrides: dict[str, Any] | None = None,
    base_dir: str | Path | None = None,
) -> Scenario:
    return from_dict(parse_toml(text, source), overrides, base_dir)


def parse_toml(text: str, source: str) -> dict[str, Any]:
    """A TOML document, its nesting bounded before the (recursive) parser sees it."""
    try:
        check_nesting(text)
        return tomllib.loads(text)
    except InputFileError as exc:
        raise ConfigError(source, exc.problem, None, "a flat config") from None
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(source, f"not valid TOML: {exc}", None, "") from None
    except RecursionError:
        raise ConfigError(source, "nested too deeply", None, "a flat config") from None
