"""Searches already flown (SPEC §11.3 / issue 22): the tracks of earlier searches as the
report-free scans they made.

``prior.searched_file`` is a GPX file (every ``trk``'s segments) or GeoJSON (LineString,
MultiLineString, or MultiPoint / Point: explicit scan positions; bare, as a Feature or in a
FeatureCollection), in WGS84 on an area placed on the Earth. A track made a scan every
``spacing_m`` metres along it (``spacing_s`` seconds at ``speed_mps``), starting at its
first point; an explicit point is one scan. Each scan was made at ``altitude_m`` above the
ground with this config's sensor scaled in range by ``range_factor`` (the earlier sensor's
detection probability at range ``r`` is this one's at ``r / range_factor``, for every curve of
the band and the true curve alike; its instrumented range is ``range_factor`` times this
one's): 1 is this config's sensor, 0.5 one that saw half as far. A sensor whose curve has
another shape is not modelled. A GeoJSON Feature's properties ``spacing_m``, ``spacing_s``,
``speed_mps``, ``altitude_m`` and ``range_factor`` override the config's ``prior.searched_*``
for its own geometry (GPX tracks take the config's).

Before the mission each scan updates the belief as a scan with no report would (SPEC §11.3:
negative information, as SAROPS accounts for previous searches): the possibilistic maps with
the band, a Bayes belief with its curve.
"""

from __future__ import annotations

import json
import math
import xml.etree.ElementTree as ET
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from possearch.errors import ConfigError
from possearch.files import GEOJSON_BYTES, InputFileError, check_nesting, read_input_text

KEY = "prior.searched_file"
#: the most scans the earlier searches may hold (each is one update of the belief)
MAX_SCANS = 1_000_000
GPX_NS = ("http://www.topografix.com/GPX/1/1", "http://www.topografix.com/GPX/1/0")


@dataclass(frozen=True)
class Track:
    """One earlier search in WGS84: ``lonlat`` ``(n, 2)``; ``points`` True when each vertex
    is a scan (a MultiPoint), else a polyline scanned every ``spacing_m``; its altitude."""

    lonlat: NDArray[np.float64]
    points: bool
    spacing_m: float | None
    altitude_m: float
    range_factor: float = 1.0


def _number(props: dict[str, Any], name: str, default: float | None, path: str) -> float | None:
    v = props.get(name, default)
    if v is None:
        return None
    if isinstance(v, bool) or not isinstance(v, int | float) or not math.isfinite(v) or v < 0:
        raise ConfigError(KEY, f"property {name} is not a non-negative number", v, path)
    return float(v)


def read_tracks(path: str, spacing_m: float | None, spacing_s: float | None, speed: float,
                altitude_m: float, range_factor: float = 1.0) -> list[Track]:  # fmt: skip
    """The earlier searches of a GPX or GeoJSON file (see the module's docstring)."""
    try:
        text = read_input_text(path, GEOJSON_BYTES)
    except InputFileError as exc:
        expected = "an existing GPX or GeoJSON file" if exc.problem == "file not found" else ""
        raise ConfigError(KEY, exc.problem, path, expected or "a GPX or GeoJSON file") from None
    defaults = {"spacing_m": spacing_m, "spacing_s": spacing_s, "speed_mps": speed,
                "altitude_m": altitude_m, "range_factor": range_factor}  # fmt: skip
    if text.lstrip().startswith("<"):
        return _gpx(text, path, defaults)
    try:
        check_nesting(text)
        data = json.loads(text)
    except (InputFileError, ValueError, RecursionError) as exc:
        reason = " ".join(str(exc).split())[:100]
        raise ConfigError(KEY, f"neither GPX nor readable GeoJSON ({reason})", path, "") from None
    out: list[Track] = []
    _geojson(data, {}, defaults, path, out)
    if not out:
        raise ConfigError(KEY, "holds no track", path, "a LineString, MultiLineString or points")
    return out


def _spacing(props: dict[str, Any], defaults: dict[str, Any], path: str) -> float:
    m = _number(props, "spacing_m", defaults["spacing_m"], path)
    s = _number(props, "spacing_s", defaults["spacing_s"], path)
    v = _number(props, "speed_mps", defaults["speed_mps"], path)
    if m is None and s is not None and v is not None:
        m = s * v
    if m is None or not m > 0:
        raise ConfigError(
            "prior.searched_spacing_m", "missing (a track needs its scan spacing)", m,
            "a positive spacing in metres (or prior.searched_spacing_s)",
        )  # fmt: skip
    return m


def _coords(c: Any, path: str) -> NDArray[np.float64]:
    try:
        a = np.asarray(c, dtype=np.float64)
    except (TypeError, ValueError):
        raise ConfigError(
            KEY, "malformed coordinates", path, "[longitude, latitude] numbers"
        ) from None
    if a.ndim != 2 or a.shape[0] == 0 or a.shape[1] not in (2, 3) or not np.all(np.isfinite(a)):
        raise ConfigError(KEY, "malformed coordinates", path, "[longitude, latitude] numbers")
    a = a[:, :2]
    if not (np.all(np.abs(a[:, 0]) <= 180) and np.all(np.abs(a[:, 1]) <= 90)):
        raise ConfigError(KEY, "a coordinate is not a WGS84 longitude, latitude", path,
                          "longitude in [-180, 180], latitude in [-90, 90]")  # fmt: skip
    return a


def _geojson(g: Any, props: dict[str, Any], defaults: dict[str, Any], path: str,
             out: list[Track]) -> None:  # fmt: skip
    kind = g.get("type") if isinstance(g, dict) else None
    if kind == "FeatureCollection":
        for f in g.get("features") or []:
            _geojson(f, {}, defaults, path, out)
        return
    if kind == "Feature":
        p = g.get("properties") or {}
        _geojson(g.get("geometry"), p if isinstance(p, dict) else {}, defaults, path, out)
        return
    alt = _number(props, "altitude_m", defaults["altitude_m"], path) or 0.0
    f = _number(props, "range_factor", defaults["range_factor"], path)
    if f is None or not 0.0 < f <= 10.0:
        raise ConfigError(KEY, "property range_factor is not in (0, 10]", f, path)
    c = g.get("coordinates") if isinstance(g, dict) else None
    if kind == "LineString":
        out.append(Track(_coords(c, path), False, _spacing(props, defaults, path), alt, f))
    elif kind == "MultiLineString" and isinstance(c, list):
        for line in c:
            out.append(Track(_coords(line, path), False, _spacing(props, defaults, path), alt, f))
    elif kind == "MultiPoint":
        out.append(Track(_coords(c, path), True, None, alt, f))
    elif kind == "Point":
        out.append(Track(_coords([c], path), True, None, alt, f))
    else:
        raise ConfigError(KEY, f"not a track (GeoJSON type {kind!r})", path,
                          "LineString, MultiLineString, Point or MultiPoint")  # fmt: skip


def _gpx(text: str, path: str, defaults: dict[str, Any]) -> list[Track]:
    if "<!DOCTYPE" in text or "<!ENTITY" in text:  # no entity expansion from a file
        raise ConfigError(KEY, "a GPX file with a DOCTYPE or ENTITY", path, "plain GPX 1.0 / 1.1")
    try:
        root = ET.fromstring(text)
    except ET.ParseError as exc:
        raise ConfigError(KEY, f"not readable GPX ({exc})", path, "a GPX file") from None
    ns = next((n for n in GPX_NS if root.tag == f"{{{n}}}gpx"), None)
    if ns is None:
        raise ConfigError(KEY, "not a GPX document (root element)", root.tag[:60], "<gpx>")
    spacing = _spacing({}, defaults, path)
    alt = float(defaults["altitude_m"] or 0.0)
    f = float(defaults["range_factor"])
    out = []
    for seg in root.iter(f"{{{ns}}}trkseg"):
        pts = []
        for p in seg.iter(f"{{{ns}}}trkpt"):
            try:
                pts.append((float(p.attrib["lon"]), float(p.attrib["lat"])))
            except (KeyError, ValueError):
                raise ConfigError(KEY, "a trkpt without a numeric lat and lon", path, "") from None
        if pts:
            out.append(Track(_coords(pts, path), False, spacing, alt, f))
    if not out:
        raise ConfigError(KEY, "holds no track (trk / trkseg / trkpt)", path, "a GPX track")
    return out


def scan_positions(xy: NDArray[np.float64], spacing: float) -> NDArray[np.float64]:
    """Points every ``spacing`` metres along the polyline ``xy`` ``(n, 2)``, from its first
    point (arc length ``0, spacing, 2 spacing, ...`` up to its length)."""
    seg = np.hypot(*np.diff(xy, axis=0).T)
    s = np.concatenate([[0.0], np.cumsum(seg)])
    n = int(math.floor(s[-1] / spacing + 1e-9)) + 1
    if n > MAX_SCANS:
        raise ConfigError("prior.searched_spacing_m", f"gives more than {MAX_SCANS} scans",
                          spacing, "a larger spacing")  # fmt: skip
    at = np.arange(n) * spacing
    return np.column_stack([np.interp(at, s, xy[:, 0]), np.interp(at, s, xy[:, 1])])
