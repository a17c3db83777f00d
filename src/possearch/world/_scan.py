"""The truth simulator's compiled scan (the production twin of ``scan_in_area``)."""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

from possearch._jit import njit
from possearch.world._geometry import active_cell
from possearch.world._tables import Cubic, Hermite, Linear, Mix, curve_value


class TruthForm(NamedTuple):
    """The true sensor as the kernel takes it."""

    pd: Hermite | Linear | Cubic | Mix
    false_alarm: float
    max_range: float
    altitude: float
    sigma_range: float
    sigma_bearing: float


@njit(cache=True)
def scan_reports(x, y, targets, truth, ta, tb, u, noise, fa_u, fov_cells, g):
    """The sorted distinct reporting cells and per-target detection flags, given the draws
    (``np.unique`` of every report's cell; written out here, as :func:`merge_sorted`: numba's
    own ``np.unique`` costs seconds of first-run compilation, and NumPy's a few microseconds
    a scan, 2 % of a paper mission).

    ``ta, tb``: the arrays of the true curve's form ``truth.pd``.
    """
    n_t = targets.shape[0]
    detected = np.zeros(n_t, dtype=np.bool_)
    cells = np.empty(n_t + fov_cells.shape[0], dtype=np.int64)
    k = 0
    alt = truth.altitude
    for i in range(n_t):
        dx = targets[i, 0] - x
        dy = targets[i, 1] - y
        horiz = math.hypot(dx, dy)
        slant = math.sqrt(horiz * horiz + alt * alt)
        p = curve_value(truth.pd, ta, tb, slant) if slant <= truth.max_range else 0.0
        if u[i] < p:
            detected[i] = True
            rr = horiz + truth.sigma_range * noise[0, i]
            bb = math.atan2(dy, dx) + truth.sigma_bearing * noise[1, i]
            c = active_cell(x + rr * math.cos(bb), y + rr * math.sin(bb), g)
            if c >= 0:
                cells[k] = c
                k += 1
    n_det = k
    for j in range(fov_cells.shape[0]):  # the sensing area is sorted: so are these
        if fa_u[j] < truth.false_alarm:
            cells[k] = fov_cells[j]
            k += 1
    return merge_sorted(cells[:k], n_det), detected


@njit(cache=True)
def heap_sort(a):
    """Sort the int64 array ``a`` in place (heapsort: ``O(n log n)`` whatever the order)."""
    n = a.shape[0]
    for start in range(n // 2 - 1, -1, -1):
        _sift(a, start, n)
    for end in range(n - 1, 0, -1):
        a[0], a[end] = a[end], a[0]
        _sift(a, 0, end)


@njit(cache=True)
def _sift(a, root, end):
    while True:
        child = 2 * root + 1
        if child >= end:
            return
        if child + 1 < end and a[child] < a[child + 1]:
            child += 1
        if a[root] >= a[child]:
            return
        a[root], a[child] = a[child], a[root]
        root = child


@njit(cache=True)
def merge_sorted(cells, n_first):
    """The sorted distinct values of ``cells`` (``np.unique``), whose part from ``n_first``
    on is sorted already: the first part is sorted in place, then both are merged."""
    heap_sort(cells[:n_first])
    out = np.empty(cells.shape[0], dtype=np.int64)
    i, j, k = 0, n_first, 0
    n = cells.shape[0]
    while i < n_first or j < n:
        if j >= n or (i < n_first and cells[i] <= cells[j]):
            v = cells[i]
            i += 1
        else:
            v = cells[j]
            j += 1
        if k == 0 or out[k - 1] != v:
            out[k] = v
            k += 1
    return out[:k]
