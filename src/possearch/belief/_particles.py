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
from possearch.world._tables import band_bounds, curve_value

#: ``member_detections``'s ``totals`` when they are not asked for
NO_TOTALS = np.zeros(0)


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
def pose_box(xs, ys, live, radius):
    """The box ``(x0, x1, y0, y1)`` of every point within ``radius`` of a live pose: a
    particle outside it is seen by none of them."""
    return (xs[live].min() - radius, xs[live].max() + radius, ys[live].min() - radius,
            ys[live].max() + radius)  # fmt: skip


@njit(cache=True)
def scan_misses(miss, w, pos, cells, x, y, g, radius, alt, form, ta, tb):
    """``miss_i *= 1 - D(r_i)`` for each particle a scan from ``(x, y)`` sees (a sequence's
    reward: the mass detected at least once is ``sum_i w_i (1 - miss_i)``)."""
    n = w.shape[0]
    r2 = radius * radius
    for i in range(n):
        dx = pos[i, 0] - x
        dy = pos[i, 1] - y
        if dx * dx + dy * dy > r2 or w[i] == 0.0:
            continue  # beyond the range: D = 0 whatever the cell
        c = cells[i]
        if c < 0:
            continue
        r = seen_range(pos[i, 0], pos[i, 1], c, x, y, g, radius, alt)
        if r < 0.0 or r > radius:
            continue
        miss[i] *= 1.0 - curve_value(form, ta, tb, r)


@njit(cache=True)
def update_possibility(pi, pos, cells, reported, x, y, g, radius, alt, form, ta, tb, f_lo,
                       f_hi, combined):  # fmt: skip
    """SPEC §12.4's update before the normalisation: each seen particle's possibility times
    the largest, over the band and the false-alarm interval, of the cell-level likelihood
    ratio of what the scan saw: a report ``D~_hi / F_lo`` (``D~ = D + F (1 - D)``, largest at
    the lowest F), no report ``1 - D_lo`` (combined; the paper's model: ``(1 - D_lo) / (1 -
    F_hi)``). ``form`` is the band's :class:`~possearch.world._tables.Mix`."""
    n = pi.shape[0]
    for i in range(n):
        c = cells[i]
        if c < 0 or pi[i] == 0.0:
            continue
        r = seen_range(pos[i, 0], pos[i, 1], c, x, y, g, radius, alt)
        if r < 0.0:
            continue
        d_lo, d_hi = band_bounds(form, ta, tb, r) if r <= radius else (0.0, 0.0)
        if reported[c]:
            dt = d_hi + f_lo * (1.0 - d_hi) if combined else d_hi
            pi[i] *= dt / f_lo
        elif combined:
            pi[i] *= 1.0 - d_lo
        else:
            pi[i] *= (1.0 - d_lo) / (1.0 - f_hi)


@njit(cache=True)
def member_sums(w, member, n_members):
    """Per member the sum of its weights, in index order (``np.bincount(member, w)`` to the
    last bit, a quarter of its time)."""
    out = np.zeros(n_members)
    for i in range(w.shape[0]):
        out[member[i]] += w[i]
    return out


@njit(cache=True)
def member_detections(pi, pos, cells, member, n_members, xs, ys, admissible, g, radius, alt,
                      form, ta, tb, totals):  # fmt: skip
    """Per pose and member: ``sum_i pi_i D(r_i)`` over the member's particles the scan sees,
    shape ``(n_poses, n_members)``: ``possibilistic-drift``'s sums with the band's lower
    curve, and with one member (all ``member`` 0) and the weights the expected number of
    detections of the scan of ``bayes-drift`` (SPEC §12.5's myopic rule of search theory).

    ``totals`` (length ``n_members``, or 0: not asked) receives each member's total ``pi``
    over all its particles, in index order from 0 (``np.bincount``'s bits), in the same
    pass; the members' particles must then be contiguous (a bank's are).

    Particles outside, in a located object (weight 0) or farther than ``radius`` from every
    pose are skipped once; for the others the poses are the inner loop (the particle's cell
    centre computed once). A particle farther than ``radius`` from a pose has D = 0 there
    whatever its cell."""
    m = xs.shape[0]
    out = np.zeros((m, n_members))
    n = pi.shape[0]
    r2 = radius * radius
    alt2 = alt * alt
    s = g.cell_m
    live = np.flatnonzero(admissible)
    tally = totals.shape[0] > 0
    if live.size == 0:
        if tally:
            totals[:] = member_sums(pi, member, n_members)
        return out
    x0, x1, y0, y1 = pose_box(xs, ys, live, radius)
    n_live = live.size
    lx = xs[live]  # the live poses, contiguous
    ly = ys[live]
    acc = np.zeros((n_live, n_members))
    # within sure2 of a pose (slant, squared) a particle's cell centre is in the sensing
    # area whatever the cell: its horizontal distance is at most the particle's plus half a
    # cell's diagonal (with a margin far above rounding); the cell test is skipped there
    inner = math.sqrt(max(r2 - alt2, 0.0)) - 0.5 * math.sqrt(2.0) * s * (1.0 + 1e-6)
    sure2 = inner * inner + alt2 if inner > 0.0 else -1.0
    run = -1  # the member whose contiguous run is being summed
    total = 0.0
    for i in range(n):
        px = pos[i, 0]
        py = pos[i, 1]
        c = cells[i]
        wi = pi[i]
        if tally:
            if member[i] != run:
                if run >= 0:
                    totals[run] = total
                run = member[i]
                total = 0.0
            total += wi
        if c < 0 or wi == 0.0 or px < x0 or px > x1 or py < y0 or py > y1:
            continue
        cx = (c % g.nx + 0.5) * s
        cy = (c // g.nx + 0.5) * s
        k = member[i]
        for j in range(n_live):
            dx = px - lx[j]
            dy = py - ly[j]
            d2 = dx * dx + dy * dy + alt2
            if d2 > r2:
                continue
            if d2 > sure2:
                ex = cx - lx[j]
                ey = cy - ly[j]
                if ex * ex + ey * ey + alt2 > r2:
                    continue
            acc[j, k] += wi * curve_value(form, ta, tb, math.sqrt(d2))
    if tally and run >= 0:
        totals[run] = total
    for j in range(n_live):
        for k in range(n_members):
            out[live[j], k] = acc[j, k]
    return out


@njit(cache=True)
def cell_possibilities(pi, cells, n_cells):
    """``(Pi1, c, pi0_c)``: per cell the largest ``pi`` of its particles; the cell ``c`` of the
    largest ``pi`` (-1: none) and the largest ``pi`` outside ``c`` (SPEC §12.4's maps)."""
    pi1 = np.zeros(n_cells)
    best = -1.0
    c = -1
    for i in range(pi.shape[0]):
        k = cells[i]
        v = pi[i]
        if k < 0 or v <= 0.0:
            continue
        if v > pi1[k]:
            pi1[k] = v
        if v > best:
            best = v
            c = k
    second = 0.0
    for i in range(pi.shape[0]):
        k = cells[i]
        if k >= 0 and k != c and pi[i] > second:
            second = pi[i]
    return pi1, c, second
