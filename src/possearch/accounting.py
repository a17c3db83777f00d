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
from collections.abc import Sequence
from dataclasses import dataclass
from functools import lru_cache
from typing import Any

import numpy as np
from numpy.typing import NDArray

from possearch._jit import c_vector, compiled_for, njit
from possearch.world._tables import CurveTable, Mix, band_bounds, curve_value
from possearch.world.grid import Grid
from possearch.world.sensor import (
    Band,
    Curve,
    EnvelopeCurve,
    MixtureCurve,
    spanning_pair,
    tabulate,
)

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
    x, (lateral,) = lateral_range_curves((curve,), spacing_m, max_range_m, altitude_m,
                                         offsets_m, phases)  # fmt: skip
    return x, lateral


def lateral_range_curves(
    curves: Sequence[Curve],
    spacing_m: float,
    max_range_m: float,
    altitude_m: float = 0.0,
    offsets_m: NDArray[np.float64] | None = None,
    phases: int = 64,
) -> tuple[NDArray[np.float64], list[NDArray[np.float64]]]:
    """:func:`lateral_range_curve` of several curves on one geometry: the ranges are
    computed once, and a curve that two others share (a band's parts, read by its lower
    and upper envelopes) is evaluated once (the same values: the same function of the
    same array)."""
    if offsets_m is None:
        offsets_m = np.linspace(0.0, max_range_m, 801)
    x = np.asarray(offsets_m, dtype=np.float64)
    n = int(math.ceil(max_range_m / spacing_m)) + 1
    scans = np.arange(-n, n + 1, dtype=np.float64)
    phase = (np.arange(phases, dtype=np.float64) + 0.5) / phases
    along: NDArray[np.float64] = (scans[None, :] + phase[:, None]) * spacing_m  # (phases, scans)
    # phase k at scan s and phase -k at scan -s are mirror images (along = -along exactly:
    # small integers plus dyadic fractions): the ranges, and so the curves, are computed on
    # the first half of the phases and mirrored (checked here, else computed whole)
    half = phases // 2
    mirrored = phases % 2 == 0 and np.array_equal(along[half:], -along[:half][::-1, ::-1])
    part = along[:half] if mirrored else along
    horiz = np.hypot(x[:, None, None], part[None, :, :])
    slant = np.sqrt(horiz * horiz + altitude_m * altitude_m)
    inside = slant <= max_range_m
    reach = slant[inside]  # the curve only where the sensor reaches
    memo: dict[object, NDArray[np.float64]] = {}
    out = []
    for curve in curves:
        d = np.zeros(slant.shape)
        d[inside] = _shared_values(curve, reach, memo)
        if mirrored:
            d = np.concatenate([d, d[:, ::-1, ::-1]], axis=1)
        miss = np.prod(1.0 - d, axis=2)  # (offsets, phases)
        out.append(1.0 - miss.mean(axis=1))
    return x, out


def _shared_values(curve: Curve, d: NDArray[np.float64], memo: dict) -> NDArray[np.float64]:
    """``curve(d)``, each part of an envelope or a mixture evaluated once per ``memo`` (the
    arithmetic of their ``__call__``, so the same values to the last bit)."""
    try:
        key: object = curve
        hit = memo.get(key)
    except TypeError:  # an unhashable user callable
        key = id(curve)
        hit = memo.get(key)
    if hit is not None:
        return hit
    if isinstance(curve, EnvelopeCurve):
        fa, fb = _shared_values(curve.a, d, memo), _shared_values(curve.b, d, memo)
        value = np.minimum(fa, fb) if curve.kind == "min" else np.maximum(fa, fb)
    elif isinstance(curve, MixtureCurve):
        lo, hi = _shared_values(curve.lo, d, memo), _shared_values(curve.hi, d, memo)
        value = (1.0 - curve.w) * lo + curve.w * hi
    else:
        value = np.asarray(curve(d), dtype=np.float64)
    memo[key] = value
    return value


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
#
# The state is each curve's miss probability per cell, ``M_n = prod_s (1 - D(d_{n,s}))``: a
# scan raises POS by ``sum_n q_n M_n D_n`` and multiplies ``M_n`` by ``1 - D_n`` (no logarithm
# or exponential per cell). Only the true curve's effort is summed (one ``log1p`` per cell).


@njit(cache=True)
def scan_truth_band(m_true, m_lo, m_hi, m_mix, w_mix, cells, ranges, q, tform, tta, ttb,
                    bform, bta, btb, x, y, g, radius, alt, holes):  # fmt: skip
    """One scan on the true curve and the band at once (one call: a call's argument typing
    costs about what 100 cells do): updates the three miss maps on ``cells`` (slant ranges
    ``ranges``) and returns ``(gain of POS true, of POS_lo, of POS_hi, the effort put on the
    cells, the effort put outside the area, the gain of POS on the mixture)``
    (:func:`outside_effort`). ``m_mix`` (empty: none) is the miss map of the curve
    ``(1 - w_mix) lo + w_mix hi`` of the band's own two curves (a Bayes belief's mid-point,
    lo or hi): its value is what :func:`curve_value` of that :class:`Mix` computes from the
    same two reads, so it costs no read of its own.

    The curves are read in one pass each, then summed in a third: reading the three tables
    in one loop ran 2x slower here (measured, ``benchmarks/accounting.py``); the values and
    the order of every sum are the same."""
    n = cells.shape[0]
    dv = np.empty(n)
    lov = np.empty(n)
    hiv = np.empty(n)
    for j in range(n):
        dv[j] = curve_value(tform, tta, ttb, ranges[j])
    for j in range(n):
        lov[j], hiv[j] = band_bounds(bform, bta, btb, ranges[j])
    g_true = 0.0
    g_lo = 0.0
    g_hi = 0.0
    g_mix = 0.0
    mixed = m_mix.shape[0] > 0
    spent = 0.0
    for j in range(n):
        c = cells[j]
        w = q[c]
        d = dv[j]
        if d > 0.0:
            g_true += w * m_true[c] * d
            m_true[c] *= 1.0 - d
            spent -= math.log1p(-min(d, 1.0 - 1e-12))
        lo = lov[j]
        hi = hiv[j]
        if lo > 0.0:
            g_lo += w * m_lo[c] * lo
            m_lo[c] *= 1.0 - lo
        if hi > 0.0:
            g_hi += w * m_hi[c] * hi
            m_hi[c] *= 1.0 - hi
        if mixed:
            dm = (1.0 - w_mix) * lo + w_mix * hi
            if dm > 0.0:
                g_mix += w * m_mix[c] * dm
                m_mix[c] *= 1.0 - dm
    outside = outside_effort(x, y, g, radius, alt, tform, tta, ttb, holes)
    return g_true, g_lo, g_hi, spent, outside, g_mix


@njit(cache=True)
def scan_curve(miss, cells, ranges, q, form, ta, tb, effort):
    """One scan on one curve (a Bayes belief's, or any curve without the fast pair):
    updates its miss map and returns ``(gain of POS, the effort put on the cells)`` (the
    curve read in a pass of its own, as :func:`scan_truth_band`; the effort only when
    ``effort``, else 0: a logarithm per cell is most of the call)."""
    n = cells.shape[0]
    dv = np.empty(n)
    for j in range(n):
        dv[j] = curve_value(form, ta, tb, ranges[j])
    gain = 0.0
    spent = 0.0
    for j in range(n):
        c = cells[j]
        d = dv[j]
        if d > 0.0:
            gain += q[c] * miss[c] * d
            miss[c] *= 1.0 - d
            if effort:
                spent -= math.log1p(-min(d, 1.0 - 1e-12))
    return gain, spent


@njit(cache=True)
def outside_effort(x, y, g, radius, alt, form, ta, tb, holes):
    """The effort a scan from ``(x, y)`` puts on the cells of its disk that are not active
    cells of the grid (outside it, or masked): ``Z_avail - Z`` of the scan (SPEC §11.2). The
    lattice and the range test are the sensing area's own (``gather``), so the disk is split
    exactly in two; the curve is evaluated only where the area ends. ``holes``
    (:func:`inactive_before`) skips the rows whose cells are all active cells of the grid
    (they hold none of it: the sum is the same, term for term)."""
    s = g.cell_m
    n = int(math.ceil(radius / s)) + 1
    cx = int(math.floor(x / s))
    cy = int(math.floor(y / s))
    a2 = alt * alt
    total = 0.0
    lo = cx - n
    hi = cx + n
    for iy in range(cy - n, cy + n + 1):
        inside_y = 0 <= iy < g.ny
        if inside_y and lo >= 0 and hi < g.nx:
            base = iy * (g.nx + 1)
            if holes[base + hi + 1] == holes[base + lo]:
                continue
        dy = (iy + 0.5) * s - y
        for ix in range(lo, hi + 1):
            if inside_y and 0 <= ix < g.nx and g.active[iy * g.nx + ix]:
                continue
            dx = (ix + 0.5) * s - x
            r = math.sqrt(dx * dx + dy * dy + a2)
            if r <= radius:
                d = curve_value(form, ta, tb, r)
                if d > 0.0:
                    total -= math.log1p(-min(d, 1.0 - 1e-12))
    return total


def inactive_before(grid: Grid) -> NDArray[np.int64]:
    """Per row of the grid, the number of inactive cells before each column: row ``iy``'s
    ``nx + 1`` prefix counts at ``iy * (nx + 1)`` (:func:`outside_effort`'s test)."""
    holes = (~grid.active.reshape(grid.ny, grid.nx)).astype(np.int64)
    out = np.zeros((grid.ny, grid.nx + 1), dtype=np.int64)
    np.cumsum(holes, axis=1, out=out[:, 1:])
    return out.ravel()


def _mix_weight(table: CurveTable, pair: CurveTable | None) -> float | None:
    """The weight ``w`` of ``table`` when it is a :class:`Mix` of the band pair's own two
    curves (the same forms and node arrays), so that :func:`scan_truth_band` computes its
    value exactly as :func:`curve_value` would, from the pair's reads; else None."""
    if pair is None or not isinstance(table.form, Mix) or not isinstance(pair.form, Mix):
        return None
    a, b = table.form, pair.form
    same = (a.a == b.a and a.b == b.b and np.array_equal(table.ta, pair.ta)
            and np.array_equal(table.tb, pair.tb))  # fmt: skip
    return float(a.w) if same else None


def _band_pair(band: Band, max_range_m: float) -> CurveTable | None:
    """The band as one :class:`Mix` whose bounds are ``(lo, hi)``, when it is spanned by two
    curves (the configured band always is), else None."""
    table = tabulate(band.lo, max_range_m)
    pair = spanning_pair(band.lo)
    if pair is None or not isinstance(table.form, Mix) or spanning_pair(band.hi) is None:
        return None
    a, b, _ = pair
    a2, b2, w_hi = spanning_pair(band.hi)  # type: ignore[misc]
    if a2 is not a or b2 is not b or w_hi != 1.0:
        return None
    return table


class Accountant:
    """POS, effort and the bound of one mission's path, kept scan by scan (SPEC §11.2).

    Parameters
    ----------
    grid : the area
    q : the normalised prior (:func:`normalised_prior`)
    true_curve : the simulator's curve (``None`` when unknown: those columns are NaN)
    band : the searcher's Pd band (``None``: ``pos_lo`` / ``pos_hi`` NaN)
    assumed : the curve a Bayes belief assumes (``None``: ``pos_assumed`` NaN; the true curve
        itself: its POS is the true one, not computed twice)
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
        self.form = grid.form
        self.holes = inactive_before(grid)
        self.q = np.ascontiguousarray(q, dtype=np.float64)
        self.max_range_m = r = float(max_range_m)
        self.altitude_m = float(altitude_m)
        n = grid.n_cells
        self.truth = tabulate(true_curve, r) if true_curve is not None else None
        self.pair = _band_pair(band, r) if band is not None and true_curve is not None else None
        # the curves scanned one by one: (index in pos, table); pos = [true, lo, hi, assumed]
        self.singles: list[tuple[int, CurveTable]] = []
        if band is not None and self.pair is None:
            self.singles += [(1, tabulate(band.lo, r)), (2, tabulate(band.hi, r))]
        if true_curve is not None and self.pair is None:
            self.singles.insert(0, (0, self.truth))  # type: ignore[arg-type]
        self.same_assumed = assumed is not None and assumed is true_curve
        self.miss = [np.ones(n) for _ in range(4)]
        self.mix_miss, self.mix_w = np.ones(0), 0.0  # the assumed curve in the band's pass
        if assumed is not None and not self.same_assumed:
            table = tabulate(assumed, r)
            w = _mix_weight(table, self.pair)
            if w is not None:
                self.mix_miss, self.mix_w = self.miss[3], w
            else:
                self.singles.append((3, table))
        known = (true_curve is not None, band is not None, band is not None, assumed is not None)
        self.pos = [0.0 if k else math.nan for k in known]
        self.effort = 0.0 if true_curve is not None else math.nan
        self.outside = self.effort
        self.n_active = grid.n_active
        q_active = self.q[self.q > 0.0]
        self.uniform = bool(q_active.size and np.ptp(q_active) <= 1e-15 * q_active.max())
        self._allocation: Allocation | None = None
        self._band_entry: Any = None  # scan_truth_band for this accountant's argument types

    @classmethod
    def for_world(cls, w: object, assumed: Curve | None) -> Accountant:
        """The accountant of a mission in world ``w`` (:func:`possearch.world.build.world`)."""
        grid = w.grid  # type: ignore[attr-defined]
        interval = w.prior_interval  # type: ignore[attr-defined]
        mid = None if interval is None else 0.5 * (interval[0] + interval[1])
        truth = w.truth  # type: ignore[attr-defined]
        return cls(grid, normalised_prior(mid, grid.active), truth.pd, w.band, assumed,  # type: ignore[attr-defined]
                   truth.max_range_m, truth.altitude_m)  # fmt: skip

    def scan(
        self, cells: NDArray[np.int64], ranges: NDArray[np.float64], x: float, y: float
    ) -> None:
        """Account one scan from ``(x, y)`` whose sensing area is ``cells`` at ``ranges``."""
        m, q, pos = self.miss, self.q, self.pos
        x, y = float(x), float(y)
        if self.pair is not None:
            t, b = self.truth, self.pair
            args = (m[0], m[1], m[2], self.mix_miss, self.mix_w, cells, ranges, q,
                    t.form, t.ta, t.tb,  # type: ignore[union-attr]
                    b.form, b.ta, b.tb, x, y, self.form, self.max_range_m, self.altitude_m,
                    self.holes)  # fmt: skip
            # every argument but the scan's cells and ranges is this accountant's own, of
            # fixed types: the kernel's entry point, bound at the first scan, skips the
            # dispatcher's typing (3 us of a 15 us scan); cells or ranges of another kind
            # go through the dispatcher, as does every call before the binding
            entry = self._band_entry
            if entry is not None and c_vector(cells, np.int64) and c_vector(ranges, np.float64):
                g_true, g_lo, g_hi, spent, outside, g_mix = entry(*args)
            else:
                g_true, g_lo, g_hi, spent, outside, g_mix = scan_truth_band(*args)
                if entry is None and c_vector(cells, np.int64) and c_vector(ranges, np.float64):
                    self._band_entry = compiled_for(scan_truth_band, args) or scan_truth_band
            pos[0] += g_true
            pos[1] += g_lo
            pos[2] += g_hi
            self.effort += spent
            self.outside += outside
            if self.mix_miss.size:
                pos[3] += g_mix
        for i, t in self.singles:
            gain, spent = scan_curve(m[i], cells, ranges, q, t.form, t.ta, t.tb, i == 0)
            pos[i] += gain
            if i == 0:
                self.effort += spent
                self.outside += outside_effort(x, y, self.form, self.max_range_m,
                                               self.altitude_m, t.form, t.ta, t.tb,
                                               self.holes)  # fmt: skip

    @property
    def effort_available(self) -> float:
        """``Z_avail``: the effort over the area plus what the disks put outside it."""
        return self.effort + self.outside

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
        assumed = self.pos[0] if self.same_assumed else self.pos[3]
        return (self.pos[0], self.pos[1], self.pos[2], assumed, self.effort, z_avail, best,
                efficiency)  # fmt: skip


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
    out = {s: _cached_widths(curves, s, r, alt) for s in scan_spacings(w)}
    object.__setattr__(w, "_sweep_widths", out)
    return out  # type: ignore[return-value]


def _widths(curves: tuple, spacing_m: float, max_range_m: float, alt: float) -> tuple:
    """:func:`sweep_width` of each curve on one geometry (:func:`lateral_range_curves`)."""
    x, laterals = lateral_range_curves(curves, spacing_m, max_range_m, alt)
    return tuple(float(np.sum((lat[1:] + lat[:-1]) * np.diff(x))) for lat in laterals)


@lru_cache(maxsize=256)
def _cached_sweep_widths(curves: tuple, spacing_m: float, max_range_m: float, alt: float):
    return _widths(curves, spacing_m, max_range_m, alt)


def _cached_widths(curves: tuple, spacing_m: float, max_range_m: float, alt: float) -> tuple:
    """:func:`_widths`, once per (curves, spacing, geometry): the points of a sweep share
    their band, and every mission's summary its scenario's widths."""
    try:
        return _cached_sweep_widths(curves, float(spacing_m), float(max_range_m), float(alt))
    except TypeError:  # an unhashable user callable
        return _widths(curves, spacing_m, max_range_m, alt)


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
