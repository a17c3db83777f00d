"""A search area from a GeoJSON polygon in WGS84 (SPEC §10.9).

The polygon (holes allowed; a MultiPolygon, or a Feature / FeatureCollection of them) is
projected to a local metric CRS: the UTM zone of its centroid (the standard 6-degree zones,
no Norway / Svalbard exceptions) unless ``area.epsg`` names another projected CRS in metres.
The grid is the polygon's bounding box in that CRS, cut into cells of ``cell_size_m`` from
its south-west corner (the last column and row reach past the box, unless the box is within
0.1 % of a cell of whole cells); a cell is active when
its centre lies strictly inside the polygon. GeoJSON edges are straight in longitude and
latitude, so they are densified to 0.01 degree before projecting.

Grid coordinates stay local metres from the south-west corner (the core knows nothing
else); :class:`GeoFrame` holds the CRS and that corner, and converts both ways.
"""

from __future__ import annotations

import json
import math
import warnings
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from possearch.errors import ConfigError
from possearch.files import GEOJSON_BYTES, InputFileError, check_nesting, read_input_text
from possearch.geo import require

KEY = "area.polygon_file"
#: the largest longitude span a polygon may have in one UTM zone without ``area.epsg``
MAX_UTM_SPAN_DEG = 12.0


@dataclass(frozen=True)
class GeoFrame:
    """Where the grid lies on the Earth: a projected CRS and the grid's south-west corner."""

    epsg: int
    x0: float  # projected easting of the grid's west edge, metres
    y0: float  # projected northing of the grid's south edge, metres
    nx: int
    ny: int
    cell_m: float
    mask: NDArray[np.bool_]  # (ny, nx), row 0 southern
    polygon_wkb: bytes  # the projected polygon, local grid metres (for figures and checks)
    lonlat_wkb: bytes  # the polygon as read, WGS84

    @property
    def polygon(self) -> Any:
        """The area in local grid metres (a shapely geometry)."""
        return require(KEY, "shapely").from_wkb(self.polygon_wkb)

    def _transformer(self, inverse: bool) -> Any:
        pyproj = require(KEY, "pyproj")
        a, b = "EPSG:4326", f"EPSG:{self.epsg}"
        return pyproj.Transformer.from_crs(b if inverse else a, a if inverse else b, always_xy=True)

    def to_local(self, lon, lat) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """WGS84 longitude / latitude (degrees) to grid metres."""
        e, n = self._transformer(False).transform(np.asarray(lon, float), np.asarray(lat, float))
        return np.asarray(e) - self.x0, np.asarray(n) - self.y0

    def to_lonlat(self, x, y) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """Grid metres to WGS84 longitude / latitude (degrees)."""
        t = self._transformer(True)
        lon, lat = t.transform(np.asarray(x, float) + self.x0, np.asarray(y, float) + self.y0)
        return np.asarray(lon), np.asarray(lat)

    def contains(self, x: float, y: float) -> bool:
        """True if the grid point lies inside the polygon (boundary included)."""
        shapely = require(KEY, "shapely")
        return bool(shapely.intersects_xy(self.polygon, x, y))

    def transform(self) -> Any:
        """The rasterio affine transform of the grid as a north-up raster (row 0 northern)."""
        return north_up(self.x0, self.y0 + self.ny * self.cell_m, self.cell_m)


def north_up(west: float, north: float, pixel_m: float) -> Any:
    """The affine transform of a north-up raster (rasterio's ``from_origin`` without its
    deprecated ``*`` on affines)."""
    affine = require(KEY, "affine")
    return affine.Affine(pixel_m, 0.0, west, 0.0, -pixel_m, north)


def utm_epsg(lon: float, lat: float) -> int:
    """EPSG code of the standard UTM zone (WGS84) holding a point."""
    zone = min(60, int(math.floor((lon + 180.0) / 6.0)) + 1)
    return (32600 if lat >= 0.0 else 32700) + zone


def read_polygon(path: str, key: str = KEY) -> Any:
    """The polygon of a GeoJSON file as a valid shapely (Multi)Polygon in WGS84."""
    shapely = require(key, "shapely")
    geometry = require(key, "shapely.geometry")
    validation = require(key, "shapely.validation")
    try:
        text = read_input_text(path, GEOJSON_BYTES)
        check_nesting(text)
    except InputFileError as exc:
        expected = (
            "an existing GeoJSON file" if exc.problem == "file not found" else "a GeoJSON file"
        )
        raise ConfigError(key, exc.problem, path, expected) from None
    try:
        data = json.loads(text)
    except (json.JSONDecodeError, RecursionError) as exc:
        reason = " ".join(str(exc).split())[:100]
        raise ConfigError(key, f"not readable GeoJSON ({reason})", path, "a GeoJSON file") from None
    parts = list(_geometries(data, path, key))
    if not parts:
        raise ConfigError(key, "holds no polygon", path, "a Polygon or MultiPolygon")
    vertices = 0
    for g in parts:
        vertices += _check_rings(g, path, key)
        if vertices > MAX_VERTICES:
            raise ConfigError(key, f"more than {MAX_VERTICES} vertices (it would take minutes "
                              "to mask the grid)", path,
                              "a simplified polygon (e.g. ogr2ogr -simplify, or shapely's "
                              "simplify)")  # fmt: skip
    shapes = []
    for g in parts:
        try:
            shapes.append(geometry.shape(g))
        except Exception as exc:  # shapely's errors for malformed rings vary by version
            reason = " ".join(str(exc).split())[:100]
            raise ConfigError(key, f"malformed coordinates ({reason})", path, "") from None
    poly = shapes[0] if len(shapes) == 1 else shapely.union_all(shapes)
    if poly.is_empty:
        raise ConfigError(key, "empty polygon", path, "a polygon with an area")
    coords = shapely.get_coordinates(poly)
    bad = ~((np.abs(coords[:, 0]) <= 180.0) & (np.abs(coords[:, 1]) <= 90.0))
    if bad.any():
        lon, lat = coords[int(np.argmax(bad))]
        raise ConfigError(
            key,
            f"coordinate ({lon:g}, {lat:g}) is not a WGS84 longitude, latitude",
            path,
            "longitude in [-180, 180], latitude in [-90, 90] (GeoJSON order: lon, lat)",
        )
    if not poly.is_valid:
        raise ConfigError(
            key, f"invalid polygon ({validation.explain_validity(poly)})", path, "a simple polygon"
        )
    if poly.area == 0.0:
        raise ConfigError(key, "empty polygon (no area)", path, "a polygon with an area")
    return poly


#: a box of more cells than this with less than this share of them in the area is warned of
SPARSE_CELLS = 1_000_000
SPARSE_SHARE = 0.05
#: the most polygon vertices an area may have (10^6 took 65 s to mask in 0.2)
MAX_VERTICES = 200_000


def _check_rings(g: dict[str, Any], path: str, key: str = KEY) -> int:
    """RFC 7946 where it matters: every position two or three numbers (a third, the
    altitude, is ignored), every ring closed (its last position its first) and of at least
    four positions. Returns the number of positions."""
    coords = g.get("coordinates")
    polys = [coords] if g.get("type") == "Polygon" else coords
    if not isinstance(polys, list):
        raise ConfigError(key, "malformed coordinates (not an array)", path, "")
    n = 0
    for pi, poly in enumerate(polys):
        if not isinstance(poly, list) or not poly:
            raise ConfigError(key, f"malformed coordinates (polygon {pi} holds no ring)", path, "")
        for ri, ring in enumerate(poly):
            where = f"ring {ri} of polygon {pi}"
            if not isinstance(ring, list) or len(ring) < 4:
                raise ConfigError(
                    key, f"{where} has fewer than 4 positions", path,
                    "a closed ring: at least 4 positions, the last the first",
                )  # fmt: skip
            for vi, pos in enumerate(ring):
                ok = isinstance(pos, list) and len(pos) in (2, 3)
                ok = ok and all(isinstance(v, int | float) and not isinstance(v, bool) for v in pos)
                if not ok or not all(math.isfinite(v) for v in pos):
                    raise ConfigError(
                        key, f"position {vi} of {where} is not two or three numbers",
                        _clip(pos), "[longitude, latitude] numbers (RFC 7946)",
                    )  # fmt: skip
            if ring[0][:2] != ring[-1][:2]:
                raise ConfigError(key, f"{where} is not closed (its last position is not its "
                                  "first)", path, "a closed ring (RFC 7946 3.1.6)")  # fmt: skip
            n += len(ring)
    return n


def _clip(value: Any) -> str:
    text = json.dumps(value)
    return text if len(text) <= 60 else text[:57] + "..."


def _geometries(data: Any, path: str, key: str = KEY):
    kind = data.get("type") if isinstance(data, dict) else None
    if kind in ("Polygon", "MultiPolygon"):
        yield data
    elif kind == "Feature":
        yield from _geometries(data.get("geometry"), path, key)
    elif kind == "FeatureCollection":
        for f in data.get("features") or []:
            yield from _geometries(f, path, key)
    else:
        raise ConfigError(
            key,
            f"not a GeoJSON Polygon or MultiPolygon (type {kind!r})",
            path,
            "a Polygon, MultiPolygon, or a Feature(Collection) of them",
        )


def load_area(path: str, cell_m: float, epsg: int | None, max_cells: int) -> GeoFrame:
    """Read, check and project a polygon; the grid's frame and mask (SPEC §10.9)."""
    shapely = require(KEY, "shapely")
    pyproj = require(KEY, "pyproj")
    poly = read_polygon(path)
    lon0, lat0, lon1, lat1 = poly.bounds
    if epsg is None:
        if lon1 - lon0 > MAX_UTM_SPAN_DEG or not -80.0 <= lat0 <= lat1 <= 84.0:
            raise ConfigError(
                KEY,
                f"too large for one UTM zone (longitudes {lon0:g}..{lon1:g}, latitudes "
                f"{lat0:g}..{lat1:g})",
                path,
                f"a span of at most {MAX_UTM_SPAN_DEG:g} degrees within latitude -80..84, "
                "or area.epsg",
            )
        c = poly.centroid
        epsg = utm_epsg(c.x, c.y)
    try:
        crs = pyproj.CRS.from_epsg(epsg)
    except pyproj.exceptions.CRSError:
        raise ConfigError("area.epsg", "unknown EPSG code", epsg, "a projected CRS") from None
    unit = crs.axis_info[0].unit_name if crs.axis_info else ""
    if not crs.is_projected or unit not in ("metre", "meter"):
        raise ConfigError(
            "area.epsg", f"not a projected CRS in metres ({crs.name})", epsg, "e.g. a UTM zone"
        )
    t = pyproj.Transformer.from_crs("EPSG:4326", crs, always_xy=True)
    dense = shapely.segmentize(poly, 0.01)
    projected = shapely.transform(
        dense, lambda xy: np.column_stack(t.transform(xy[:, 0], xy[:, 1]))
    )
    if not np.all(np.isfinite(shapely.get_coordinates(projected))):
        raise ConfigError(KEY, f"cannot be projected to EPSG:{epsg}", path, "another area.epsg")
    x0, y0, x1, y1 = projected.bounds
    # whole cells covering the box; a side within 0.1 % of a cell of a whole number of
    # cells (projection rounding, centimetres) does not add a column or row
    nx = max(1, math.ceil((x1 - x0) / cell_m - 1e-3))
    ny = max(1, math.ceil((y1 - y0) / cell_m - 1e-3))
    if nx * ny > max_cells:
        raise ConfigError(
            "area.cell_size_m",
            f"the polygon's box needs {nx} x {ny} cells",
            cell_m,
            f"at most {max_cells:.0e} cells (larger cells)",
        )
    local = require(KEY, "shapely.affinity").translate(projected, -x0, -y0)
    xs = (np.arange(nx) + 0.5) * cell_m
    ys = (np.arange(ny) + 0.5) * cell_m
    gx, gy = np.meshgrid(xs, ys)
    shapely.prepare(local)  # an index of the edges: the mask of a fine shore in seconds
    mask = np.asarray(shapely.contains_xy(local, gx, gy), dtype=bool)
    if not mask.any():
        raise ConfigError(
            "area.cell_size_m",
            "no cell centre lies inside the polygon",
            cell_m,
            f"cells smaller than the polygon ({x1 - x0:.0f} m x {y1 - y0:.0f} m)",
        )
    active = int(mask.sum())
    if nx * ny > SPARSE_CELLS and active < SPARSE_SHARE * nx * ny:
        warnings.warn(
            f"{KEY}: the polygon's box holds {nx * ny} cells of which {active} "
            f"({100.0 * active / (nx * ny):.2g} %) are in the area: every step costs in "
            "proportion to the box, so this will be slow (parts far apart, say Europe and "
            "Australia in one MultiPolygon): search each part as its own area",
            UserWarning,
            stacklevel=2,
        )
    return GeoFrame(int(epsg), float(x0), float(y0), nx, ny, float(cell_m), mask,
                    shapely.to_wkb(local), shapely.to_wkb(poly))  # fmt: skip


ORIGIN_KEY = "area.origin_lon"


def place_rectangle(origin_lon: float, origin_lat: float, nx: int, ny: int,
                    cell_m: float) -> GeoFrame:  # fmt: skip
    """A rectangle in metres placed on the Earth (SPEC §11.3): its south-west corner at
    ``(origin_lon, origin_lat)``, x and y along the grid axes of the origin's UTM zone."""
    pyproj = require(ORIGIN_KEY, "pyproj")
    shapely = require(ORIGIN_KEY, "shapely")
    epsg = utm_epsg(origin_lon, origin_lat)
    fwd = pyproj.Transformer.from_crs("EPSG:4326", f"EPSG:{epsg}", always_xy=True)
    x0, y0 = fwd.transform(origin_lon, origin_lat)
    if not (math.isfinite(x0) and math.isfinite(y0)):
        raise ConfigError(ORIGIN_KEY, "cannot be projected", (origin_lon, origin_lat),
                          "a longitude, latitude away from the poles")  # fmt: skip
    width, height = nx * cell_m, ny * cell_m
    box = shapely.box(0.0, 0.0, width, height)
    # the box's edges densified to about 1 km before going back to lon/lat
    ring = np.asarray(shapely.segmentize(box, max(1000.0, max(width, height) / 200.0))
                      .exterior.coords)  # fmt: skip
    inv = pyproj.Transformer.from_crs(f"EPSG:{epsg}", "EPSG:4326", always_xy=True)
    lon, lat = inv.transform(ring[:, 0] + x0, ring[:, 1] + y0)
    lonlat = shapely.Polygon(np.column_stack([lon, lat]))
    return GeoFrame(epsg, float(x0), float(y0), nx, ny, float(cell_m),
                    np.ones((ny, nx), dtype=bool), shapely.to_wkb(box),
                    shapely.to_wkb(lonlat))  # fmt: skip


NO_FLY_KEY = "area.no_fly_file"


def no_fly_zones(path: str, frame: GeoFrame) -> Any:
    """The no-fly polygons of a GeoJSON file (WGS84) in grid metres, merged (SPEC §11.3)."""
    shapely = require(NO_FLY_KEY, "shapely")
    zones = read_polygon(path, NO_FLY_KEY)
    pyproj = require(NO_FLY_KEY, "pyproj")
    fwd = pyproj.Transformer.from_crs("EPSG:4326", f"EPSG:{frame.epsg}", always_xy=True)
    # edges straight in lon/lat, densified as the area's are
    dense = shapely.segmentize(zones, 0.01)
    projected = shapely.transform(
        dense, lambda c: np.column_stack(fwd.transform(c[:, 0], c[:, 1])) - [frame.x0, frame.y0]
    )
    if not np.all(np.isfinite(shapely.get_coordinates(projected))):
        raise ConfigError(NO_FLY_KEY, "cannot be projected to the area's CRS", path,
                          "zones near the area")  # fmt: skip
    return shapely.make_valid(projected)
