"""Compiled production path of the beliefs: per-cell scalar kernels and shared drivers.

In the style of pynndescent: each concept has one small scalar function (a cell's gain,
a cell's update), and two shared drivers loop over cells and call them:

- :func:`pose_rewards` gathers the sensing area of each candidate end pose and sums
  :func:`cell_gain` over it (the reward of eq. 4 / eq. 17, times n_active);
- :func:`apply_scan` updates the cells of one sensing area with :func:`cell_update`
  (eqs. 2-3 / 10-13) and returns what the incremental summaries need.

A belief's parameters travel as a NamedTuple (:class:`BayesForm`, :class:`PossForm`);
``cell_gain`` and ``cell_update`` are resolved from its type when numba compiles the
driver, so a new belief adds a record and its overloads, not a copy of a driver, and the
drivers stay cacheable across processes. Records hold only scalars; the arrays travel
beside them as ``(ta, tb, tt)`` (the curve's one or two tables, then the reward table):
reading an array out of a record inside the loop over cells costs reference-count
updates per cell, measured 5x slower. Keep the overloads of the built-in beliefs in
this file: numba's cache checks only the file of the cached function.

The NumPy functions of :mod:`possearch.belief.bayes` and :mod:`possearch.belief.possibilistic`
are the readable reference these kernels are tested against.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np
from numba import njit, types
from numba.extending import overload

from possearch.world._geometry import buffers, gather
from possearch.world._tables import (
    Hermite,
    Linear,
    Mix,
    band_bounds,
    cell_probability,
    curve_value,
    hermite_basis,
    hermite_column,
)


class BayesForm(NamedTuple):
    """Bayes threat map (SPEC §3) as the kernels take it; arrays ``(ta, tb)`` of ``pd``.

    ``table``: Hermite nodes (array ``tt``) of the cell-level ``d(r)`` and ``h(d(r))`` for
    the reward (:func:`possearch.belief.bayes.reward_table`), or None to evaluate ``pd``.
    """

    pd: Hermite | Linear | Mix
    fa: float
    hf: float  # h(F)
    combined: bool
    zeta: float
    exact: bool
    table: Hermite | None


class PossForm(NamedTuple):
    """Possibilistic maps (SPEC §4) as the kernels take it; arrays ``(ta, tb)`` of ``band``.

    ``table``: the band's two curves on one Hermite node grid (array ``tt``, columns a, b),
    so the reward computes one interpolation basis for both, or None to evaluate ``band``.
    """

    band: Mix
    fa_lo: float
    fa_hi: float
    f1: float
    f0: float
    combined: bool
    zeta: float
    table: Hermite | None


# -- formulas, once ----------------------------------------------------------------------
@njit(cache=True, inline="always")
def binary_entropy(p):
    """``-p log2 p - (1-p) log2(1-p)`` in bits, ``0 log 0 = 0`` (eq. 1 summand)."""
    r = 0.0
    if p > 0.0:
        r -= p * math.log2(p)
    q = 1.0 - p
    if q > 0.0:
        r -= q * math.log2(q)
    return r


@njit(cache=True, inline="always")
def bayes_posterior(p, report, d, f):
    """Eqs. 2-3 for one cell; returns (posterior, impossible)."""
    if report:
        num = d * p
        den = num + f * (1.0 - p)
    else:
        num = (1.0 - d) * p
        den = num + (1.0 - f) * (1.0 - p)
    if den <= 0.0:
        return p, True
    return num / den, False


@njit(cache=True, inline="always")
def interval_possibilities(lo, hi):
    """Eqs. 8-9: possibilities of a report and of no report from ``[lo, hi]``."""
    m = max(1.0 - lo, hi)
    return hi / m, (1.0 - lo) / m


@njit(cache=True, inline="always")
def possibilistic_posterior(pi1, pi0, report, d1, d0, f1, f0):
    """Eqs. 10-13 for one cell; returns (Pi1', Pi0', impossible)."""
    if report:
        a1 = d1 * pi1
        a0 = f1 * pi0
    else:
        a1 = d0 * pi1
        a0 = f0 * pi0
    m = max(a1, a0)
    if m <= 0.0:
        return pi1, pi0, True
    return a1 / m, a0 / m, False


@njit(cache=True, inline="always")
def bayes_gain(p, d, hd, f, hf, zeta, exact):
    """Expected entropy decrease of one cell (eq. 4 summand), given ``d`` and ``h(d)``.

    Exact mode uses the mutual-information identity ``h(P) - E[h(P')] = I(X; Z) =
    h(q) - P h(D) - (1 - P) h(F)`` with ``q = D P + F (1 - P)``: the same number as the
    posterior form of the NumPy reference, with two logarithms and no division.
    """
    if exact:
        q = d * p + f * (1.0 - p)
        return binary_entropy(q) - p * hd - (1.0 - p) * hf
    pnew, _ = bayes_posterior(p, p > zeta, d, f)
    return binary_entropy(p) - binary_entropy(pnew)


@njit(cache=True, inline="always")
def possibilistic_gain(pi1, pi0, lo, hi, f1, f0, zeta):
    """Decrease of ``1 - |Pi1 - Pi0|`` under the hypothesised measurement (eq. 17 summand).

    With ``M = max(1 - lo, hi)``, ``D1 = hi/M`` and ``D0 = (1 - lo)/M``; scaling both
    factors of eqs. 10-13 by ``M`` leaves the normalised result unchanged, and after
    normalisation ``|Pi1' - Pi0'| = 1 - min/max`` of the two factors: one division.
    """
    m = max(1.0 - lo, hi)
    if (pi1 - pi0) > zeta:
        a1 = hi * pi1
        a0 = m * f1 * pi0
    else:
        a1 = (1.0 - lo) * pi1
        a0 = m * f0 * pi0
    top = max(a1, a0)
    if top <= 0.0:
        return 0.0
    return (1.0 - min(a1, a0) / top) - abs(pi1 - pi0)


# -- the cell-level sensor of each belief ----------------------------------------------------
@njit(cache=True, inline="always")
def bayes_detection(form, ta, tb, r):
    """The searcher's cell-level ``D~(r)`` (SPEC §2.4)."""
    d = curve_value(form.pd, ta, tb, r)
    if form.combined:
        d = cell_probability(d, form.fa)
    return d


@njit(cache=True, inline="always")
def band_detection(form, ta, tb, r):
    """The band's cell-level ``(D~_lo(r), D~_hi(r))`` (SPEC §2.4)."""
    lo, hi = band_bounds(form.band, ta, tb, r)
    if form.combined:
        lo = cell_probability(lo, form.fa_lo)
        hi = cell_probability(hi, form.fa_hi)
    return lo, hi


def reward_terms(form, ta, tb, tt, r):  # pragma: no cover - compiled overloads only
    """What a cell's gain needs from the sensor at range ``r`` (from a table if any)."""
    raise NotImplementedError


def _is(tp, cls) -> bool:
    return getattr(tp, "instance_class", None) is cls


def _field(tp, name: str):
    """The numba type of field ``name`` of a NamedTuple type."""
    return tp.types[tp.fields.index(name)]


@overload(reward_terms, inline="always")
def _reward_terms(form, ta, tb, tt, r):
    if not (_is(form, BayesForm) or _is(form, PossForm)):
        return None
    no_table = isinstance(_field(form, "table"), types.NoneType)
    if _is(form, BayesForm):
        if no_table:

            def bayes_direct(form, ta, tb, tt, r):
                d = bayes_detection(form, ta, tb, r)
                return d, binary_entropy(d)

            return bayes_direct

        def bayes_table(form, ta, tb, tt, r):
            i, b0, b1, b2, b3 = hermite_basis(form.table.h, tt.shape[0], r)
            return hermite_column(tt, i, b0, b1, b2, b3, 0), hermite_column(
                tt, i, b0, b1, b2, b3, 2
            )

        return bayes_table
    if _is(form, PossForm):
        if no_table:
            return lambda form, ta, tb, tt, r: band_detection(form, ta, tb, r)

        def band_table(form, ta, tb, tt, r):
            i, b0, b1, b2, b3 = hermite_basis(form.table.h, tt.shape[0], r)
            va = hermite_column(tt, i, b0, b1, b2, b3, 0)
            vb = hermite_column(tt, i, b0, b1, b2, b3, 2)
            lo = min(va, vb)
            hi = max(va, vb)
            if form.combined:
                lo = cell_probability(lo, form.fa_lo)
                hi = cell_probability(hi, form.fa_hi)
            return lo, hi

        return band_table
    return None


# -- per-cell kernels, dispatched on the belief's record --------------------------------------
def cell_gain(form, ta, tb, tt, state, c, r):  # pragma: no cover - compiled overloads only
    """Reward contribution of cell ``c`` at range ``r`` (belief state ``state``)."""
    raise NotImplementedError


def cell_update(form, ta, tb, tt, state, c, r, report):  # pragma: no cover - compiled only
    """Update cell ``c`` in place; return (change of its uncertainty, impossible, presence)."""
    raise NotImplementedError


@overload(cell_gain, inline="always")
def _cell_gain(form, ta, tb, tt, state, c, r):
    if _is(form, BayesForm):

        def bayes(form, ta, tb, tt, state, c, r):
            d, hd = reward_terms(form, ta, tb, tt, r)
            return bayes_gain(state[0, c], d, hd, form.fa, form.hf, form.zeta, form.exact)

        return bayes
    if _is(form, PossForm):

        def poss(form, ta, tb, tt, state, c, r):
            lo, hi = reward_terms(form, ta, tb, tt, r)
            return possibilistic_gain(state[0, c], state[1, c], lo, hi, form.f1, form.f0, form.zeta)

        return poss
    return None


@overload(cell_update, inline="always")
def _cell_update(form, ta, tb, tt, state, c, r, report):
    if _is(form, BayesForm):

        def bayes(form, ta, tb, tt, state, c, r, report):
            p = state[0, c]
            pn, bad = bayes_posterior(p, report, bayes_detection(form, ta, tb, r), form.fa)
            state[0, c] = pn
            return binary_entropy(pn) - binary_entropy(p), bad, pn

        return bayes
    if _is(form, PossForm):

        def poss(form, ta, tb, tt, state, c, r, report):
            lo, hi = band_detection(form, ta, tb, r)
            d1, d0 = interval_possibilities(lo, hi)
            pi1 = state[0, c]
            pi0 = state[1, c]
            n1, n0, bad = possibilistic_posterior(pi1, pi0, report, d1, d0, form.f1, form.f0)
            state[0, c] = n1
            state[1, c] = n0
            return abs(pi1 - pi0) - abs(n1 - n0), bad, n1 - n0

        return poss
    return None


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
