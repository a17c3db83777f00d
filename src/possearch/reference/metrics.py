"""OSPA by enumeration: the oracle of :func:`possearch.metrics.ospa` and of the incremental
assignment (:class:`~possearch.assignment.IncrementalOSPA`)."""

from __future__ import annotations

from itertools import permutations

import numpy as np
from numpy.typing import NDArray


def ospa_bruteforce(
    x: NDArray[np.float64], y: NDArray[np.float64], cutoff: float, order: float = 1.0
) -> float:
    """OSPA by enumerating every assignment (an oracle for sets of up to ~7 points)."""
    x = np.asarray(x, dtype=np.float64).reshape(-1, 2)
    y = np.asarray(y, dtype=np.float64).reshape(-1, 2)
    if x.shape[0] > y.shape[0]:
        x, y = y, x
    m, n = x.shape[0], y.shape[0]
    if n == 0:
        return 0.0
    best = np.inf
    for perm in permutations(range(n), m):
        s = sum(min(cutoff, float(np.hypot(*(x[i] - y[j])))) ** order for i, j in enumerate(perm))
        best = min(best, s)
    return float(((best + cutoff**order * (n - m)) / n) ** (1.0 / order))
