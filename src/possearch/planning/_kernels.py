"""Compiled planner choice: admissibility of end poses and the tie rule of SPEC §5."""

from __future__ import annotations

import numpy as np

from possearch._jit import njit
from possearch.world.airspace import action_clear, point_inside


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


@njit(cache=True)
def disk_clear(cx, cy, r, edges):
    """No zone meets the closed disk of radius ``r`` about ``(cx, cy)`` (its centre outside
    every zone and every edge further than ``r``): an orbit there, whose chords lie inside
    its circle, meets no zone."""
    if edges.shape[0] == 0:
        return True
    if point_inside(cx, cy, edges):
        return False
    for e in range(edges.shape[0]):
        x0, y0, x1, y1 = edges[e, 0], edges[e, 1], edges[e, 2], edges[e, 3]
        dx, dy = x1 - x0, y1 - y0
        n = dx * dx + dy * dy
        u = 0.0 if n == 0.0 else min(1.0, max(0.0, ((cx - x0) * dx + (cy - y0) * dy) / n))
        if np.hypot(x0 + u * dx - cx, y0 + u * dy - cy) <= r:
            return False
    return True


@njit(cache=True)
def orbit_inside(x, y, th, r_left, r_right, width, height, edges):
    """Whether a full turn at the largest left (radius ``r_left``) or right (``r_right``)
    turn rate from (x, y, th) stays inside the rectangle S (radius inf: no such turn) and
    clear of the no-fly zones' ``edges``."""
    s = np.sin(th)
    c = np.cos(th)
    for r, side in ((r_left, 1.0), (r_right, -1.0)):
        if r < np.inf:
            cx = x - side * r * s
            cy = y + side * r * c
            if cx - r >= 0.0 and cx + r <= width and cy - r >= 0.0 and cy + r <= height:
                if disk_clear(cx, cy, r, edges):
                    return True
    return False


@njit(cache=True)
def reachable(x, y, th, half, chord, depth, width, height, r_left, r_right, sub_half, sub_chord,
              n_sub, edges):  # fmt: skip
    """Whether some sequence of at most ``depth`` actions from (x, y, th), every end pose
    inside S and every polyline clear of the no-fly zones' ``edges`` (SPEC §11.3), reaches
    a pose whose largest-rate orbit stays inside S and clear of the zones (SPEC §10.7, with
    the orbit as the end condition that makes the rule invariant: README). Without a turn
    (both radii inf) it is SPEC's literal rule: ``depth`` actions inside S. ``half``,
    ``chord``: :meth:`possearch.world.motion.ActionSet.turn_constants`; ``sub_half``,
    ``sub_chord``, ``n_sub``: :attr:`possearch.world.airspace.Airspace.offsets`. Depth
    first, stops at the first success."""
    literal = r_left == np.inf and r_right == np.inf
    if not literal and orbit_inside(x, y, th, r_left, r_right, width, height, edges):
        return True
    if depth == 0:
        return literal
    zones = edges.shape[0] > 0
    for a in range(half.shape[0]):
        mid = th + half[a]
        nx = x + chord[a] * np.cos(mid)
        ny = y + chord[a] * np.sin(mid)
        if nx >= 0.0 and nx <= width and ny >= 0.0 and ny <= height:
            if zones and not action_clear(x, y, th, a, sub_half, sub_chord, n_sub, edges):
                continue
            if reachable(nx, ny, th + 2.0 * half[a], half, chord, depth - 1, width, height,
                         r_left, r_right, sub_half, sub_chord, n_sub, edges):  # fmt: skip
                return True
    return False


@njit(cache=True)
def reachable_mask(ex, ey, eth, admissible, half, chord, depth, width, height, r_left, r_right,
                   sub_half, sub_chord, n_sub, edges):  # fmt: skip
    """``admissible`` and :func:`reachable` from each end pose."""
    out = admissible.copy()
    for i in range(ex.shape[0]):
        if out[i]:
            out[i] = reachable(ex[i], ey[i], eth[i], half, chord, depth, width, height,
                               r_left, r_right, sub_half, sub_chord, n_sub, edges)  # fmt: skip
    return out
