"""GIS exports of a mission (SPEC §10.9): GeoTIFF maps in the area's CRS, GeoJSON in WGS84.

- ``maps.tif``: one band per layer (``P``, or ``necessity`` and ``possibility`` of
  presence), float32, north up, NaN (the nodata value) on inactive cells; band descriptions
  name the layers.
- ``mission.geojson``: a FeatureCollection with the area polygon (``kind = "area"``), one
  LineString per drone (``"trajectory"``, start then every step's pose), one Point per final
  estimate (``"estimate"``, the cell centre, its layers) and per true target (``"target"``),
  and the no-fly zones as one (Multi)Polygon (``"no-fly"``) when there are any.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from possearch.files import atomic_target, atomic_write_text
from possearch.geo import require
from possearch.geo.area import GeoFrame

KEY = "area.polygon_file"


def write_maps_tif(path: Path, frame: GeoFrame, layers: dict[str, NDArray[np.float64]],
                   active: NDArray[np.bool_]) -> None:  # fmt: skip
    """Flat per-cell layers (row 0 southern) as a north-up GeoTIFF, one band each."""
    rasterio = require(KEY, "rasterio")
    bands = []
    for values in layers.values():
        v = np.where(active, values, np.nan).reshape(frame.ny, frame.nx)[::-1]
        bands.append(v.astype(np.float32))
    profile = {
        "driver": "GTiff",
        "height": frame.ny,
        "width": frame.nx,
        "count": len(bands),
        "dtype": "float32",
        "crs": f"EPSG:{frame.epsg}",
        "transform": frame.transform(),
        "nodata": float("nan"),
        "compress": "deflate",
    }
    with atomic_target(path) as tmp, rasterio.open(tmp, "w", **profile) as dst:
        for i, (name, band) in enumerate(zip(layers, bands, strict=True), start=1):
            dst.write(band, i)
            dst.set_band_description(i, name)


def _pairs(frame: GeoFrame, xy: NDArray[np.float64]) -> list[list[float]]:
    lon, lat = frame.to_lonlat(xy[:, 0], xy[:, 1])
    return [[round(float(a), 7), round(float(b), 7)] for a, b in zip(lon, lat, strict=True)]


def mission_features(frame: GeoFrame, paths: list[NDArray[np.float64]],
                     targets: NDArray[np.float64], estimates: NDArray[np.int64],
                     layers: dict[str, NDArray[np.float64]], centres: NDArray[np.float64],
                     properties: dict[str, Any]) -> dict[str, Any]:  # fmt: skip
    """The GeoJSON FeatureCollection of one mission (WGS84 longitude, latitude)."""
    shapely = require(KEY, "shapely")
    area = json.loads(shapely.to_geojson(shapely.from_wkb(frame.lonlat_wkb)))
    features: list[dict[str, Any]] = [
        {"type": "Feature", "geometry": area, "properties": {"kind": "area", "epsg": frame.epsg}}
    ]
    for i, path in enumerate(paths):
        features.append({
            "type": "Feature",
            "geometry": {"type": "LineString", "coordinates": _pairs(frame, path)},
            "properties": {"kind": "trajectory", "drone": i},
        })  # fmt: skip
    if estimates.size:
        where = _pairs(frame, centres[estimates])
        for n, (c, lonlat) in enumerate(zip(estimates.tolist(), where, strict=True)):
            props = {"kind": "estimate", "index": n, "cell": int(c)}
            props.update({k: round(float(v[c]), 6) for k, v in layers.items()})
            features.append({"type": "Feature", "geometry": {"type": "Point",
                             "coordinates": lonlat}, "properties": props})  # fmt: skip
    if targets.size:
        for n, lonlat in enumerate(_pairs(frame, np.asarray(targets, dtype=np.float64))):
            features.append({"type": "Feature", "geometry": {"type": "Point",
                             "coordinates": lonlat}, "properties": {"kind": "target",
                             "index": n}})  # fmt: skip
    return {"type": "FeatureCollection", "properties": properties, "features": features}


def write_mission_geojson(path: Path, collection: dict[str, Any]) -> None:
    atomic_write_text(path, json.dumps(collection, indent=1) + "\n")


def no_fly_feature(frame: GeoFrame, zones_wkb: bytes) -> dict[str, Any]:
    """The no-fly zones (grid metres) as a WGS84 GeoJSON Feature of ``kind = "no-fly"``."""
    shapely = require(KEY, "shapely")

    def to_lonlat(c: NDArray[np.float64]) -> NDArray[np.float64]:
        lon, lat = frame.to_lonlat(c[:, 0], c[:, 1])
        return np.column_stack([np.round(lon, 7), np.round(lat, 7)])

    zones = shapely.transform(shapely.from_wkb(zones_wkb), to_lonlat)
    return {"type": "Feature", "geometry": json.loads(shapely.to_geojson(zones)),
            "properties": {"kind": "no-fly"}}  # fmt: skip


def region_feature(frame: GeoFrame, grid: Any, cells: NDArray[np.int64], hour: float,
                   level: float) -> dict[str, Any]:  # fmt: skip
    """A drift ensemble's region (the fewest cells holding ``level`` of its mass at ``hour``
    h into the mission, SPEC §12.6) as a WGS84 GeoJSON Feature of ``kind = "ensemble"``: the
    union of its cells."""
    shapely = require(KEY, "shapely")
    s = grid.cell_m
    ix, iy = cells % grid.nx, cells // grid.nx
    boxes = shapely.box(ix * s, iy * s, (ix + 1) * s, (iy + 1) * s)
    union = shapely.union_all(boxes) if len(cells) else shapely.Polygon()

    def to_lonlat(c: NDArray[np.float64]) -> NDArray[np.float64]:
        lon, lat = frame.to_lonlat(c[:, 0], c[:, 1])
        return np.column_stack([np.round(lon, 7), np.round(lat, 7)])

    geom = shapely.transform(union, to_lonlat)
    return {"type": "Feature", "geometry": json.loads(shapely.to_geojson(geom)),
            "properties": {"kind": "ensemble", "hour": hour, "level": level,
                           "cells": int(len(cells))}}  # fmt: skip
