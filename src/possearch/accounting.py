"""Search theory's accounting (SPEC §11.2): effort, probability of detection and of success,
the optimal-allocation bound, sweep width and coverage. Functions on arrays.

For a static target in active cell n, scans s at slant ranges ``d_{n,s}`` detect it with
probability ``POD_n = 1 - prod_s (1 - D(d_{n,s}))`` (D: the *target* detection curve, not the
cell-level curve of SPEC §2.4). With the effort ``z = -ln(1 - D)`` a scan puts on a cell,
``POD_n = 1 - exp(-sum_s z_{n,s})``, and the probability of success of the search is
``POS = sum_n q_n POD_n`` (q: the prior of presence normalised over the active cells).
Koopman's and Stone's bound: no allocation of a total effort Z finds the target with a
probability above ``POS*(Z) = sum_n q_n (1 - exp(-z*_n))``, ``z*_n = max(0, ln(q_n/lambda))``
with lambda such that ``sum z*_n = Z`` (water-filling); for a uniform prior over N cells
``POS*(Z) = 1 - exp(-Z / N)``.

This module is the library of those quantities and their oracles' subject in
``tests/test_accounting.py``; wiring them into the mission's step columns, the store and the
reports is the rest of issue 21.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from possearch.world.grid import Grid
from possearch.world.sensor import Curve

#: D is capped below 1 so that the effort of a sure detection is finite (SPEC §11.2)
D_CAP = 1.0 - 1e-12


def effort(pd: NDArray[np.float64] | float) -> NDArray[np.float64]:
    """``z = -ln(1 - D)`` of a detection probability (D capped at ``1 - 1e-12``)."""
    d = np.minimum(np.asarray(pd, dtype=np.float64), D_CAP)
    return -np.log1p(-d)


def detection_probability(total_effort: NDArray[np.float64] | float) -> NDArray[np.float64]:
    """``POD = 1 - exp(-Z)`` of a cell's accumulated effort."""
    return -np.expm1(-np.asarray(total_effort, dtype=np.float64))


def normalised_prior(mid: NDArray[np.float64] | None, active: NDArray[np.bool_]) -> NDArray:
    """q: the prior of presence (its mid-point) normalised over the active cells, 0 on the
    inactive ones; uniform over the active cells under ignorance (``mid`` None)."""
    q = np.where(active, 1.0 if mid is None else np.asarray(mid, dtype=np.float64), 0.0)
    total = float(q.sum())
    if not total > 0.0:
        q = active.astype(np.float64)
        total = float(q.sum())
    return q / total


@dataclass(frozen=True)
class Allocation:
    """A prior sorted once for the optimal-allocation bound (SPEC §11.2).

    ``q``: the positive prior values in descending order; ``log_sum[m]``, ``q_sum[m]``: the sums
    of ``ln q`` and of q over the first m; ``threshold[m]``: the effort at which the (m+1)-th
    cell starts to receive effort, ``sum_{i < m} ln(q_i / q_m)`` (non-decreasing in m).
    """

    q: NDArray[np.float64]
    log_sum: NDArray[np.float64]
    q_sum: NDArray[np.float64]
    threshold: NDArray[np.float64]

    @classmethod
    def of(cls, q: NDArray[np.float64]) -> Allocation:
        v = np.sort(np.asarray(q, dtype=np.float64)[np.asarray(q) > 0.0])[::-1]
        logs = np.log(v)
        log_sum = np.concatenate([[0.0], np.cumsum(logs)])
        q_sum = np.concatenate([[0.0], np.cumsum(v)])
        m = np.arange(v.size)
        threshold = log_sum[m] - m * logs  # sum_{i < m} ln q_i - m ln q_m
        return cls(v, log_sum, q_sum, np.maximum.accumulate(threshold))

    def bound(self, total: float) -> float:
        """``POS*(Z)`` for a total effort ``total`` (exact water-filling, O(log N))."""
        if not total > 0.0 or self.q.size == 0:
            return 0.0
        m = int(np.searchsorted(self.threshold, total, side="right"))  # cells with effort
        log_lambda = (self.log_sum[m] - total) / m
        return float(self.q_sum[m] - m * math.exp(log_lambda))

    def allocation(self, total: float) -> NDArray[np.float64]:
        """The optimal efforts ``z*`` of the sorted cells (for tests and figures)."""
        if not total > 0.0 or self.q.size == 0:
            return np.zeros(self.q.size)
        m = int(np.searchsorted(self.threshold, total, side="right"))
        log_lambda = (self.log_sum[m] - total) / m
        return np.maximum(0.0, np.log(self.q) - log_lambda)


def uniform_bound(total: float, n_active: int) -> float:
    """``POS*(Z) = 1 - exp(-Z / N)``: the bound under a uniform prior over N cells."""
    return float(-math.expm1(-total / n_active)) if total > 0.0 else 0.0


def lateral_range_curve(
    curve: Curve,
    spacing_m: float,
    max_range_m: float,
    altitude_m: float = 0.0,
    offsets_m: NDArray[np.float64] | None = None,
    phases: int = 64,
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """``l(x)``: the probability that one pass of a straight, infinitely long track with a
    scan every ``spacing_m`` detects a target at lateral offset x, averaged over the
    along-track phase of the scans (midpoint rule, ``phases`` points). Returns ``(x, l)``."""
    if offsets_m is None:
        offsets_m = np.linspace(0.0, max_range_m, 2001)
    x = np.asarray(offsets_m, dtype=np.float64)
    n = int(math.ceil(max_range_m / spacing_m)) + 1
    along = np.arange(-n, n + 1)[None, :] + (np.arange(phases)[:, None] + 0.5) / phases
    along = along * spacing_m  # (phases, scans)
    horiz = np.hypot(x[:, None, None], along[None, :, :])
    slant = np.sqrt(horiz * horiz + altitude_m * altitude_m)
    d = np.where(slant <= max_range_m, curve(slant.reshape(-1)).reshape(slant.shape), 0.0)
    miss = np.prod(1.0 - d, axis=2)  # (offsets, phases)
    return x, 1.0 - miss.mean(axis=1)


def sweep_width(
    curve: Curve,
    spacing_m: float,
    max_range_m: float,
    altitude_m: float = 0.0,
    phases: int = 64,
) -> float:
    """``W = int l(x) dx`` over both sides of the track (SPEC §11.2), metres."""
    x, lateral = lateral_range_curve(curve, spacing_m, max_range_m, altitude_m, phases=phases)
    return float(np.sum((lateral[1:] + lateral[:-1]) * np.diff(x)))  # 2 x the trapezoid rule


def pos_along(
    grid: Grid,
    q: NDArray[np.float64],
    curve: Curve,
    scans: NDArray[np.float64],
    max_range_m: float,
    altitude_m: float = 0.0,
) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
    """POS, the effort over the area and the effort over the whole disks after each scan
    at ``scans[s] = (x, y)`` (SPEC §11.2), kept incrementally: a scan costs its sensing
    area, not the grid. Returns three arrays of ``len(scans)``."""
    z = np.zeros(grid.n_cells)
    pos = np.zeros(len(scans))
    area = np.zeros(len(scans))
    disk = np.zeros(len(scans))
    p = e = a = 0.0
    for s, (x, y) in enumerate(np.asarray(scans, dtype=np.float64)):
        cells, ranges = grid.disk(float(x), float(y), max_range_m, altitude_m)
        dz = effort(curve(ranges))
        before = z[cells]
        z[cells] = before + dz
        p += float(np.sum(q[cells] * (np.exp(-before) - np.exp(-z[cells]))))
        e += float(dz.sum())
        a += disk_effort(curve, grid.cell_m, float(x) % grid.cell_m, float(y) % grid.cell_m,
                         max_range_m, altitude_m)  # fmt: skip
        pos[s], area[s], disk[s] = p, e, a
    return pos, area, disk


def disk_effort(
    curve: Curve, cell_m: float, fx: float, fy: float, max_range_m: float, altitude_m: float
) -> float:
    """The effort one scan puts on the whole disk of cells around it, as if every cell were
    active and the lattice unbounded: ``Z_avail`` of SPEC §11.2. ``(fx, fy)``: the scan's
    position within its cell (the lattice's phase)."""
    n = int(math.ceil(max_range_m / cell_m)) + 1
    i = np.arange(-n, n + 1)
    cx = (i + 0.5) * cell_m - fx
    cy = (i + 0.5) * cell_m - fy
    r = np.sqrt(cx[None, :] ** 2 + cy[:, None] ** 2 + altitude_m * altitude_m)
    inside = r <= max_range_m
    return float(np.sum(effort(curve(r[inside]))))


def coverage(width_m: float, path_length_m: float, active_area_m2: float) -> float:
    """The coverage factor ``C = W L / A`` of a path of length L over an active area A."""
    return width_m * path_length_m / active_area_m2
