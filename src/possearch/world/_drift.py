"""The drift's compiled path readers (the production twins of :mod:`possearch.world.drift`'s
NumPy forms; :func:`possearch.reference.particles.leeway_position` is their oracle)."""

from __future__ import annotations

import numpy as np

from possearch._jit import njit


@njit(cache=True)
def leeway_at(t0, x0, v, cw, jibes, t):
    """``x0 + v (t - t0) + cw S(t)`` per path, ``S`` the signed time on the initial side
    (each jibe before ``t`` flips the side; ``jibes`` increasing per row, +inf padded)."""
    n = x0.shape[0]
    k = jibes.shape[1]
    out = np.empty((n, 2))
    dt = t - t0
    for i in range(n):
        s = 0.0
        last = t0
        sign = 1.0
        for j in range(k):
            tj = jibes[i, j]
            if tj >= t:
                break
            if tj > last:
                s += sign * (tj - last)
                last = tj
            sign = -sign
        if t > last:
            s += sign * (t - last)
        out[i, 0] = x0[i, 0] + v[i, 0] * dt + cw[i, 0] * s
        out[i, 1] = x0[i, 1] + v[i, 1] * dt + cw[i, 1] * s
    return out


@njit(cache=True)
def correct_and_locate(pos, d, u, tc, t, corrected, g):
    """In place, an ensemble's corrections added to its base positions ``pos`` at time
    ``t`` (``pos + d + u max(t - tc, 0)``, the operations of :meth:`Ensemble.at` in its
    order), and the active cell of every position (SPEC §2.3, as
    :func:`possearch.world._geometry.active_cell`, a point on the far edge in the last cell;
    -1 outside S or in an inactive cell; the floor written as a truncation, coordinates
    being >= 0 there): one pass, no temporaries."""
    n = pos.shape[0]
    cells = np.empty(n, dtype=np.int64)
    width = g.nx * g.cell_m
    height = g.ny * g.cell_m
    s = g.cell_m
    active = g.active
    for i in range(n):
        if corrected:
            m = t - tc[i]
            if not m > 0.0:
                m = 0.0
            pos[i, 0] = pos[i, 0] + d[i, 0]
            pos[i, 1] = pos[i, 1] + d[i, 1]
            pos[i, 0] = pos[i, 0] + u[i, 0] * m
            pos[i, 1] = pos[i, 1] + u[i, 1] * m
        x = pos[i, 0]
        y = pos[i, 1]
        if not (0.0 <= x <= width and 0.0 <= y <= height):
            cells[i] = -1
            continue
        ix = min(int(x / s), g.nx - 1)
        iy = min(int(y / s), g.ny - 1)
        c = iy * g.nx + ix
        cells[i] = c if active[c] else -1
    return cells
