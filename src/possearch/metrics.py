"""OSPA (Schuhmacher, Vo & Vo 2008) and detection counts (SPEC §6)."""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray

from possearch._jit import njit


def ospa(
    x: NDArray[np.float64], y: NDArray[np.float64], cutoff: float, order: float = 1.0
) -> float:
    """OSPA distance between point sets ``x`` (m, 2) and ``y`` (n, 2).

    ``( (1/n) [ min_pi sum_i min(c, |x_i - y_pi(i)|)^p + c^p (n - m) ] )^(1/p)`` for
    ``m <= n`` (roles swapped otherwise); 0 when both are empty, ``c`` when one is.

    Costs are computed as ``(min(c, d)/c)^p`` and the result scaled by ``c``, so large
    orders neither overflow nor lose precision.

    Only points that are within ``c`` of some point of the other set can lower the
    cost below ``c^p``, so the assignment is solved on those rows and columns alone; the
    rest are paired at cost ``c^p`` (an exact reduction: an optimal assignment never
    needs to pair a far point while a near one is free).
    """
    x = np.asarray(x, dtype=np.float64).reshape(-1, 2)
    y = np.asarray(y, dtype=np.float64).reshape(-1, 2)
    m, n = x.shape[0], y.shape[0]
    if m == 0 and n == 0:
        return 0.0
    big = max(m, n)
    if m == 0 or n == 0:
        return float(cutoff)
    cost, near_r, near_c = _costs(x / cutoff, y / cutoff, 1.0, float(order))
    total = 0.0
    paired = 0
    if near_r.any():
        sub = cost
        if not (near_r.all() and near_c.all()):
            sub = cost[np.ix_(np.nonzero(near_r)[0], np.nonzero(near_c)[0])]
        from scipy.optimize import linear_sum_assignment  # 0.1 s to import: on first use

        r, c = linear_sum_assignment(sub)
        total = float(sub[r, c].sum())
        paired = r.size
    total += big - paired
    return float(cutoff * (total / big) ** (1.0 / order))


def _costs_numpy(
    x: NDArray[np.float64], y: NDArray[np.float64], cutoff: float, order: float
) -> tuple[NDArray[np.float64], NDArray[np.bool_], NDArray[np.bool_]]:
    d = np.hypot(x[:, None, 0] - y[None, :, 0], x[:, None, 1] - y[None, :, 1])
    cost = np.minimum(d, cutoff)
    if order != 1.0:
        cost = cost**order
    near = cost < cutoff**order
    return cost, near.any(axis=1), near.any(axis=0)


@njit(cache=True)
def _costs(x, y, cutoff, order):
    """``min(c, |x_i - y_j|)**p`` for all pairs, and which rows / columns have an entry below
    ``c**p``: the compiled twin of :func:`_costs_numpy`."""
    m = x.shape[0]
    n = y.shape[0]
    cost = np.empty((m, n))
    cp = cutoff**order
    near_r = np.zeros(m, dtype=np.bool_)
    near_c = np.zeros(n, dtype=np.bool_)
    for i in range(m):
        for j in range(n):
            dx = x[i, 0] - y[j, 0]
            dy = x[i, 1] - y[j, 1]
            d = min(cutoff, math.sqrt(dx * dx + dy * dy))
            v = d if order == 1.0 else d**order
            cost[i, j] = v
            if v < cp:
                near_r[i] = True
                near_c[j] = True
    return cost, near_r, near_c
