"""OSPA kept up to date as estimates come and go: an incremental optimal assignment.

OSPA (SPEC §6) is the value of an optimal assignment between the estimates (rows, which
change every step) and the true targets (columns, fixed for a mission). Re-solving it
from scratch at every step costs O(n^2 m); but a step adds or removes only a few rows,
and an optimal assignment can be repaired after such a change by one shortest augmenting
path (a Hungarian-method step) in O(n (n + m)).

Formulation. With normalised costs ``C_ij = (min(c, d_ij)/c)^p`` in [0, 1] and weights
``W_ij = C_ij - 1 <= 0``, the OSPA numerator is ``c^p (S + max(m, n))`` where ``S`` is the
minimum of ``sum W_ij`` over matchings of any size (a pair never costs more than leaving
both ends unmatched). Its LP dual has ``u_i <= 0`` per row, ``v_j <= 0`` per column and
``u_i + v_j <= W_ij``; a matching is optimal exactly when the duals are feasible, matched
pairs are tight, and unmatched rows and columns have dual 0. Adding a row sets
``u_r = min(0, min_j W_rj - v_j)``; if that is below 0 the row must be matched, and one
Dijkstra search over reduced costs from it (ending at an unmatched column, or by leaving
some row unmatched) restores optimality. Removing a matched row leaves its column
unmatched: the same step, from that column, on the transposed problem.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray

from possearch._jit import njit


@njit(cache=True)
def _augment(w, u, v, rmatch, cmatch, col_active, r):
    """Make row ``r`` (just added, dual ``u[r]`` set) part of an optimal matching.

    ``w[i, j]`` is the weight of row i and column j (pass a transposed view to work from
    a column). Arrays are changed in place.
    """
    if u[r] >= 0.0:
        u[r] = 0.0
        return
    n = w.shape[1]
    dist = np.full(n, np.inf)
    pred = np.full(n, -1, dtype=np.int64)
    visited = np.zeros(n, dtype=np.bool_)
    rows = np.empty(n + 1, dtype=np.int64)
    drow = np.empty(n + 1)
    nrows = 1
    rows[0] = r
    drow[0] = 0.0
    i = r
    di = 0.0
    best_null = -u[r]
    null_row = r
    sink = -1
    length = 0.0
    while True:
        for j in range(n):
            if visited[j] or not col_active[j]:
                continue
            c = di + w[i, j] - u[i] - v[j]
            if c < dist[j]:
                dist[j] = c
                pred[j] = i
        jmin = -1
        dmin = np.inf
        for j in range(n):
            if not visited[j] and col_active[j] and dist[j] < dmin:
                dmin = dist[j]
                jmin = j
        if best_null <= dmin:
            length = best_null
            sink = -1
            break
        visited[jmin] = True
        if cmatch[jmin] == -1:
            length = dmin
            sink = jmin
            break
        i = cmatch[jmin]
        di = dmin
        rows[nrows] = i
        drow[nrows] = di
        nrows += 1
        cand = di - u[i]
        if cand < best_null:
            best_null = cand
            null_row = i
    for j in range(n):
        if visited[j]:
            v[j] -= length - dist[j]
    for k in range(nrows):
        u[rows[k]] += length - drow[k]
    if sink == -1:
        if null_row == r:
            return  # cheapest is to leave r unmatched; u[r] is now 0
        j = rmatch[null_row]
        rmatch[null_row] = -1
    else:
        j = sink
    while True:
        i = pred[j]
        nxt = rmatch[i]
        rmatch[i] = j
        cmatch[j] = i
        if i == r:
            break
        j = nxt


@njit(cache=True)
def _add_row(w, u, v, rmatch, cmatch, col_active, r):
    best = 0.0
    for j in range(w.shape[1]):
        if col_active[j]:
            best = min(best, w[r, j] - v[j])
    u[r] = best
    rmatch[r] = -1
    _augment(w, u, v, rmatch, cmatch, col_active, r)


@njit(cache=True)
def _weights(points, targets, cutoff, order):
    out = np.empty((points.shape[0], targets.shape[0]))
    for i in range(points.shape[0]):
        for j in range(targets.shape[0]):
            dx = points[i, 0] - targets[j, 0]
            dy = points[i, 1] - targets[j, 1]
            c = min(1.0, math.sqrt(dx * dx + dy * dy) / cutoff)
            out[i, j] = (c if order == 1.0 else c**order) - 1.0
    return out


class IncrementalOSPA:
    """OSPA between a changing set of estimates and fixed targets (cut-off c, order p).

    ``add(key, xy)`` and ``remove(key)`` change the estimate set; ``value`` is the OSPA
    distance, equal to :func:`possearch.metrics.ospa` of the current sets (tests check it
    against SciPy's ``linear_sum_assignment`` over random sequences of changes).
    """

    def __init__(self, targets: NDArray[np.float64], cutoff: float, order: float) -> None:
        self.targets = np.ascontiguousarray(targets, dtype=np.float64).reshape(-1, 2)
        self.cutoff = float(cutoff)
        self.order = float(order)
        n = self.targets.shape[0]
        self.n = n
        cap = 64
        self.w = np.zeros((cap, n))
        # the transpose kept C-contiguous beside it: a removal works from a column, and one
        # array layout means one compiled specialisation of the kernels (first-run time)
        self.wt = np.zeros((n, cap))
        self.u = np.zeros(cap)
        self.v = np.zeros(n)
        self.rmatch = np.full(cap, -1, dtype=np.int64)
        self.cmatch = np.full(n, -1, dtype=np.int64)
        self.active = np.zeros(cap, dtype=bool)
        self.all_cols = np.ones(n, dtype=bool)
        self.slot: dict[int, int] = {}
        self.free: list[int] = list(range(cap - 1, -1, -1))
        self._value: float | None = None  # cached until the next change

    def _grow(self) -> None:
        cap = self.w.shape[0]
        self.w = np.vstack([self.w, np.zeros((cap, self.n))])
        self.wt = np.ascontiguousarray(self.w.T)
        self.u = np.concatenate([self.u, np.zeros(cap)])
        self.rmatch = np.concatenate([self.rmatch, np.full(cap, -1, dtype=np.int64)])
        self.active = np.concatenate([self.active, np.zeros(cap, dtype=bool)])
        self.free.extend(range(2 * cap - 1, cap - 1, -1))

    def add_many(self, keys: list[int], points: NDArray[np.float64]) -> None:
        if not keys:
            return
        self._value = None
        weights = _weights(
            np.asarray(points, dtype=np.float64).reshape(-1, 2),
            self.targets,
            self.cutoff,
            self.order,
        )
        for key, row in zip(keys, weights, strict=True):
            if not self.free:
                self._grow()
            r = self.free.pop()
            self.slot[key] = r
            self.w[r] = row
            self.wt[:, r] = row
            self.active[r] = True
            if self.n:
                _add_row(self.w, self.u, self.v, self.rmatch, self.cmatch, self.all_cols, r)

    def remove(self, key: int) -> None:
        self._value = None
        r = self.slot.pop(key)
        j = int(self.rmatch[r])
        self.active[r] = False
        self.u[r] = 0.0
        self.rmatch[r] = -1
        self.free.append(r)
        if j >= 0:
            self.cmatch[j] = -1
            _add_row(self.wt, self.v, self.u, self.cmatch, self.rmatch, self.active, j)

    @property
    def m(self) -> int:
        return len(self.slot)

    @property
    def value(self) -> float:
        if self._value is None:
            self._value = self._compute()
        return self._value

    def _compute(self) -> float:
        m, n = self.m, self.n
        if m == 0 and n == 0:
            return 0.0
        if m == 0 or n == 0:
            return self.cutoff
        matched = self.active & (self.rmatch >= 0)
        rows = np.nonzero(matched)[0]
        s = float(self.w[rows, self.rmatch[rows]].sum())
        big = max(m, n)
        return self.cutoff * max(0.0, (s + big) / big) ** (1.0 / self.order)
