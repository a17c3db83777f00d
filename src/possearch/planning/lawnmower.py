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
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray

from possearch.planning.base import Plan, PlanView, end_poses, pick
from possearch.world.grid import Grid
from possearch.world.sensor import Curve, range_grid

Waypoints = list[tuple[float, float]]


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


def pattern(lane_list, x: float, y: float) -> Waypoints:
    """Waypoints of one pass over ``lane_list`` from position (x, y): from the lane nearest
    the position (its nearer end first) lane by lane to the far side, then any lanes left
    on the near side, alternating the direction of flight (boustrophedon)."""
    if not lane_list:
        return []
    dist = [_segment_distance(x, y, a, b) for a, b in lane_list]
    i0 = int(np.argmin(dist))
    n = len(lane_list)
    up = list(range(i0, n)) + list(range(i0 - 1, -1, -1))
    down = list(range(i0, -1, -1)) + list(range(i0 + 1, n))
    order = up if (n - 1 - i0) >= i0 else down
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
    ) -> None:
        self.grid = grid
        self.speed = speed
        longer = 0.0 if grid.width_m >= grid.height_m else math.pi / 2
        self.heading = longer if heading is None else heading
        self.spacing = float(spacing)
        self.radius = float(turn_radius) if math.isfinite(turn_radius) else self.spacing / 2
        inset = self.radius if math.isfinite(turn_radius) else 0.0
        self.passes = (
            lanes(grid, self.heading, self.spacing, self.spacing / 2, inset),
            lanes(grid, self.heading, self.spacing, self.spacing, inset),
        )
        self.route: dict[int, tuple[Waypoints, int, int]] = {}  # drone -> (waypoints, next, pass)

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
                break
            i += 1
        self.route[drone] = (points, i, p)
        return points[min(i, len(points) - 1)]

    def plan(self, view: PlanView, rng: np.random.Generator) -> Plan:
        wx, wy = self.waypoint(view.drone, view.x, view.y)
        ex, ey, _, admissible = end_poses(view)
        rewards: NDArray[np.float64] = -np.hypot(ex - wx, ey - wy)
        return Plan(pick(view, rewards, ex, ey, admissible), int(np.count_nonzero(admissible)))
