"""The compiled production path of the map beliefs: the generic per-cell functions and the
drivers that loop over cells and call them (SPEC §3, §4, §10.7, §10.8).

In the style of pynndescent: each concept has one small scalar function (a cell's gain,
a cell's update), and shared drivers loop over cells and call them:

- :func:`pose_rewards` gathers the sensing area of each candidate end pose and sums
  :func:`cell_gain` over it (the reward of eq. 4 / eq. 17, times n_active);
  :func:`pose_rewards_split` does the same in two passes for the records whose gain reads
  :func:`reward_terms`;
- :func:`apply_scan` updates the cells of one sensing area with :func:`cell_update`
  (eqs. 2-3 / 10-13) and returns what the incremental summaries need;
- :func:`chain_scan` / :func:`chain_undo`: one scan of a look-ahead's sequence under the
  hypothesised report, the default :func:`seq_scan` and :func:`tree_scan` of every record.

A belief's parameters travel as a NamedTuple (:mod:`possearch.belief._forms`); the generic
functions are resolved from its type when numba compiles a driver, so a new belief adds a
record and its overloads, not a copy of a driver. One kernel file per family holds each
built-in belief's formulas and overloads: :mod:`~possearch.belief._bayes_kernels`,
:mod:`~possearch.belief._poss_kernels`, :mod:`~possearch.belief._profile_kernels`
(each imported by its belief's module, which registers its overloads before a driver is
compiled for its record; numba's cache is stamped by every kernel file,
:mod:`possearch._jit`). Records hold only scalars; the arrays travel beside them as
``(ta, tb, tt)`` (the curve's one or two tables, then the reward table): reading an array
out of a record inside the loop over cells costs reference-count updates per cell, measured
5x slower.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

from possearch._jit import njit, overload
from possearch.belief._forms import BayesForm, PossForm, ProfileForm  # noqa: F401 - their 0.3 home
from possearch.world._geometry import box, buffers, gather


def reward_terms(form, ta, tb, tt, r):  # pragma: no cover - compiled overloads only
    """What a cell's gain needs from the sensor at range ``r`` (from a table if any)."""
    raise NotImplementedError


def _is(tp, cls) -> bool:
    return getattr(tp, "instance_class", None) is cls


def _field(tp, name: str):
    """The numba type of field ``name`` of a NamedTuple type."""
    return tp.types[tp.fields.index(name)]


def cell_gain(form, ta, tb, tt, state, c, r):  # pragma: no cover - compiled overloads only
    """Reward contribution of cell ``c`` at range ``r`` (belief state ``state``)."""
    raise NotImplementedError


def cell_update(form, ta, tb, tt, state, c, r, report):  # pragma: no cover - compiled only
    """Update cell ``c`` in place; return (change of its uncertainty, impossible, presence)."""
    raise NotImplementedError


def cell_presence(form, state, c):  # pragma: no cover - compiled overloads only
    """Lower probability of presence of cell ``c`` (the hypothesis rule compares it with zeta)."""
    raise NotImplementedError


# -- shared drivers -----------------------------------------------------------------------------
@njit(cache=True)
def pose_rewards(form, ta, tb, tt, state, g, radius, alt, ex, ey, admissible):
    """Summed gains of a single scan at each end pose ``(ex[a], ey[a])``; 0 where not
    admissible (divide by n_active for the reward)."""
    n = ex.shape[0]
    out = np.zeros(n)
    cells, ranges = buffers(g, radius)
    for a in range(n):
        if not admissible[a]:
            continue
        m = gather(ex[a], ey[a], g, radius, alt, cells, ranges)
        total = 0.0
        for j in range(m):
            total += cell_gain(form, ta, tb, tt, state, cells[j], ranges[j])
        out[a] = total
    return out


def gain_of_terms(form, state, c, t1, t2):  # pragma: no cover - compiled overloads only
    """:func:`cell_gain` of cell ``c`` given its :func:`reward_terms` ``(t1, t2)``."""
    raise NotImplementedError


@njit(cache=True)
def pose_rewards_split(form, ta, tb, tt, state, g, radius, alt, ex, ey, admissible):
    """:func:`pose_rewards` for the beliefs whose gain reads :func:`reward_terms` (Bayes and
    the paper's possibilistic maps): per pose, the sensor's terms of every cell in one pass,
    then the gains in a second, in the same order (the same sums to the last bit; the
    table reads and the gain's branches in one loop ran about 1.2x slower)."""
    n = ex.shape[0]
    out = np.zeros(n)
    cells, ranges = buffers(g, radius)
    t1 = np.empty(cells.shape[0])
    t2 = np.empty(cells.shape[0])
    for a in range(n):
        if not admissible[a]:
            continue
        m = gather(ex[a], ey[a], g, radius, alt, cells, ranges)
        for j in range(m):
            t1[j], t2[j] = reward_terms(form, ta, tb, tt, ranges[j])
        total = 0.0
        for j in range(m):
            total += gain_of_terms(form, state, cells[j], t1[j], t2[j])
        out[a] = total
    return out


@njit(cache=True)
def mark_reports(cells, report_cells):
    """True where ``cells[j]`` is in ``report_cells`` (both sorted, distinct): a merge."""
    out = np.zeros(cells.shape[0], dtype=np.bool_)
    j = 0
    for i in range(cells.shape[0]):
        while j < report_cells.shape[0] and report_cells[j] < cells[i]:
            j += 1
        if j < report_cells.shape[0] and report_cells[j] == cells[i]:
            out[i] = True
    return out


@njit(cache=True)
def apply_scan(form, ta, tb, tt, state, est, cells, ranges, reported, tau):
    """Update the cells of one sensing area in place.

    Returns (change of the uncertainty sum, impossible count, flipped cells, their new
    estimate flags ``presence > tau``); ``est`` is updated in place.
    """
    n = cells.shape[0]
    du = 0.0
    imp = 0
    flipped = np.empty(n, dtype=np.int64)
    now = np.empty(n, dtype=np.bool_)
    nf = 0
    for j in range(n):
        c = cells[j]
        d, bad, presence = cell_update(form, ta, tb, tt, state, c, ranges[j], reported[j])
        du += d
        if bad:
            imp += 1
        e = presence > tau
        if e != est[c]:
            est[c] = e
            flipped[nf] = c
            now[nf] = e
            nf += 1
    return du, imp, flipped[:nf], now[:nf]


@njit(cache=True)
def apply_report_cells(form, ta, tb, tt, state, est, cells, ranges, report_cells, tau):
    """:func:`apply_scan` with the measurement set as sorted reporting cells (one call)."""
    reported = mark_reports(cells, report_cells)
    return apply_scan(form, ta, tb, tt, state, est, cells, ranges, reported, tau)


# -- look-ahead (SPEC §10.7) ------------------------------------------------------------------
# One depth-first driver scores every sequence of actions; per belief, one scan of a sequence
# is either the hypothesis chain (the state advanced in place by the hypothesised report and
# restored on the way back: possibilistic, profile, Bayes with the one-outcome reward) or, for
# Bayes with the exact reward, the joint outcomes of each cell's scans so far: ``A`` and ``B``
# hold the likelihood of every outcome string under presence and absence (level s, the cell's
# s-th scan, at offsets ``2**s - 1 .. 2**(s+1) - 2``), ``HZ`` the entropy of the outcome
# string, and a scan's gain is the increase of the mutual information
# ``I(X; Z_1..s) = H(Z_1..s) - P sum_k h(D_k) - (1 - P) s h(F)``.
class SequenceWork(NamedTuple):
    """Scratch of one decision (allocated once per call of :func:`sequence_scores`)."""

    cells: np.ndarray  # (depth, K) sensing area of the scan at each level
    ranges: np.ndarray
    size: np.ndarray  # (depth,) its number of cells
    saved: np.ndarray  # (depth, rows, K) the chain's state before each level's scan
    slot_of: np.ndarray  # (n_cells,) exact Bayes: the cell's slot or -1
    slot_cell: np.ndarray
    seen: np.ndarray  # (slots,) scans of the cell so far
    a: np.ndarray  # (slots, 2**depth - 1)
    b: np.ndarray
    hz: np.ndarray  # (slots, depth + 1)
    top: np.ndarray  # (depth + 1,) slots in use before each level, then now
    mark: np.ndarray  # (n_cells,) scratch of the box bound


@njit(cache=True)
def chain_scan(form, ta, tb, tt, state, w, level, apply):
    """Hypothesis chain: the summed gain of the scan at ``level`` on the state the scans
    below it left; ``apply`` advances the state by the hypothesised report (and saves it)."""
    total = 0.0
    rows = state.shape[0]
    cells, ranges, saved = w.cells, w.ranges, w.saved
    for j in range(w.size[level]):
        c = cells[level, j]
        r = ranges[level, j]
        total += cell_gain(form, ta, tb, tt, state, c, r)
        if apply:
            for v in range(rows):
                saved[level, v, j] = state[v, c]
            report = cell_presence(form, state, c) > form.zeta
            cell_update(form, ta, tb, tt, state, c, r, report)
    return total


@njit(cache=True)
def chain_undo(state, w, level):
    for j in range(w.size[level]):
        c = w.cells[level, j]
        for v in range(state.shape[0]):
            state[v, c] = w.saved[level, v, j]


def seq_scan(form, ta, tb, tt, state, w, level, apply):  # pragma: no cover - compiled only
    raise NotImplementedError


def seq_undo(form, state, w, level):  # pragma: no cover - compiled only
    raise NotImplementedError


def exact_bound(form, ta, tb, tt, state, g, radius, alt, x, y, reach):  # pragma: no cover
    raise NotImplementedError


def exact_mode(form):  # pragma: no cover - compiled overloads only
    raise NotImplementedError


def tree_scan(form, ta, tb, tt, state, w, level, apply, rs):  # pragma: no cover - compiled only
    raise NotImplementedError


# -- the defaults of every record without its own (the paper's maps, profiles, one from
# outside): the hypothesis chain on its cell_gain / cell_update / cell_presence --------------
@overload(seq_scan)
def _seq_scan(form, ta, tb, tt, state, w, level, apply):
    if _is(form, BayesForm):
        return None  # its own, in _bayes_kernels
    return lambda form, ta, tb, tt, state, w, level, apply: chain_scan(
        form, ta, tb, tt, state, w, level, apply
    )


@overload(seq_undo)
def _seq_undo(form, state, w, level):
    if _is(form, BayesForm):
        return None
    return lambda form, state, w, level: chain_undo(state, w, level)


@overload(tree_scan)
def _tree_scan(form, ta, tb, tt, state, w, level, apply, rs):
    if _is(form, BayesForm):
        return None
    return lambda form, ta, tb, tt, state, w, level, apply, rs: chain_scan(
        form, ta, tb, tt, state, w, level, apply
    )


def bound_gain(form, ta, tb, tt, state, c, r):  # pragma: no cover - compiled overloads only
    """What :func:`exact_bound` counts for cell ``c`` seen at range ``r``: the record's
    :func:`cell_gain` (Bayes: its exact gain, whatever its reward mode)."""
    raise NotImplementedError


@overload(bound_gain, inline="always")
def _bound_gain(form, ta, tb, tt, state, c, r):
    if _is(form, BayesForm):
        return None  # its own, in _bayes_kernels
    return lambda form, ta, tb, tt, state, c, r: cell_gain(form, ta, tb, tt, state, c, r)


@overload(exact_bound)
def _exact_bound(form, ta, tb, tt, state, g, radius, alt, x, y, reach):
    """The most one scan from anywhere within ``reach`` (horizontal) of ``(x, y)`` can
    bring: every cell it may see, at the least range it may see it from, on the map before
    the sequence (:func:`bound_gain` per cell). Valid when the sequence's reward is
    submodular in the scans and a cell's gain falls with range (the ``submodular`` and
    ``range_bound`` capabilities: Bayes' joint information, whose scans are independent
    given the cell, and whose farther channel is a garbling of the nearer: Blackwell);
    planners use it only then."""

    def bound(form, ta, tb, tt, state, g, radius, alt, x, y, reach):
        ix0, iy0, sx, sy = box(x, y, g, radius + reach)
        s = g.cell_m
        total = 0.0
        for oy in range(sy):
            iy = iy0 + oy
            dy = (iy + 0.5) * s - y
            for ox in range(sx):
                ix = ix0 + ox
                c = iy * g.nx + ix
                if not g.active[c]:
                    continue
                dx = (ix + 0.5) * s - x
                dh = max(0.0, math.sqrt(dx * dx + dy * dy) - reach)
                r = math.sqrt(dh * dh + alt * alt)
                if r <= radius:
                    total += bound_gain(form, ta, tb, tt, state, c, r)
        return total

    return bound


@overload(exact_mode)
def _exact_mode(form):
    if _is(form, BayesForm):
        return None
    return lambda form: False
