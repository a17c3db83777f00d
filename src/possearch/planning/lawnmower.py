"""The lawnmower (boustrophedon) pattern that search crews fly (SPEC §10.6).

Lanes parallel to ``planner.lane_heading_deg`` (default: along the longer side of the
area's bounding box), ``planner.lane_spacing_m`` apart (default: twice the range at which
the lower band curve falls to 0.5), the first half a spacing from the edge. Each lane's two
waypoints are inset from the area's edges by the tightest turn radius ``v / max|omega|``,
so that the turn between lanes stays inside. The drone flies only actions of its action
set: at each step the admissible action whose end pose is nearest the current waypoint
(ties as SPEC §5); a waypoint within one turn radius counts as reached. The pattern starts
at the lane nearest the start pose, entered at its nearer end, and goes lane by lane;
after its last lane the pattern starts again in reverse, offset by half a spacing, and so
on, alternating. The belief model only estimates; it does not steer.

**No-fly zones** (SPEC §11.3). Each lane is cut into the pieces that lie outside the zones
grown by one turn radius (so that a piece's ends, and the turn onto the next, are flyable
clear of the zone), and a lane's pieces are flown one after the other in the lane's
direction of flight, as separate lanes. Between pieces, and wherever the zone stands between
the drone and its waypoint, the control is the same (the admissible action whose end pose is
nearest the waypoint): the admissibility rule keeps every polyline out of the zone, so the
drone slides along the zone's edge toward the waypoint. A waypoint the drone has not reached
within :data:`DETOUR_STEPS` steps (a zone it cannot slide around: a concave pocket) is
skipped, and the pattern goes on from the next one; the pieces need shapely (without it the
lanes are not cut, and the control alone keeps the drone out of the zones).
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray

from possearch.planning.base import Plan, PlanView, end_poses, pick
from possearch.world.grid import Grid
from possearch.world.sensor import Curve, range_grid

Waypoints = list[tuple[float, float]]
#: steps after which a waypoint not yet reached is skipped (only with no-fly zones)
DETOUR_STEPS = 60


def half_range(curve: Curve, max_range_m: float) -> float:
    """The first range at which ``curve`` falls to 0.5 (linear between grid points), or
    ``max_range_m`` when it stays above."""
    d = range_grid(max_range_m, 20_001)
    v = curve(d)
    below = np.nonzero(v <= 0.5)[0]
    if below.size == 0:
        return max_range_m
    i = int(below[0])
    if i == 0:
        return 0.0
    return float(d[i - 1] + (v[i - 1] - 0.5) / (v[i - 1] - v[i]) * (d[i] - d[i - 1]))


def lanes(
    grid: Grid, heading: float, spacing: float, offset: float, inset: float
) -> list[tuple[tuple[float, float], tuple[float, float]]]:
    """The lanes across the area's bounding box: lines of direction ``heading`` at
    perpendicular positions ``v_min + offset + i spacing`` (``< v_max``), each as its two
    waypoints inset by ``inset`` along the lane from where it meets the box (a lane shorter
    than ``2 inset`` is one waypoint, its middle, twice). In order of increasing v."""
    u = (math.cos(heading), math.sin(heading))
    n = (-math.sin(heading), math.cos(heading))
    w, h = grid.width_m, grid.height_m
    corners = [(0.0, 0.0), (w, 0.0), (0.0, h), (w, h)]
    vs = [x * n[0] + y * n[1] for x, y in corners]
    v_min, v_max = min(vs), max(vs)
    out = []
    v = v_min + offset
    while v < v_max - 1e-9:
        base = (v * n[0], v * n[1])
        lo, hi = -math.inf, math.inf
        for k, extent in ((0, w), (1, h)):  # slab intersection along u
            if abs(u[k]) < 1e-15:
                if not 0.0 <= base[k] <= extent:
                    lo, hi = 1.0, 0.0
                continue
            a, b = (0.0 - base[k]) / u[k], (extent - base[k]) / u[k]
            lo, hi = max(lo, min(a, b)), min(hi, max(a, b))
        if hi >= lo:
            if hi - lo > 2.0 * inset:
                s0, s1 = lo + inset, hi - inset
            else:
                s0 = s1 = 0.5 * (lo + hi)
            p0 = (base[0] + s0 * u[0], base[1] + s0 * u[1])
            p1 = (base[0] + s1 * u[0], base[1] + s1 * u[1])
            out.append((p0, p1))
        v += spacing
    return out


def cut_lanes(lane_list, zones_wkb: bytes | None, margin: float):
    """Each lane as the list of its pieces outside the zones grown by ``margin``, in the
    lane's own direction (from its first waypoint to its second); a lane without a piece
    left is dropped. Without zones, each lane is its single piece."""
    if zones_wkb is None:
        return [[lane] for lane in lane_list]
    import shapely

    grown = shapely.from_wkb(zones_wkb).buffer(margin)
    out = []
    for a, b in lane_list:
        if a == b:
            if not shapely.intersects_xy(grown, *a):
                out.append([(a, b)])
            continue
        rest = shapely.LineString([a, b]).difference(grown)
        pieces = []
        for part in getattr(rest, "geoms", [rest]):
            if part.is_empty or part.length <= 0.0:
                continue
            c = np.asarray(part.coords)
            p, q = (float(c[0, 0]), float(c[0, 1])), (float(c[-1, 0]), float(c[-1, 1]))
            if math.dist(a, q) < math.dist(a, p):
                p, q = q, p
            pieces.append((math.dist(a, p), (p, q)))
        if pieces:
            out.append([piece for _, piece in sorted(pieces)])
    return out


def pattern(lane_list, x: float, y: float) -> Waypoints:
    """Waypoints of one pass over ``lane_list`` from position (x, y): from the lane nearest
    the position (its nearer end first) lane by lane to the far side, then any lanes left
    on the near side, alternating the direction of flight (boustrophedon)."""
    if not lane_list:
        return []
    if isinstance(lane_list[0], list):
        return _piece_pattern(lane_list, x, y)
    order = _lane_order([_segment_distance(x, y, a, b) for a, b in lane_list])
    out: Waypoints = []
    here = (x, y)
    for j, lane in enumerate(order):
        a, b = lane_list[lane]
        if j == 0:
            first = a if math.dist(here, a) <= math.dist(here, b) else b
        else:
            first = a if math.dist(out[-1], a) <= math.dist(out[-1], b) else b
        second = b if first is a else a
        out += [first, second]
    return out


def _piece_pattern(cut, x: float, y: float) -> Waypoints:
    """:func:`pattern` over lanes cut into pieces: the same lane order and alternation,
    each lane's pieces flown in order along its direction of flight."""
    order = _lane_order([min(_segment_distance(x, y, a, b) for a, b in p) for p in cut])
    out: Waypoints = []
    here = (x, y)
    for lane in order:
        pieces = cut[lane]
        start, end = pieces[0][0], pieces[-1][1]
        ref = out[-1] if out else here
        forward = math.dist(ref, start) <= math.dist(ref, end)
        seq = pieces if forward else [(b, a) for a, b in reversed(pieces)]
        for a, b in seq:
            out += [a, b]
    return out


def _lane_order(dist: list[float]) -> list[int]:
    """The order of the lanes from the nearest (``dist``: each lane's distance from the
    drone) to the far side, then those left on the near side."""
    i0 = int(np.argmin(dist))
    n = len(dist)
    up = list(range(i0, n)) + list(range(i0 - 1, -1, -1))
    down = list(range(i0, -1, -1)) + list(range(i0 + 1, n))
    return up if (n - 1 - i0) >= i0 else down


def _segment_distance(x, y, a, b) -> float:
    ax, ay = a
    bx, by = b
    dx, dy = bx - ax, by - ay
    L = dx * dx + dy * dy
    t = 0.0 if L == 0 else max(0.0, min(1.0, ((x - ax) * dx + (y - ay) * dy) / L))
    return math.hypot(x - (ax + t * dx), y - (ay + t * dy))


class LawnmowerPlanner:
    """SPEC §10.6. One instance flies one mission; each drone of a fleet keeps its own
    place in the pattern (all fly the same lanes, starting from their nearest)."""

    def __init__(
        self,
        grid: Grid,
        speed: float,
        turn_radius: float,
        spacing: float,
        heading: float | None = None,
        zones_wkb: bytes | None = None,
    ) -> None:
        self.grid = grid
        self.speed = speed
        longer = 0.0 if grid.width_m >= grid.height_m else math.pi / 2
        self.heading = longer if heading is None else heading
        self.spacing = float(spacing)
        self.radius = float(turn_radius) if math.isfinite(turn_radius) else self.spacing / 2
        inset = self.radius if math.isfinite(turn_radius) else 0.0
        passes = (
            lanes(grid, self.heading, self.spacing, self.spacing / 2, inset),
            lanes(grid, self.heading, self.spacing, self.spacing, inset),
        )
        self.zoned = zones_wkb is not None
        self.passes = (
            tuple(cut_lanes(p, zones_wkb, self.radius) for p in passes) if self.zoned else passes
        )
        self.route: dict[int, tuple[Waypoints, int, int]] = {}  # drone -> (waypoints, next, pass)
        self.waiting: dict[int, int] = {}  # drone -> steps spent on its current waypoint

    def waypoint(self, drone: int, x: float, y: float) -> tuple[float, float]:
        """The drone's current waypoint, advancing past those within one turn radius."""
        if drone not in self.route:
            self.route[drone] = (pattern(self.passes[0], x, y), 0, 0)
        points, i, p = self.route[drone]
        for _ in range(10_000):  # bounded: a pass has finitely many waypoints
            if i >= len(points):
                p += 1
                points, i = pattern(self.passes[p % 2], x, y), 0
                if not points:
                    points, i = [(x, y)], 0
                    break
            if math.hypot(points[i][0] - x, points[i][1] - y) > self.radius:
                if not self.zoned or self.waiting.get(drone, 0) < DETOUR_STEPS:
                    break
            i += 1
            self.waiting[drone] = 0
        self.waiting[drone] = self.waiting.get(drone, 0) + 1
        self.route[drone] = (points, i, p)
        return points[min(i, len(points) - 1)]

    def plan(self, view: PlanView, rng: np.random.Generator) -> Plan:
        wx, wy = self.waypoint(view.drone, view.x, view.y)
        ex, ey, _, admissible = end_poses(view)
        rewards: NDArray[np.float64] = -np.hypot(ex - wx, ey - wy)
        return Plan(pick(view, rewards, ex, ey, admissible), int(np.count_nonzero(admissible)))
