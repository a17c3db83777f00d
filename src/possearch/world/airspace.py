"""Airspace: the zones a drone must not fly over, and the exact test of a path against them
(SPEC §11.3).

The zones are polygons in grid metres, from ``area.no_fly_file`` (GeoJSON polygons in
WGS84 on an area placed on the Earth, or a ``.npy`` cell mask of the grid's shape, True =
no-fly) and, with ``planner.stay_over_active``, every inactive cell. An action is
inadmissible when its flyable polyline (:mod:`possearch.world.flight`: the chords within
``plan.max_chord_error_m`` of its arc) meets a zone, boundary included.

The test is exact on the polyline: a segment meets a set of polygons if and only if it meets
one of their edges (closed segments, collinear overlap included) or one of its ends lies
inside a polygon; a drone's current pose is checked once, then each chord against every edge.
Zones are merged (their union) before their rings become edges, so the crossing-number test
of a point is the union's. A cell mask's zone is the union of its closed cells (a path that
touches a no-fly cell's side is refused: the conservative reading of "boundary included").
The compiled kernels have a NumPy oracle in the tests (shapely's ``intersects``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import cached_property

import numpy as np
from numpy.typing import NDArray

from possearch._jit import njit
from possearch.world.flight import chord_count
from possearch.world.motion import ActionSet


@njit(cache=True)
def _orient(ax, ay, bx, by, cx, cy):
    v = (bx - ax) * (cy - ay) - (by - ay) * (cx - ax)
    return 0 if v == 0.0 else (1 if v > 0.0 else -1)


@njit(cache=True)
def _on(ax, ay, bx, by, cx, cy):
    """c (collinear with a-b) lies within the closed box of a-b."""
    return min(ax, bx) <= cx <= max(ax, bx) and min(ay, by) <= cy <= max(ay, by)


@njit(cache=True)
def segment_hits(ax, ay, bx, by, edges):
    """Whether the closed segment a-b meets any edge ``(x0, y0, x1, y1)`` of ``edges``."""
    lo_x, hi_x = min(ax, bx), max(ax, bx)
    lo_y, hi_y = min(ay, by), max(ay, by)
    for e in range(edges.shape[0]):
        cx, cy, dx, dy = edges[e, 0], edges[e, 1], edges[e, 2], edges[e, 3]
        if max(cx, dx) < lo_x or min(cx, dx) > hi_x or max(cy, dy) < lo_y or min(cy, dy) > hi_y:
            continue
        o1 = _orient(ax, ay, bx, by, cx, cy)
        o2 = _orient(ax, ay, bx, by, dx, dy)
        o3 = _orient(cx, cy, dx, dy, ax, ay)
        o4 = _orient(cx, cy, dx, dy, bx, by)
        if o1 != o2 and o3 != o4:
            return True
        if o1 == 0 and _on(ax, ay, bx, by, cx, cy):
            return True
        if o2 == 0 and _on(ax, ay, bx, by, dx, dy):
            return True
        if o3 == 0 and _on(cx, cy, dx, dy, ax, ay):
            return True
        if o4 == 0 and _on(cx, cy, dx, dy, bx, by):
            return True
    return False


@njit(cache=True)
def point_inside(x, y, edges):
    """Crossing number of a ray to +x against the rings' edges: inside the union (a point on
    an edge may go either way; :func:`segment_hits` catches it)."""
    inside = False
    for e in range(edges.shape[0]):
        x0, y0, x1, y1 = edges[e, 0], edges[e, 1], edges[e, 2], edges[e, 3]
        if (y0 > y) != (y1 > y):
            xc = x0 + (y - y0) * (x1 - x0) / (y1 - y0)
            if xc > x:
                inside = not inside
    return inside


@njit(cache=True)
def action_clear(x, y, th, a, sub_half, sub_chord, n_sub, edges):
    """Whether action ``a``'s polyline from ``(x, y, th)`` meets no edge (its start is
    assumed outside the zones: the caller checks the current pose once)."""
    px, py = x, y
    for i in range(n_sub[a]):
        qx = x + sub_chord[a, i] * math.cos(th + sub_half[a, i])
        qy = y + sub_chord[a, i] * math.sin(th + sub_half[a, i])
        if segment_hits(px, py, qx, qy, edges):
            return False
        px, py = qx, qy
    return True


@njit(cache=True)
def clear_mask(x, y, th, sub_half, sub_chord, n_sub, edges):
    """:func:`action_clear` of every action from one pose (all False from inside a zone)."""
    n = n_sub.shape[0]
    out = np.zeros(n, dtype=np.bool_)
    if point_inside(x, y, edges):
        return out
    for a in range(n):
        out[a] = action_clear(x, y, th, a, sub_half, sub_chord, n_sub, edges)
    return out


def mask_edges(mask: NDArray[np.bool_], cell_m: float) -> NDArray[np.float64]:
    """The boundary of the union of a mask's closed cells (``(ny, nx)``, row 0 southern) as
    edges ``(x0, y0, x1, y1)``, collinear runs merged (a loop per ring: the crossing number
    of a point is the union's)."""
    m = np.asarray(mask, dtype=bool)
    ny, nx = m.shape
    return _grid_edges(m, np.arange(nx + 1) * cell_m, np.arange(ny + 1) * cell_m)


def _grid_edges(m: NDArray[np.bool_], xs: NDArray[np.float64], ys: NDArray[np.float64]):
    """:func:`mask_edges` on a rectilinear grid whose column ``i`` spans ``xs[i]..xs[i+1]``
    and row ``j`` spans ``ys[j]..ys[j+1]``."""
    ny, nx = m.shape
    pad = np.zeros((ny + 2, nx + 2), dtype=bool)
    pad[1:-1, 1:-1] = m
    xl, yl = xs.tolist(), ys.tolist()
    edges: list[tuple[float, float, float, float]] = []
    # horizontal sides: between rows j-1 and j (y = ys[j]), where exactly one is a zone
    h = pad[1:, 1:-1] != pad[:-1, 1:-1]  # (ny + 1, nx)
    for j in range(ny + 1):
        for i0, i1 in _runs(h[j]):
            edges.append((xl[i0], yl[j], xl[i1], yl[j]))
    v = pad[1:-1, 1:] != pad[1:-1, :-1]  # (ny, nx + 1): between columns i-1 and i
    for i in range(nx + 1):
        for j0, j1 in _runs(v[:, i]):
            edges.append((xl[i], yl[j0], xl[i], yl[j1]))
    return np.asarray(edges, dtype=np.float64).reshape(-1, 4)


def grown_mask_edges(mask: NDArray[np.bool_], cell_m: float, margin_m: float):
    """The edges of a mask's closed cells grown by ``margin_m`` in the maximum norm (each
    cell's box widened by the margin on every side, then their union): a superset of the
    cells grown by the margin in the Euclidean norm, so a path clear of it stays further than
    the margin from every cell. Computed on the grid of the lines ``i c - margin`` and
    ``i c + margin`` (no shapely needed)."""
    m = np.asarray(mask, dtype=bool)
    ny, nx = m.shape
    if margin_m <= 0.0:
        return mask_edges(m, cell_m)

    def lines(n: int) -> tuple[NDArray[np.float64], NDArray[np.int64], NDArray[np.int64]]:
        # the refined lines, and per refined interval the range of cells whose widened
        # interval [i c - margin, (i + 1) c + margin] holds its midpoint
        k = np.arange(n + 1) * cell_m
        xs = np.unique(np.concatenate([k - margin_m, k + margin_m]))
        mid = 0.5 * (xs[:-1] + xs[1:])
        lo = np.ceil((mid - margin_m) / cell_m - 1.0).astype(np.int64)  # (i + 1) c + m >= mid
        hi = np.floor((mid + margin_m) / cell_m).astype(np.int64)  # i c - m <= mid
        return xs, np.clip(lo, 0, n), np.clip(hi, -1, n - 1)

    xs, xlo, xhi = lines(nx)
    ys, ylo, yhi = lines(ny)
    # any cell of the mask in the block [ylo..yhi] x [xlo..xhi]: 2-D prefix sums
    c = np.zeros((ny + 1, nx + 1), dtype=np.int64)
    c[1:, 1:] = np.cumsum(np.cumsum(m, axis=0), axis=1)
    j0, j1 = ylo[:, None], yhi[:, None] + 1
    i0, i1 = xlo[None, :], xhi[None, :] + 1
    ok = (j1 > j0) & (i1 > i0)
    j1, i1 = np.maximum(j1, j0), np.maximum(i1, i0)
    count = c[j1, i1] - c[j0, i1] - c[j1, i0] + c[j0, i0]
    return _grid_edges(ok & (count > 0), xs, ys)


def grown_polygon_edges(geometry, margin_m: float) -> NDArray[np.float64]:
    """The edges of a shapely geometry grown by ``margin_m``: its buffer with round joins of
    8 segments a quarter circle, at the radius whose polygon holds the true circle of radius
    ``margin_m`` (``margin / cos(pi / 32)``), so the edges bound a superset of the Euclidean
    growth."""
    if margin_m <= 0.0:
        return polygon_edges(geometry)
    return polygon_edges(geometry.buffer(margin_m / math.cos(math.pi / 32.0), quad_segs=8))


def _runs(flags: NDArray[np.bool_]) -> list[tuple[int, int]]:
    d = np.diff(np.concatenate([[0], flags.astype(np.int8), [0]]))
    return list(zip(np.flatnonzero(d == 1).tolist(), np.flatnonzero(d == -1).tolist(),
                    strict=True))  # fmt: skip


def cells_geometry(mask: NDArray[np.bool_], cell_m: float):
    """The union of a mask's closed cells as a shapely geometry (empty without cells)."""
    import shapely

    j, i = np.nonzero(mask)
    boxes = shapely.box(i * cell_m, j * cell_m, (i + 1) * cell_m, (j + 1) * cell_m)
    return shapely.union_all(boxes) if boxes.size else shapely.Polygon()


def polygon_edges(geometry) -> NDArray[np.float64]:
    """Every ring's edges of a shapely (Multi)Polygon, ``(x0, y0, x1, y1)``."""
    out = []
    for poly in getattr(geometry, "geoms", [geometry]):
        if poly.is_empty:
            continue
        for ring in (poly.exterior, *poly.interiors):
            c = np.asarray(ring.coords)[:, :2]
            out.append(np.column_stack([c[:-1], c[1:]]))
    return np.concatenate(out) if out else np.zeros((0, 4))


@dataclass(frozen=True, eq=False)
class Airspace:
    """The no-fly zones of a scenario: the edges every path is tested against in grid
    metres (the rings of the zones' union grown by ``max_chord_error_m``: a written chord
    clear of them keeps the flown arc, which lies within that distance of its chords, out of
    the zones too; SPEC §11.3), the zones themselves as shapely geometry in grid metres
    (``zones_wkb``; figures, exports, oracles), and the action set's polyline offsets for
    the compiled test."""

    edges: NDArray[np.float64]
    zones_wkb: bytes | None
    actions: ActionSet
    speed: float
    max_chord_error_m: float

    @cached_property
    def offsets(self) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.int64]]:
        """Per action, the polyline's points after the start as ``(half angle, chord)``
        from the start pose (``x + chord cos(th + half)``), padded; and their number."""
        acts, v, e = self.actions, self.speed, self.max_chord_error_m
        per: list[NDArray[np.float64]] = []
        for om, du in zip(acts.omega.tolist(), acts.duration.tolist(), strict=True):
            times: list[float] = []
            t0 = 0.0
            for ts in acts.scan_times(du).tolist():
                n = chord_count(om, ts - t0, v, e)
                times += [t0 + (ts - t0) * i / n for i in range(1, n + 1)]
                t0 = ts
            per.append(np.asarray(times))
        n_sub = np.array([t.size for t in per], dtype=np.int64)
        half = np.zeros((len(per), int(n_sub.max())))
        chord = np.zeros_like(half)
        for a, (t, om) in enumerate(zip(per, acts.omega.tolist(), strict=True)):
            h = 0.5 * om * t
            half[a, : t.size] = h
            chord[a, : t.size] = v * t * np.sinc(h / np.pi)
        return half, chord, n_sub

    def clear(self, x: float, y: float, th: float) -> NDArray[np.bool_]:
        """Whether each action's polyline from ``(x, y, th)`` stays out of every zone."""
        half, chord, n_sub = self.offsets
        return clear_mask(float(x), float(y), float(th), half, chord, n_sub, self.edges)

    def path_clear(self, xy: NDArray[np.float64]) -> bool:
        """Whether a polyline ``(n, 2)`` meets no zone (its first point outside them)."""
        if point_inside(float(xy[0, 0]), float(xy[0, 1]), self.edges):
            return False
        for (ax, ay), (bx, by) in zip(xy[:-1].tolist(), xy[1:].tolist(), strict=True):
            if segment_hits(ax, ay, bx, by, self.edges):
                return False
        return True


#: the zone-free arguments of the compiled kernels that honour no-fly zones
NO_ZONES = (np.zeros((1, 1)), np.zeros((1, 1)), np.zeros(1, dtype=np.int64), np.zeros((0, 4)))


def kernel_args(
    airspace: Airspace | None,
) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.int64], NDArray[np.float64]]:
    """``(sub_half, sub_chord, n_sub, edges)`` for the compiled kernels that honour the
    zones (:attr:`Airspace.offsets` and the edges); :data:`NO_ZONES`, no edge, without."""
    if airspace is None:
        return NO_ZONES
    sub_half, sub_chord, n_sub = airspace.offsets
    return sub_half, sub_chord, n_sub, airspace.edges
