"""Prior maps from rasters (SPEC §10.3, §10.9): any CRS, resampled onto the cells.

A cell's value is the mean of the valid raster pixels it covers, weighted by the share of
each pixel inside the cell (GDAL's ``average`` resampling through rasterio, reprojecting
from the raster's CRS to the area's). A cell that covers no valid pixel (outside the raster,
or only nodata) gets NaN: the scenario makes it **inactive** rather than giving it a prior
of 0, which would claim the target cannot be there (README "Geographic areas").
"""

from __future__ import annotations

import warnings

import numpy as np
from numpy.typing import NDArray

from possearch.errors import ConfigError
from possearch.geo import require
from possearch.geo.area import GeoFrame


def resample(key: str, path: str, frame: GeoFrame) -> NDArray[np.float64]:
    """The raster's first band on the grid, ``(ny, nx)``, row 0 southern, NaN = no data."""
    rasterio = require(key, "rasterio")
    warp = require(key, "rasterio.warp")
    try:
        src = rasterio.open(path)
    except rasterio.errors.RasterioIOError as exc:
        reason = " ".join(str(exc).split())[:100]
        missing = "No such file" in reason or "does not exist" in reason
        raise ConfigError(
            key, "file not found" if missing else f"not a readable raster ({reason})", path,
            "a GeoTIFF",
        ) from None  # fmt: skip
    with src:
        if src.crs is None:
            raise ConfigError(key, "the raster has no CRS", path, "a georeferenced raster")
        band = src.read(1, masked=True).astype(np.float64)
        values = np.ma.filled(band, np.nan)
        out = np.full((frame.ny, frame.nx), np.nan)
        with warnings.catch_warnings():  # rasterio 1.4 still multiplies affines with `*`
            warnings.filterwarnings("ignore", "Use `@` matmul", PendingDeprecationWarning)
            _reproject(warp, values, out, src, frame)
    return out[::-1].copy()  # rasters run north to south; the grid's row 0 is southern


def _reproject(warp, values, out, src, frame: GeoFrame) -> None:
    warp.reproject(
        source=values,
        destination=out,
        src_transform=src.transform,
        src_crs=src.crs,
        src_nodata=np.nan,
        dst_transform=frame.transform(),
        dst_crs=f"EPSG:{frame.epsg}",
        dst_nodata=np.nan,
        resampling=warp.Resampling.average,
    )
