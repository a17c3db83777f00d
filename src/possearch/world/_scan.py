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
    """Reporting cells (unsorted, repeats possible) and per-target detection flags, given the
    draws; the caller sorts them (``np.unique`` compiled costs seconds of first-run time).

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
    for j in range(fov_cells.shape[0]):
        if fa_u[j] < truth.false_alarm:
            cells[k] = fov_cells[j]
            k += 1
    return cells[:k], detected
