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
from possearch.files import RASTER_BYTES, InputFileError, regular_size
from possearch.geo import require
from possearch.geo.area import GeoFrame


def resample(key: str, path: str, frame: GeoFrame) -> NDArray[np.float64]:
    """The raster's first band on the grid, ``(ny, nx)``, row 0 southern, NaN = no data."""
    rasterio = require(key, "rasterio")
    warp = require(key, "rasterio.warp")
    try:
        regular_size(path, RASTER_BYTES)
    except InputFileError as exc:
        expected = "an existing GeoTIFF" if exc.problem == "file not found" else "a GeoTIFF"
        raise ConfigError(key, exc.problem, path, expected) from None
    try:
        with warnings.catch_warnings():  # a raster without georeferencing is refused
            warnings.simplefilter("error", rasterio.errors.NotGeoreferencedWarning)
            src = rasterio.open(path)
    except rasterio.errors.NotGeoreferencedWarning:
        raise ConfigError(key, "the raster has no georeferencing (no geotransform)", path,
                          "a georeferenced GeoTIFF") from None  # fmt: skip
    except rasterio.errors.RasterioIOError as exc:
        reason = " ".join(str(exc).split())[:100]
        missing = "No such file" in reason or "does not exist" in reason
        raise ConfigError(
            key, "file not found" if missing else f"not a readable raster ({reason})", path,
            "a GeoTIFF",
        ) from None  # fmt: skip
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("error", rasterio.errors.NotGeoreferencedWarning)
            return _resample_open(key, path, src, frame, warp)
    except ConfigError:
        raise
    except Exception as exc:  # GDAL's, PROJ's and rasterio's errors on damaged files vary
        reason = " ".join(str(exc).split())[:100] or type(exc).__name__
        raise ConfigError(key, f"not a readable raster ({reason})", path, "a GeoTIFF") from None


def _resample_open(key: str, path: str, src, frame: GeoFrame, warp) -> NDArray[np.float64]:
    with src:
        if src.crs is None:
            raise ConfigError(key, "the raster has no CRS", path, "a georeferenced raster")
        if src.width * src.height > MAX_PIXELS:
            raise ConfigError(key, f"{src.width} x {src.height} pixels, over the bound of "
                              f"{MAX_PIXELS} pixels", path, "a smaller raster")  # fmt: skip
        if np.dtype(src.dtypes[0]).kind not in "biuf":
            raise ConfigError(key, f"values of type {src.dtypes[0]}, not real numbers", path,
                              "a raster of probabilities (integer or float)")  # fmt: skip
        band = src.read(1, masked=True).astype(np.float64)
        values = np.ma.filled(band, np.nan)
        _check_pixels(key, path, values, src, frame)
        out = np.full((frame.ny, frame.nx), np.nan)
        with warnings.catch_warnings():  # rasterio 1.4 still multiplies affines with `*`
            warnings.filterwarnings("ignore", "Use `@` matmul", PendingDeprecationWarning)
            _reproject(warp, values, out, src, frame)
    return out[::-1].copy()  # rasters run north to south; the grid's row 0 is southern


#: the most pixels a prior raster may have (about 2 GiB as float64)
MAX_PIXELS = 256 * 2**20


def _check_pixels(key: str, path: str, values: NDArray[np.float64], src, frame: GeoFrame) -> None:
    """Refuse a pixel that is not a probability (infinite, below 0, above 1) whose centre
    lies on an active cell of the grid, naming it; such pixels on inactive cells are
    ignored (they are never searched). No data (the raster's nodata value, or NaN) is not
    an error: a cell is averaged over its pixels with data, and one without any is not
    searched."""
    bad = ~np.isnan(values) & ~((values >= 0.0) & (values <= 1.0))
    if not bad.any():
        return
    pyproj = require(key, "pyproj")
    rows, cols = np.nonzero(bad)
    a = src.transform  # pixel centres in the raster's CRS: the affine written out
    xs = a.a * (cols + 0.5) + a.b * (rows + 0.5) + a.c
    ys = a.d * (cols + 0.5) + a.e * (rows + 0.5) + a.f
    to_grid = pyproj.Transformer.from_crs(src.crs.to_wkt(), f"EPSG:{frame.epsg}", always_xy=True)
    gx, gy = to_grid.transform(np.asarray(xs, float), np.asarray(ys, float))
    ix = np.floor((np.asarray(gx) - frame.x0) / frame.cell_m).astype(np.int64)
    iy = np.floor((np.asarray(gy) - frame.y0) / frame.cell_m).astype(np.int64)
    inside = (ix >= 0) & (ix < frame.nx) & (iy >= 0) & (iy < frame.ny)
    on = np.zeros(rows.size, dtype=bool)
    on[inside] = frame.mask[iy[inside], ix[inside]]
    if on.any():
        i = int(np.argmax(on))
        cell = int(iy[i] * frame.nx + ix[i])
        v = float(values[rows[i], cols[i]])
        raise ConfigError(
            key,
            f"pixel (row {rows[i]}, column {cols[i]}) is {v!r}, "
            f"{'outside [0, 1]' if np.isfinite(v) else 'not finite'}, and lies on active cell "
            f"{cell} (row {iy[i]}, column {ix[i]}); {int(on.sum())} such pixels in all",
            path,
            "values in [0, 1] (or the raster's nodata) on the searched area",
        )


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
