"""Make the illustrative lake example: ``area.geojson`` and the prior rasters.

    python examples/lake/make_example.py

The lake is made up (not a real shoreline): an elongated outline of about 48 km x 22 km
around 9.0 E, 46.0 N with a wavy shore and an island of about 7 km x 4 km, which the
search leaves out (a hole in the polygon). The prior is a drift pattern of where a missing
boat may be: a blob around its last known position in the west, smeared east along the
lake; ``prior_lo.tif`` and ``prior_hi.tif`` (an interval, half and all of the blob), in
longitude / latitude (EPSG:4326) with 0.004 degree pixels, so that possearch reprojects
and averages them onto its cells. Everything is computed from formulas: running it again
gives the same files.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import rasterio
from affine import Affine

HERE = Path(__file__).resolve().parent
LON0, LAT0 = 9.0, 46.0
KM_LON = 111.32 * math.cos(math.radians(LAT0))  # km per degree of longitude here
KM_LAT = 111.0


def ring(cx_km, cy_km, a_km, b_km, waves, n=180):
    """A closed wavy ellipse in lon/lat (counter-clockwise)."""
    out = []
    for i in range(n):
        t = 2 * math.pi * i / n
        r = 1.0 + sum(amp * math.sin(k * t + ph) for k, amp, ph in waves)
        x, y = cx_km + a_km * r * math.cos(t), cy_km + b_km * r * math.sin(t)
        out.append([round(LON0 + x / KM_LON, 6), round(LAT0 + y / KM_LAT, 6)])
    out.append(out[0])
    return out


def main() -> None:
    shore = ring(0.0, 0.0, 24.0, 11.0, [(3, 0.06, 0.3), (5, 0.04, 1.1), (9, 0.02, 2.0)])
    island = ring(6.0, 2.0, 3.5, 2.0, [(4, 0.08, 0.5)])[::-1]  # holes run clockwise
    area = {
        "type": "Feature",
        "properties": {"name": "an illustrative lake (made up)", "note": "not a real shore"},
        "geometry": {"type": "Polygon", "coordinates": [shore, island]},
    }
    (HERE / "area.geojson").write_text(json.dumps(area, indent=1) + "\n")
    # an illustrative restricted area (made up): a 3 km band from the north shore to just
    # north of the lake's middle, 12-15 km east of its centre; the south passage stays open
    corners = [(12.0, 1.0), (15.0, 1.0), (15.0, 12.0), (12.0, 12.0), (12.0, 1.0)]
    zone = [[round(LON0 + x / KM_LON, 6), round(LAT0 + y / KM_LAT, 6)] for x, y in corners]
    no_fly = {
        "type": "Feature",
        "properties": {"name": "an illustrative restricted area (made up)"},
        "geometry": {"type": "Polygon", "coordinates": [zone]},
    }
    (HERE / "no_fly.geojson").write_text(json.dumps(no_fly, indent=1) + "\n")
    step = 0.004
    west, north = LON0 - 0.35, LAT0 + 0.14
    nx, ny = round(0.70 / step), round(0.28 / step)
    lon = west + (np.arange(nx) + 0.5) * step
    lat = north - (np.arange(ny) + 0.5) * step
    gx, gy = np.meshgrid((lon - LON0) * KM_LON, (lat - LAT0) * KM_LAT)
    last_known = np.exp(-((gx + 14.0) ** 2 + (gy - 1.0) ** 2) / (2 * 4.0**2))
    drift = np.exp(-((gy - 0.5 * np.tanh((gx + 5.0) / 8.0)) ** 2) / (2 * 3.0**2))
    drift *= 1.0 / (1.0 + np.exp(-(gx + 14.0) / 4.0))
    blob = 0.3 * last_known + 0.12 * drift
    transform = Affine(step, 0.0, west, 0.0, -step, north)
    for name, values in (("prior_lo.tif", 0.5 * blob), ("prior_hi.tif", np.minimum(1.0, blob))):
        profile = {"driver": "GTiff", "height": ny, "width": nx, "count": 1,
                   "dtype": "float32", "crs": "EPSG:4326", "transform": transform,
                   "nodata": -1.0, "compress": "deflate"}  # fmt: skip
        with rasterio.open(HERE / name, "w", **profile) as dst:
            dst.write(values.astype(np.float32), 1)
    print(f"wrote area.geojson, no_fly.geojson, prior_lo.tif, prior_hi.tif to {HERE}")


if __name__ == "__main__":
    main()
