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

The NumPy functions here are the library and the oracles of ``tests/test_accounting.py``;
:class:`Accountant` is the production path a mission keeps: compiled, incremental (a scan
costs its sensing area, not the grid), one instance per mission, its row the step columns
:data:`ACCOUNT_COLUMNS`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import lru_cache

import numpy as np
from numpy.typing import NDArray

from possearch._jit import njit
from possearch.world._tables import NO_ARRAY, CurveTable, Mix, curve_value
from possearch.world.grid import Grid
from possearch.world.sensor import Band, Curve, tabulate

#: the step columns of SPEC §11.2, in output order (fleet columns: over every drone's scans)
ACCOUNT_COLUMNS: tuple[str, ...] = (
    "pos",
    "pos_lo",
    "pos_hi",
    "pos_assumed",
    "effort",
    "effort_available",
    "pos_bound",
    "efficiency",
)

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
        offsets_m = np.linspace(0.0, max_range_m, 801)
    x = np.asarray(offsets_m, dtype=np.float64)
    n = int(math.ceil(max_range_m / spacing_m)) + 1
    along = np.arange(-n, n + 1)[None, :] + (np.arange(phases)[:, None] + 0.5) / phases
    along = along * spacing_m  # (phases, scans)
    horiz = np.hypot(x[:, None, None], along[None, :, :])
    slant = np.sqrt(horiz * horiz + altitude_m * altitude_m)
    inside = slant <= max_range_m
    d = np.zeros(slant.shape)
    d[inside] = curve(slant[inside])  # the curve only where the sensor reaches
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


# -- the production path: compiled and incremental -------------------------------------------


@njit(cache=True)
def scan_account(z, cells, ranges, q, form, ta, tb):
    """One scan on one curve: adds the scan's effort to ``z`` on ``cells`` (slant ranges
    ``ranges``) and returns ``(the increase of POS, the effort put on the cells)``."""
    gain = 0.0
    spent = 0.0
    for j in range(cells.shape[0]):
        d = min(curve_value(form, ta, tb, ranges[j]), 1.0 - 1e-12)
        if d <= 0.0:
            continue
        dz = -math.log1p(-d)
        c = cells[j]
        gain += q[c] * math.exp(-z[c]) * -math.expm1(-dz)
        z[c] += dz
        spent += dz
    return gain, spent


@njit(cache=True)
def scan_disk_effort(fx, fy, cell_m, max_range, altitude, form, ta, tb):
    """The compiled twin of :func:`disk_effort`: one scan's effort on the whole disk."""
    n = int(math.ceil(max_range / cell_m)) + 1
    a2 = altitude * altitude
    total = 0.0
    for i in range(-n, n + 1):
        cy = (i + 0.5) * cell_m - fy
        for j in range(-n, n + 1):
            cx = (j + 0.5) * cell_m - fx
            r = math.sqrt(cx * cx + cy * cy + a2)
            if r <= max_range:
                d = min(curve_value(form, ta, tb, r), 1.0 - 1e-12)
                if d > 0.0:
                    total -= math.log1p(-d)
    return total


def _as_mix(table: CurveTable) -> CurveTable:
    """Every curve as a :class:`Mix` so that the paper's curves share one specialisation."""
    if isinstance(table.form, Mix):
        return table
    return CurveTable(Mix(table.form, table.form, 0.0), table.ta, table.ta)  # type: ignore[arg-type]


def _band_tables(band: Band, max_range_m: float) -> tuple[CurveTable, CurveTable]:
    lo, hi = (_as_mix(tabulate(c, max_range_m)) for c in (band.lo, band.hi))
    return lo, hi


class Accountant:
    """POS, effort and the bound of one mission's path, kept scan by scan (SPEC §11.2).

    Parameters
    ----------
    grid : the area
    q : the normalised prior (:func:`normalised_prior`)
    true_curve : the simulator's curve (``None`` when unknown: those columns are NaN)
    band : the searcher's Pd band (``None``: ``pos_lo`` / ``pos_hi`` NaN)
    assumed : the curve a Bayes belief assumes (``None``: ``pos_assumed`` NaN)
    max_range_m, altitude_m : the sensing geometry (Z_avail's disk)
    """

    def __init__(
        self,
        grid: Grid,
        q: NDArray[np.float64],
        true_curve: Curve | None,
        band: Band | None,
        assumed: Curve | None,
        max_range_m: float,
        altitude_m: float = 0.0,
    ) -> None:
        self.grid = grid
        self.q = np.ascontiguousarray(q, dtype=np.float64)
        self.max_range_m = float(max_range_m)
        self.altitude_m = float(altitude_m)
        r = self.max_range_m
        tables: list[CurveTable | None] = [None, None, None, None]
        if true_curve is not None:
            tables[0] = _as_mix(tabulate(true_curve, r))
        if band is not None:
            tables[1], tables[2] = _band_tables(band, r)
        if assumed is not None:
            tables[3] = _as_mix(tabulate(assumed, r))
        self.tables = tables
        self.z = [np.zeros(grid.n_cells) if t is not None else NO_ARRAY for t in tables]
        self.pos = [0.0 if t is not None else math.nan for t in tables]
        self.effort = 0.0 if tables[0] is not None else math.nan
        self.effort_available = self.effort
        self.n_active = grid.n_active
        q_active = self.q[self.q > 0.0]
        self.uniform = bool(q_active.size and np.ptp(q_active) <= 1e-15 * q_active.max())
        self._allocation: Allocation | None = None

    @classmethod
    def for_world(cls, w: object, assumed: Curve | None) -> Accountant:
        """The accountant of a mission in world ``w`` (:func:`possearch.world.build.world`)."""
        grid = w.grid  # type: ignore[attr-defined]
        interval = w.prior_interval  # type: ignore[attr-defined]
        mid = None if interval is None else 0.5 * (interval[0] + interval[1])
        truth = w.truth  # type: ignore[attr-defined]
        return cls(grid, normalised_prior(mid, grid.active), w.true_curve, w.band, assumed,  # type: ignore[attr-defined]
                   truth.max_range_m, truth.altitude_m)  # fmt: skip

    def scan(
        self, cells: NDArray[np.int64], ranges: NDArray[np.float64], x: float, y: float
    ) -> None:
        """Account one scan from ``(x, y)`` whose sensing area is ``cells`` at ``ranges``."""
        for i, t in enumerate(self.tables):
            if t is None:
                continue
            gain, spent = scan_account(self.z[i], cells, ranges, self.q, t.form, t.ta, t.tb)
            self.pos[i] += gain
            if i == 0:
                self.effort += spent
                s = self.grid.cell_m
                self.effort_available += scan_disk_effort(
                    x % s, y % s, s, self.max_range_m, self.altitude_m, t.form, t.ta, t.tb
                )

    def bound(self, total: float) -> float:
        """``POS*(total)``: the closed form under a uniform prior, else water-filling."""
        if self.uniform:
            return uniform_bound(total, self.n_active)
        if self._allocation is None:
            self._allocation = Allocation.of(self.q)
        return self._allocation.bound(total)

    def row(self) -> tuple[float, ...]:
        """The values of :data:`ACCOUNT_COLUMNS` now."""
        z_avail = self.effort_available
        if math.isnan(z_avail):
            best = efficiency = math.nan
        else:
            best = self.bound(z_avail)
            efficiency = self.pos[0] / best if best > 0.0 else math.nan
        return (*self.pos, self.effort, z_avail, best, efficiency)


# -- per scenario and per mission -----------------------------------------------------------


def scan_spacings(w: object) -> list[float]:
    """The distances between successive scans of a straight leg, one per action duration
    (``v`` times the duration), or ``v * scan_interval_s`` when scans are timed (metres)."""
    actions = w.actions  # type: ignore[attr-defined]
    v = float(w.scenario.drone.speed_mps)  # type: ignore[attr-defined]
    if actions.scan_interval_s > 0.0:
        return [v * float(actions.scan_interval_s)]
    return [v * float(d) for d in np.unique(actions.duration)]


def sweep_widths(w: object) -> dict[float, tuple[float, float, float]]:
    """``W`` (metres) of the true curve and the band's lower and upper curves for each scan
    spacing of :func:`scan_spacings`: ``{spacing: (true, lo, hi)}`` (SPEC §11.2); kept on
    the world, computed once."""
    cached = getattr(w, "_sweep_widths", None)
    if cached is not None:
        return cached
    truth = w.truth  # type: ignore[attr-defined]
    r, alt = truth.max_range_m, truth.altitude_m
    curves = (w.true_curve, w.band.lo, w.band.hi)  # type: ignore[attr-defined]
    out = {s: tuple(_cached_width(c, s, r, alt) for c in curves) for s in scan_spacings(w)}
    object.__setattr__(w, "_sweep_widths", out)
    return out  # type: ignore[return-value]


@lru_cache(maxsize=256)
def _cached_sweep_width(curve: Curve, spacing_m: float, max_range_m: float, alt: float) -> float:
    return sweep_width(curve, spacing_m, max_range_m, alt)


def _cached_width(curve: Curve, spacing_m: float, max_range_m: float, alt: float) -> float:
    """:func:`sweep_width`, once per (curve, spacing, geometry): the points of a sweep share
    their band, and every mission's summary its scenario's widths."""
    try:
        return _cached_sweep_width(curve, float(spacing_m), float(max_range_m), float(alt))
    except TypeError:  # an unhashable user callable
        return sweep_width(curve, spacing_m, max_range_m, alt)


def mission_coverage(
    w: object, durations: NDArray[np.float64]
) -> tuple[float, float, float, float]:
    """``(L, C_true, C_lo, C_hi)`` of a mission whose legs (every drone's actions) lasted
    ``durations`` seconds: the arc length L flown and ``C = sum_legs W(leg's spacing) *
    leg length / A`` over the active area A (SPEC §11.2); with one spacing, ``W L / A``."""
    widths = sweep_widths(w)
    v = float(w.scenario.drone.speed_mps)  # type: ignore[attr-defined]
    grid = w.grid  # type: ignore[attr-defined]
    area = grid.n_active * grid.cell_m * grid.cell_m
    actions = w.actions  # type: ignore[attr-defined]
    d = np.asarray(durations, dtype=np.float64)
    length = float(v * d.sum())
    c = np.zeros(3)
    for spacing, ws in widths.items():
        if actions.scan_interval_s > 0.0:
            legs = d
        else:
            legs = d[np.isclose(v * d, spacing)]
        c += np.asarray(ws) * float(v * legs.sum())
    c /= area
    return length, float(c[0]), float(c[1]), float(c[2])
