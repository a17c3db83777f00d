"""Endurance and the return home (SPEC §11.3).

A drone with ``drone.endurance_s`` may take a search action only if its flight time after
the action plus a bound on the time to fly home from the action's end pose stays within
``endurance_s - reserve_s``; when no search action fits it flies home, and its mission ends
once home is within one turn radius ``r`` (``v / max |omega|``).

**The return policy** (:func:`possearch.planning.homing.return_action`): each step, of the
actions whose flyable polyline is clear of the no-fly zones and from whose end pose the
drone can keep clear (the reachable rule of SPEC §10.7 with the zones, 3 actions), the one
whose end pose is nearest home by the distance :meth:`Homing.distance` (ties: the first);
the drone keeps scanning on the way.

**The distance**: without zones the straight distance; with zones the shortest path on the
lattice of cell centres (8 neighbours, a step allowed when its segment keeps out of the zones
grown by ``r``; home joined to the centres within 1.5 cells of it), plus the straight
distance from the pose to the best of its nearest centres.

**The bound** on the return time from a pose at distance ``d``::

    B = (d + (pi + 2) r) / v + T_max

(a turn of at most half a circle to face home, arc ``pi r``, moves the drone at most ``2 r``
further; ``T_max``, the longest action, covers the last action's overshoot of the turn
radius around home), and with zones ``2 pi r`` more (a full turn's worth for getting round a
zone's corners: over 600 random poses of the paper area around a 20 km x 10 km zone the
policy's flight exceeded the lattice distance by at most 7.9 r, 4 poses by more than the
zone-free allowance of 6 r; the bound allows 12.4 r). It is a bound for the policy above,
measured, not a theorem: the tests fly the policy from random poses, with and without a
zone, and check that every return ends within it, and every mission's return is recorded
(a return that overruns sets ``endurance_exceeded`` in the summary).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from possearch.world.airspace import Airspace, polygon_edges, segment_hits
from possearch.world.grid import Grid
from possearch.world.motion import ActionSet

SEARCH, RETURN, HOME, BLOCKED = 0, 1, 2, 3
#: a drone's phase: searching, on its way home, home (its mission over), or held where it is
#: because no action from its pose keeps clear of the no-fly zones (its mission stopped,
#: ``airspace_blocked`` in the summary; SPEC §11.3). The last two take no more actions.
PHASES = ("search", "return", "home", "blocked")


def turn_radius(actions: ActionSet, speed: float) -> float:
    """``v / max |omega|`` of the action set; without a turn, half the longest chord."""
    r = min(actions.orbit_radii(speed))
    if math.isfinite(r):
        return float(r)
    return 0.5 * speed * float(np.max(actions.duration))


@dataclass
class Homing:
    """The distance home and the return bound of one home point (see the module's
    docstring). ``lattice``: the cell centres' distances home (inf where unreachable),
    computed only with zones."""

    grid: Grid
    home: tuple[float, float]
    actions: ActionSet
    speed: float
    airspace: Airspace | None = None
    lattice: NDArray[np.float64] | None = field(default=None, init=False)

    def __post_init__(self) -> None:
        self.radius = turn_radius(self.actions, self.speed)
        self.t_max = float(np.max(self.actions.duration))
        if self.airspace is not None and self.airspace.zones_wkb is not None:
            self.lattice = self._geodesic()

    def _geodesic(self) -> NDArray[np.float64]:
        import shapely
        from scipy.sparse import coo_matrix
        from scipy.sparse.csgraph import dijkstra

        assert self.airspace is not None and self.airspace.zones_wkb is not None
        g = self.grid
        grown = shapely.from_wkb(self.airspace.zones_wkb).buffer(self.radius, quad_segs=4)
        edges = polygon_edges(grown)
        c = g.centres
        free = ~shapely.intersects_xy(grown, c[:, 0], c[:, 1])
        n = g.n_cells
        rows, cols, w = [], [], []
        ix, iy = np.arange(n) % g.nx, np.arange(n) // g.nx
        for dx, dy in ((1, 0), (0, 1), (1, 1), (1, -1)):
            ok = free & (ix + dx < g.nx) & (iy + dy >= 0) & (iy + dy < g.ny)
            a = np.flatnonzero(ok)
            b = a + dx + dy * g.nx
            keep = free[b]
            a, b = a[keep], b[keep]
            pairs = zip(a.tolist(), b.tolist(), strict=True)
            clear = np.array([not segment_hits(c[i, 0], c[i, 1], c[j, 0], c[j, 1], edges)
                              for i, j in pairs], dtype=bool)  # fmt: skip
            a, b = a[clear], b[clear]
            d = math.hypot(dx, dy) * g.cell_m
            rows += [a, b]
            cols += [b, a]
            w += [np.full(a.size, d)] * 2
        hx, hy = self.home
        near = np.flatnonzero(free & (np.hypot(c[:, 0] - hx, c[:, 1] - hy) <= 1.5 * g.cell_m))
        seen = [i for i in near.tolist() if not segment_hits(hx, hy, c[i, 0], c[i, 1], edges)]
        near = np.array(seen, dtype=np.int64)
        rows += [np.full(near.size, n), near]
        cols += [near, np.full(near.size, n)]
        dh = np.hypot(c[near, 0] - hx, c[near, 1] - hy)
        w += [dh, dh]
        graph = coo_matrix((np.concatenate(w), (np.concatenate(rows), np.concatenate(cols))),
                           shape=(n + 1, n + 1)).tocsr()  # fmt: skip
        return dijkstra(graph, indices=n)[:n]

    def distance(self, x: NDArray[np.float64], y: NDArray[np.float64]) -> NDArray[np.float64]:
        """The distance home from each point (m; see the module's docstring)."""
        x = np.asarray(x, dtype=np.float64)
        y = np.asarray(y, dtype=np.float64)
        hx, hy = self.home
        straight = np.hypot(x - hx, y - hy)
        if self.lattice is None:
            return straight
        best = self._by_lattice(x, y)
        # where the straight line home is the shortest way, take it (near home, mostly)
        return np.where(np.isfinite(best), np.maximum(best, straight), straight)

    def reaches(self, x: NDArray[np.float64], y: NDArray[np.float64]) -> NDArray[np.bool_]:
        """Whether the lattice leads home from each point (all True without zones)."""
        x = np.asarray(x, dtype=np.float64)
        if self.lattice is None:
            return np.ones(x.shape, dtype=bool)
        return np.isfinite(self._by_lattice(x, np.asarray(y, dtype=np.float64)))

    def _by_lattice(self, x: NDArray[np.float64], y: NDArray[np.float64]) -> NDArray[np.float64]:
        assert self.lattice is not None
        g = self.grid
        i = np.clip(np.floor(x / g.cell_m).astype(np.int64), 0, g.nx - 1)
        j = np.clip(np.floor(y / g.cell_m).astype(np.int64), 0, g.ny - 1)
        best = np.full(x.shape, np.inf)
        for di in (-1, 0, 1):
            for dj in (-1, 0, 1):
                ii, jj = np.clip(i + di, 0, g.nx - 1), np.clip(j + dj, 0, g.ny - 1)
                cell = jj * g.nx + ii
                cx, cy = (ii + 0.5) * g.cell_m, (jj + 0.5) * g.cell_m
                best = np.minimum(best, np.hypot(x - cx, y - cy) + self.lattice[cell])
        return best

    def bound_s(self, x: NDArray[np.float64], y: NDArray[np.float64]) -> NDArray[np.float64]:
        """The bound on the time home from each point (s)."""
        turns = math.pi + 2.0 + (2.0 * math.pi if self.lattice is not None else 0.0)
        return (self.distance(x, y) + turns * self.radius) / self.speed + self.t_max

    def arrived(self, x: float, y: float) -> bool:
        """Home within one turn radius."""
        return math.hypot(x - self.home[0], y - self.home[1]) <= self.radius
