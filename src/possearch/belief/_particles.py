"""Compiled kernels of the particle beliefs (SPEC §12.3): the update and the rewards.

One loop over the particles each; a particle's cell is the active cell that holds its
position (§2.3), it is *seen* by a scan when that cell's centre is within the sensing range
(the cell lies in the sensing area, §2.2), and the detection probability is read at the
particle's own slant range (0 beyond ``max_range``). :mod:`possearch.reference.particles`
is the NumPy oracle the tests compare each kernel with.
"""

from __future__ import annotations

import math

import numpy as np

from possearch._jit import njit
from possearch.world._geometry import active_cell
from possearch.world._tables import curve_value


@njit(cache=True)
def seen_range(px, py, c, x, y, g, radius, alt):
    """The particle's slant range from ``(x, y)`` if its cell ``c`` is in the sensing area
    of ``(x, y)``, else -1."""
    s = g.cell_m
    cx = (c % g.nx + 0.5) * s - x
    cy = (c // g.nx + 0.5) * s - y
    if math.sqrt(cx * cx + cy * cy + alt * alt) > radius:
        return -1.0
    dx = px - x
    dy = py - y
    return math.sqrt(dx * dx + dy * dy + alt * alt)


@njit(cache=True)
def particle_cells(pos, g):
    """The active cell of every particle (-1: outside S or in an inactive cell)."""
    n = pos.shape[0]
    out = np.empty(n, dtype=np.int64)
    for i in range(n):
        out[i] = active_cell(pos[i, 0], pos[i, 1], g)
    return out


@njit(cache=True)
def update_particles(w, pos, cells, reported, x, y, g, radius, alt, form, ta, tb, f, combined):
    """Multiply each seen particle's weight by the cell-level likelihood ratio of the scan
    from ``(x, y)`` (eqs. 1-3 per particle): ``D~ / F`` in a reported cell,
    ``(1 - D~) / (1 - F)`` elsewhere in the sensing area (``= 1 - D`` for the combined
    model), ``D~ = D + F (1 - D)`` (combined) or ``D``. ``reported``: per cell, the scan
    holds a report there. Returns the number of particles seen."""
    n = w.shape[0]
    seen = 0
    for i in range(n):
        c = cells[i]
        if c < 0 or w[i] == 0.0:
            continue
        r = seen_range(pos[i, 0], pos[i, 1], c, x, y, g, radius, alt)
        if r < 0.0:
            continue
        seen += 1
        d = curve_value(form, ta, tb, r) if r <= radius else 0.0
        dt = d + f * (1.0 - d) if combined else d
        if reported[c]:
            w[i] *= dt / f
        elif combined:
            w[i] *= 1.0 - d
        else:
            w[i] *= (1.0 - dt) / (1.0 - f)
    return seen


@njit(cache=True)
def expected_detections(w, pos, cells, xs, ys, admissible, g, radius, alt, form, ta, tb):
    """Per pose: ``sum_i w_i D(r_i)`` over the particles its scan sees (SPEC §12.5's myopic
    rule of search theory: the expected number of detections of the scan)."""
    m = xs.shape[0]
    out = np.zeros(m)
    n = w.shape[0]
    for a in range(m):
        if not admissible[a]:
            continue
        total = 0.0
        x = xs[a]
        y = ys[a]
        for i in range(n):
            c = cells[i]
            if c < 0 or w[i] == 0.0:
                continue
            r = seen_range(pos[i, 0], pos[i, 1], c, x, y, g, radius, alt)
            if r < 0.0 or r > radius:
                continue
            total += w[i] * curve_value(form, ta, tb, r)
        out[a] = total
    return out


@njit(cache=True)
def scan_misses(miss, w, pos, cells, x, y, g, radius, alt, form, ta, tb):
    """``miss_i *= 1 - D(r_i)`` for each particle a scan from ``(x, y)`` sees (a sequence's
    reward: the mass detected at least once is ``sum_i w_i (1 - miss_i)``)."""
    n = w.shape[0]
    for i in range(n):
        c = cells[i]
        if c < 0 or w[i] == 0.0:
            continue
        r = seen_range(pos[i, 0], pos[i, 1], c, x, y, g, radius, alt)
        if r < 0.0 or r > radius:
            continue
        miss[i] *= 1.0 - curve_value(form, ta, tb, r)
