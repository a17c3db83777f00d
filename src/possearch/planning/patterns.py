"""The patterns a crew flies for a drifting object (SPEC §12.5): baselines, not optimisers.

- :class:`RegionLawnmowerPlanner`: the §10.6 lawnmower over the ensemble's 90 % region at
  mid-mission (the fewest cells holding 90 % of the unlocated mass then; lanes over their
  bounding box), computed from the belief's public face when the pattern starts.
- :class:`ExpandingSquarePlanner`: IAMSAR's expanding square (IAMSAR Manual Vol. II, sec.
  5.7): legs of S, S, 2S, 2S, 3S, ... with a right turn after each, centred on the datum
  (the ensemble's weighted mean when the pattern starts), flown over the ground. The drone
  first flies towards the datum, re-read each step (it drifts); the pattern starts once it
  is within one turn radius. The first leg heads north. S is the track spacing of coverage
  1: the sweep width (§11.2) of the band's lower curve at the shortest action's scan
  spacing.

Both fly only actions of the action set, with the lawnmower's control: the admissible action
whose end pose is nearest the current waypoint (ties as SPEC §5), a waypoint within one turn
radius counting as reached. With the paper's drone (a 4.3 km turn radius) and a person in
the water's sweep width (about 1.5 km), the square's first legs are shorter than a turn:
the drone flies a wider spiral than drawn (reported as it is).
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray

from possearch.planning.base import Plan, PlanView, end_poses, pick
from possearch.planning.lawnmower import LawnmowerPlanner, Waypoints
from possearch.world.grid import Grid

#: legs of an expanding square generated at once (more than a mission flies)
SQUARE_LEGS = 400


def square_legs(x: float, y: float, spacing: float, legs: int = SQUARE_LEGS) -> Waypoints:
    """The expanding square's turn points from the datum ``(x, y)``: leg j (0-based) has
    length ``(j // 2 + 1) spacing``; first north, then east, south, west, ... (right
    turns)."""
    out = []
    dirs = ((0.0, 1.0), (1.0, 0.0), (0.0, -1.0), (-1.0, 0.0))
    for j in range(legs):
        dx, dy = dirs[j % 4]
        length = (j // 2 + 1) * spacing
        x, y = x + dx * length, y + dy * length
        out.append((x, y))
    return out


def _steer(view: PlanView, wx: float, wy: float) -> Plan:
    ex, ey, _, admissible = end_poses(view)
    rewards: NDArray[np.float64] = -np.hypot(ex - wx, ey - wy)
    return Plan(pick(view, rewards, ex, ey, admissible), int(np.count_nonzero(admissible)))


class ExpandingSquarePlanner:
    """SPEC §12.5's expanding square (see the module's docstring)."""

    def __init__(self, spacing: float, turn_radius: float, start_s: float = 0.0) -> None:
        if not spacing > 0.0:
            raise ValueError("an expanding square needs a track spacing > 0")
        self.spacing = float(spacing)
        self.radius = float(turn_radius) if math.isfinite(turn_radius) else self.spacing / 2
        self.route: dict[int, tuple[Waypoints, int]] = {}
        #: the datum of each drone's pattern, once started
        self.datum: dict[int, tuple[float, float]] = {}

    def plan(self, view: PlanView, rng: np.random.Generator) -> Plan:
        d = view.drone
        if d not in self.route:
            datum = view.belief.datum(view.clock)
            if datum is None:
                raise ValueError("an expanding square needs a belief with a datum (a drift)")
            if math.hypot(datum[0] - view.x, datum[1] - view.y) > self.radius:
                return _steer(view, *datum)  # towards the drifting datum
            self.datum[d] = datum
            self.route[d] = (square_legs(datum[0], datum[1], self.spacing), 0)
        points, i = self.route[d]
        while i < len(points) - 1 and math.hypot(points[i][0] - view.x,
                                                 points[i][1] - view.y) <= self.radius:  # fmt: skip
            i += 1
        self.route[d] = (points, i)
        return _steer(view, *points[i])


class RegionLawnmowerPlanner:
    """SPEC §12.5's lawnmower over the ensemble's 90 % region at mid-mission (see the
    module's docstring): a :class:`~possearch.planning.lawnmower.LawnmowerPlanner` on the
    region's bounding box, made when the first drone plans."""

    def __init__(self, grid: Grid, speed: float, turn_radius: float, spacing: float,
                 heading: float | None, zones_wkb: bytes | None, mid_time_s: float,
                 level: float = 0.9) -> None:  # fmt: skip
        self.grid = grid
        self.args = (speed, turn_radius, spacing, heading, zones_wkb)
        self.mid_time_s = float(mid_time_s)
        self.level = float(level)
        self.inner: LawnmowerPlanner | None = None
        self.origin = (0.0, 0.0)
        #: the region's box ``(x0, y0, x1, y1)`` in metres, once made
        self.box: tuple[float, float, float, float] | None = None

    def _make(self, view: PlanView) -> None:
        g = self.grid
        cells = view.belief.region(self.mid_time_s, self.level)
        if cells is None or cells.size == 0:
            ix0, iy0, ix1, iy1 = 0, 0, g.nx, g.ny
        else:
            ix, iy = cells % g.nx, cells // g.nx
            ix0, ix1 = int(ix.min()), int(ix.max()) + 1
            iy0, iy1 = int(iy.min()), int(iy.max()) + 1
        self.origin = (ix0 * g.cell_m, iy0 * g.cell_m)
        self.box = (ix0 * g.cell_m, iy0 * g.cell_m, ix1 * g.cell_m, iy1 * g.cell_m)
        sub = Grid(ix1 - ix0, iy1 - iy0, g.cell_m)
        speed, radius, spacing, heading, zones = self.args
        if zones is not None:  # the zones in the box's frame
            from shapely import affinity, wkb

            zones = wkb.dumps(affinity.translate(wkb.loads(zones), -self.origin[0],
                                                 -self.origin[1]))  # fmt: skip
        self.inner = LawnmowerPlanner(sub, speed, radius, spacing, heading, zones)

    def plan(self, view: PlanView, rng: np.random.Generator) -> Plan:
        if self.inner is None:
            self._make(view)
        assert self.inner is not None
        ox, oy = self.origin
        wx, wy = self.inner.waypoint(view.drone, view.x - ox, view.y - oy)
        return _steer(view, wx + ox, wy + oy)
