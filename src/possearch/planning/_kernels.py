"""Compiled planner choice: admissibility of end poses and the tie rule of SPEC §5."""

from __future__ import annotations

import numpy as np
from numba import njit


@njit(cache=True)
def inside(ex, ey, width, height):
    """``Grid.contains`` for the end poses: the closed rectangle S."""
    out = np.empty(ex.shape[0], dtype=np.bool_)
    for i in range(ex.shape[0]):
        out[i] = (ex[i] >= 0.0) and (ex[i] <= width) and (ey[i] >= 0.0) and (ey[i] <= height)
    return out


@njit(cache=True)
def choose(rewards, admissible, ex, ey, cx, cy, tie_tolerance):
    """:func:`possearch.planning.base.choose_action` compiled (same rule, same result).

    Ties are rewards within ``tie_tolerance * |best|`` of the best (relative to the best
    alone, SPEC §5); the first in action order wins. With nothing admissible, the action
    whose end pose is nearest ``(cx, cy)``.
    """
    n = rewards.shape[0]
    best = -np.inf
    any_ok = False
    for i in range(n):
        if admissible[i]:
            any_ok = True
            if rewards[i] > best:
                best = rewards[i]
    if not any_ok:
        k = 0
        dmin = np.inf
        for i in range(n):
            d = np.hypot(ex[i] - cx, ey[i] - cy)
            if d < dmin:
                dmin = d
                k = i
        return k
    tol = tie_tolerance * abs(best)
    for i in range(n):
        if admissible[i] and rewards[i] >= best - tol:
            return i
    return 0
