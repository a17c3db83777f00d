"""Search-theory accounting for an object that moves (SPEC §12.6): POS over the belief's
initial ensemble at each scan's time, and the moving-object bound (Brown 1980, the
forward-and-backward iteration, with a Frank-Wolfe upper bound that holds at any iterate).

The static accounting (:mod:`possearch.accounting`) keeps the effort columns; this module
adds what a moving object changes. :mod:`possearch.accounting` re-exports its names.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from numpy.typing import NDArray

from possearch._jit import njit
from possearch.accounting import Accountant
from possearch.world._tables import curve_value
from possearch.world.grid import Grid
from possearch.world.sensor import Curve, tabulate


@njit(cache=True)
def scan_pos(miss, pos, x, y, alt, radius, form, ta, tb):
    """One scan's POS gain over an ensemble of equal weights (SPEC §12.6): the mean over
    particles of ``miss_i D(r_i)``, and ``miss_i *= 1 - D(r_i)``; ``r_i`` the particle's
    slant range (D = 0 beyond ``radius``)."""
    n = pos.shape[0]
    gain = 0.0
    for i in range(n):
        dx = pos[i, 0] - x
        dy = pos[i, 1] - y
        r = math.sqrt(dx * dx + dy * dy + alt * alt)
        if r > radius:
            continue
        d = curve_value(form, ta, tb, r)
        gain += miss[i] * d
        miss[i] *= 1.0 - d
    return gain / n


class DriftAccountant:
    """SPEC §12.6's accounting for a moving object: POS over an ensemble of equally weighted
    sample paths (the belief's initial ensemble: its own prediction), ``r_is`` the range
    from scan s to particle i *at scan s's time*, for the true curve, the band's edges and
    the assumed curve; the effort columns as for static targets (§11.2, on the cells).

    ``pos_bound`` is the moving-object bound (:class:`MovingBound`, Brown's iteration over the
    same initial ensemble, each scan's effort ``Z_avail``'s increment) and ``efficiency =
    POS / pos_bound``, both every :attr:`BOUND_EVERY` steps and at the last (NaN between); the
    static bound of §11.2 does not hold for an object that moves."""

    #: the moving-object bound is computed every this many steps (``drift.bound_every``;
    #: and at the last; 0: never): each evaluation costs sweeps over every scan so far
    BOUND_EVERY = 100

    def __init__(
        self,
        static: Accountant,
        ensemble: Any,
        curves: list[Curve | None],
        max_range_m: float,
        altitude_m: float,
        grid: Grid | None = None,
    ) -> None:
        self.static = static
        self.grid = grid if grid is not None else static.grid
        self.moving = MovingBound(self.grid.n_cells, ensemble.n)
        self.rows = 0
        self.last_steps: int | None = None
        self.ensemble = ensemble
        self.max_range_m = float(max_range_m)
        self.altitude_m = float(altitude_m)
        self.tables = [None if c is None else tabulate(c, self.max_range_m) for c in curves]
        n = ensemble.n
        self.miss = [np.ones(n) for _ in curves]
        self.pos = [0.0 if t is not None else math.nan for t in self.tables]

    @classmethod
    def for_world(cls, w: object, ensemble: Any, assumed: Curve | None) -> DriftAccountant:
        static = Accountant.for_world(w, None)
        band = w.band  # type: ignore[attr-defined]
        truth = w.truth  # type: ignore[attr-defined]
        return cls(static, ensemble, [truth.pd, band.lo, band.hi, assumed], truth.max_range_m,
                   truth.altitude_m)  # fmt: skip

    def scan(self, cells: NDArray[np.int64], ranges: NDArray[np.float64], x: float, y: float,
             t: float = 0.0) -> None:  # fmt: skip
        """Account one scan from ``(x, y)`` at time ``t``."""
        before = self.static.effort_available
        self.static.scan(cells, ranges, x, y)
        pos = np.ascontiguousarray(self.ensemble.at(float(t)))
        g = self.grid
        self.moving.add(g.active_cell_of(pos[:, 0], pos[:, 1]),
                        self.static.effort_available - before)  # fmt: skip
        for i, table in enumerate(self.tables):
            if table is not None:
                self.pos[i] += scan_pos(
                    self.miss[i],
                    pos,
                    float(x),
                    float(y),
                    self.altitude_m,
                    self.max_range_m,
                    table.form,
                    table.ta,
                    table.tb,
                )

    def row(self) -> tuple[float, ...]:
        """The values of :data:`ACCOUNT_COLUMNS` now; the bound and the efficiency every
        :attr:`BOUND_EVERY` steps and at the mission's last (NaN between)."""
        s = self.static
        self.rows += 1
        best = efficiency = math.nan
        every = self.BOUND_EVERY
        if every > 0 and (self.rows % every == 0 or self.rows == self.last_steps):
            best = self.moving.bound()
            efficiency = self.pos[0] / best if best > 0.0 else math.nan
        return (self.pos[0], self.pos[1], self.pos[2], self.pos[3], s.effort,
                s.effort_available, best, efficiency)  # fmt: skip


# -- the moving-object bound (SPEC §12.6; Brown 1980) -------------------------------------------
@njit(cache=True)
def _fill(q, z):
    """Water-filling of one period: ``phi_c = max(0, ln(q_c / lam))`` with ``sum phi = z``
    (Koopman's allocation for weights ``q``); returns phi (§11.2's, per occupied cell)."""
    m = q.shape[0]
    phi = np.zeros(m)
    if z <= 0.0 or m == 0:
        return phi
    order = np.argsort(-q)
    logs = 0.0
    log_lam = 0.0
    for k in range(m):
        qk = q[order[k]]
        if qk <= 0.0:
            break
        logs += math.log(qk)
        log_lam = (logs - z) / (k + 1)
        if k + 1 == m or q[order[k + 1]] <= 0.0 or math.log(q[order[k + 1]]) <= log_lam:
            break
    for j in range(m):
        if q[j] > 0.0:
            v = math.log(q[j]) - log_lam
            if v > 0.0:
                phi[j] = v
    return phi


@njit(cache=True)
def _group(row, weights, slot, used, q):
    """Sum ``weights`` by cell (``row``: each particle's cell, < 0 none) into ``q[:m]``, the
    cells in ``used[:m]`` in order of first appearance; returns m. ``slot`` (all -1 on entry)
    maps a cell to its place; the caller sets ``slot[used[:m]]`` back to -1 when done."""
    m = 0
    for i in range(row.shape[0]):
        c = row[i]
        if c < 0:
            continue
        k = slot[c]
        if k < 0:
            k = m
            slot[c] = m
            used[m] = c
            q[m] = 0.0
            m += 1
        q[k] += weights[i]
    return m


@njit(cache=True)
def brown_bound(cells, p, z, f, n_cells, passes, tol):
    """Brown's forward-and-backward iteration (Brown 1980, Oper. Res. 28(6)) for the largest
    ``sum_i p_i (1 - exp(-sum_s phi_s[cells[s, i]]))`` with each period's effort ``z[s]``
    placed anywhere (SPEC §12.6): each period in turn gets the water-filling of the weights
    ``q_c = sum_{i in c} p_i exp(-(exposure of i by the other periods))``.

    ``f[s, i]`` (in, out) is the effort on particle i's cell at period s (a warm start);
    particles with ``cells < 0`` (outside S) get none. Returns ``(value, upper)``: the
    objective of the allocation found, and the Frank-Wolfe bound ``value + sum_s (z_s max_c g_s,c
    - sum_c g_s,c phi_s,c)`` (``g`` the gradient) that no allocation exceeds (the objective is
    concave): the number reported, valid whether or not the iteration has converged. Stops
    when ``upper - value <= tol * upper`` or after ``passes`` sweeps."""
    n_s, n = cells.shape
    e = np.zeros(n)
    for s in range(n_s):
        for i in range(n):
            e[i] += f[s, i]
    slot = np.full(n_cells, -1, dtype=np.int64)
    used = np.empty(n, dtype=np.int64)
    q = np.empty(n)
    g = np.empty(n)
    value = 0.0
    upper = 0.0
    for it in range(passes):
        forward = it % 2 == 0
        for step in range(n_s):
            s = step if forward else n_s - 1 - step
            for i in range(n):
                g[i] = p[i] * math.exp(-(e[i] - f[s, i]))
            m = _group(cells[s], g, slot, used, q)
            phi = _fill(q[:m], z[s])
            for i in range(n):
                c = cells[s, i]
                if c < 0:
                    continue
                new = phi[slot[c]]
                e[i] += new - f[s, i]
                f[s, i] = new
            for k in range(m):
                slot[used[k]] = -1
        if (it + 1) % 5 != 0 and it != passes - 1:
            continue  # the bound (as many exponentials as a sweep) every fifth sweep
        # the objective and its Frank-Wolfe bound
        value = 0.0
        for i in range(n):
            value += p[i] * (1.0 - math.exp(-e[i]))
        gap = 0.0
        for i in range(n):
            g[i] = p[i] * math.exp(-e[i])
        for s in range(n_s):
            spent = 0.0
            for i in range(n):
                if cells[s, i] >= 0:
                    spent += g[i] * f[s, i]
            m = _group(cells[s], g, slot, used, q)
            best = 0.0
            for k in range(m):
                if q[k] > best:
                    best = q[k]
                slot[used[k]] = -1
            gap += z[s] * best - spent
        upper = value + max(gap, 0.0)
        if upper - value <= tol * upper:
            break
    return value, upper


class MovingBound:
    """The moving-object bound of a mission's scans (SPEC §12.6), warm-started from one
    evaluation to the next: the initial ensemble's cells at each scan's time and each scan's
    effort (``Z_avail``'s increment, as the static bound uses ``Z_avail``)."""

    #: sweeps per evaluation (warm-started: the last evaluation of a mission has had them
    #: all) and the relative gap at which an evaluation stops
    PASSES = 10
    TOL = 1e-3

    def __init__(self, n_cells: int, n: int) -> None:
        self.n_cells = n_cells
        self.p = np.full(n, 1.0 / n)
        self.cells: list[NDArray[np.int64]] = []
        self.z: list[float] = []
        self.f = np.zeros((0, n))

    def add(self, cells: NDArray[np.int64], z: float) -> None:
        self.cells.append(np.asarray(cells, dtype=np.int64))
        self.z.append(float(z))

    def bound(self) -> float:
        """The bound over every scan so far (NaN before the first scan with effort)."""
        s = len(self.cells)
        if s == 0 or not sum(self.z) > 0.0:
            return math.nan
        if self.f.shape[0] < s:
            self.f = np.vstack([self.f, np.zeros((s - self.f.shape[0], self.p.size))])
        _, upper = brown_bound(np.stack(self.cells), self.p, np.asarray(self.z), self.f,
                               self.n_cells, self.PASSES, self.TOL)  # fmt: skip
        return float(upper)
