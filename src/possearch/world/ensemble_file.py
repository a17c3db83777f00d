"""Reading an ensemble of drift trajectories from a CF trajectory netCDF file (SPEC §12.1).

OpenDrift writes its runs as CF-1.x ``featureType = trajectory`` files: ``lon`` and ``lat``
of shape ``(trajectory, time)``, a ``time`` coordinate in ``seconds since`` an epoch and a
``status`` per element and time; values are masked before an element is seeded and after it
is deactivated. possearch reads such files with the netCDF4 library (the optional ``drift``
extra) and never imports OpenDrift, which is GPL.

Here: each trajectory's masked values are filled with its nearest valid position in time
(an element deactivated -- stranded -- keeps its last position; one seeded late is held at
its first), trajectories with no valid position are dropped, positions are projected to the
area's frame, and the file's clock is moved to the mission's (``time - t0``).
"""

from __future__ import annotations

import math
from datetime import UTC, datetime
from typing import Any

import numpy as np
from numpy.typing import NDArray

from possearch.errors import ConfigError
from possearch.world.drift import TablePaths

#: the most positions (trajectories x times) an ensemble file may hold: read whole, in
#: float64 with its projection, 5e7 positions are about 2 GB at the peak
MAX_VALUES = 50_000_000


def _epoch_seconds(units: str, key: str, path: str) -> float:
    """The epoch of ``seconds since YYYY-MM-DD[ HH:MM:SS]`` in POSIX seconds."""
    head, sep, epoch = units.partition(" since ")
    if not sep or head.strip().lower() not in ("seconds", "second", "s"):
        raise ConfigError(
            key,
            f"time units {units!r} are not 'seconds since ...'",
            path,
            "a CF trajectory file (OpenDrift writes seconds since an epoch)",
        )
    text = epoch.strip().replace("T", " ").rstrip("Z").strip()
    try:
        when = datetime.fromisoformat(text)
    except ValueError:
        raise ConfigError(
            key, f"time epoch {epoch!r} is not a date", path, "seconds since YYYY-MM-DD HH:MM:SS"
        ) from None
    if when.tzinfo is None:
        when = when.replace(tzinfo=UTC)
    return when.timestamp()


def fill_masked(values: NDArray[np.float64], valid: NDArray[np.bool_]) -> NDArray[np.float64]:
    """Each row's invalid entries replaced by the nearest valid one before them, else after
    them (rows with no valid entry are left as they are)."""
    n, m = values.shape
    idx = np.where(valid, np.arange(m)[None, :], -1)
    last = np.maximum.accumulate(idx, axis=1)  # the latest valid column so far
    first = np.argmax(valid, axis=1)  # the first valid column
    use = np.where(last >= 0, last, first[:, None])
    return np.take_along_axis(values, use, axis=1)


def read_ensemble(path: str, key: str, frame: Any, lkp_time_s: float, t0: float | None):
    """The trajectories of ``path`` as :class:`~possearch.world.drift.TablePaths` on the
    mission's clock, in the frame's metres.

    ``t0``: the file's time (s since its epoch) at the mission's start; default: the file's
    first time minus ``lkp_time_s`` (the file starts at the last known position's time).
    Returns ``(paths, t0)``.
    """
    try:
        import netCDF4
    except ImportError:  # pragma: no cover - the test environment has the extra
        raise ConfigError(
            key, "reading an ensemble file needs netCDF4", path, "pip install 'possearch[drift]'"
        ) from None
    if frame is None:
        raise ConfigError(
            key,
            "needs the area on the Earth",
            path,
            "area.origin_lon / origin_lat or area.polygon_file",
        )
    try:
        ds = netCDF4.Dataset(path, "r")
    except (OSError, ValueError) as exc:
        raise ConfigError(
            key,
            f"cannot read it as netCDF ({exc})",
            path,
            "a CF trajectory netCDF file (OpenDrift's output)",
        ) from None
    try:
        names = ds.variables
        for name in ("lon", "lat", "time"):
            if name not in names:
                raise ConfigError(
                    key,
                    f"no {name!r} variable",
                    path,
                    "a CF trajectory file with lon, lat (trajectory, time) and time",
                )
        lon_v, lat_v, time_v = names["lon"], names["lat"], names["time"]
        if lon_v.ndim != 2 or lat_v.shape != lon_v.shape or time_v.ndim != 1:
            raise ConfigError(
                key,
                f"lon/lat of shape {lon_v.shape} / {lat_v.shape} and time of "
                f"{time_v.ndim} dimensions",
                path,
                "lon, lat of shape (trajectory, time) and time (time)",
            )
        values = int(lon_v.shape[0]) * int(lon_v.shape[1])
        if values > MAX_VALUES:  # read whole below: refused before a byte is read
            raise ConfigError(
                key,
                f"{lon_v.shape[0]} trajectories x {lon_v.shape[1]} times "
                "is out of proportion to a search",
                path,
                f"at most {MAX_VALUES:.0e} positions (fewer elements or times)",
            )
        if lon_v.dimensions[1] != time_v.dimensions[0]:
            raise ConfigError(
                key,
                "lon's second dimension is not time",
                path,
                "lon, lat of shape (trajectory, time)",
            )
        epoch = _epoch_seconds(str(getattr(time_v, "units", "")), key, path)
        times = np.asarray(time_v[:], dtype=np.float64) + epoch
        lon = np.ma.asarray(lon_v[:]).astype(np.float64)
        lat = np.ma.asarray(lat_v[:]).astype(np.float64)
    finally:
        ds.close()
    if times.size == 0 or lon.shape[0] == 0:
        raise ConfigError(key, "no trajectory or no time", path, "at least one of each")
    if not np.all(np.diff(times) > 0) or not np.all(np.isfinite(times)):
        raise ConfigError(key, "times not increasing", path, "a time coordinate that increases")
    valid = ~(np.ma.getmaskarray(lon) | np.ma.getmaskarray(lat))
    lon_f, lat_f = np.ma.filled(lon, np.nan), np.ma.filled(lat, np.nan)
    valid &= np.isfinite(lon_f) & np.isfinite(lat_f)
    rows = valid.any(axis=1)
    if not rows.any():
        raise ConfigError(key, "no valid position in any trajectory", path, "positions")
    lon_f, lat_f, valid = (
        fill_masked(lon_f[rows], valid[rows]),
        fill_masked(lat_f[rows], valid[rows]),
        valid[rows],
    )
    x, y = frame.to_local(lon_f.ravel(), lat_f.ravel())
    xy = np.stack([np.asarray(x).reshape(lon_f.shape), np.asarray(y).reshape(lon_f.shape)], -1)
    if t0 is None:
        t0 = float(times[0]) - float(lkp_time_s)
    if not math.isfinite(t0):
        raise ConfigError("drift.ensemble_t0", "not finite", t0, "seconds since the file's epoch")
    return TablePaths(times - float(t0), np.ascontiguousarray(xy)), float(t0)
