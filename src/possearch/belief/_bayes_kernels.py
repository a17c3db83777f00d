"""The Bayes threat map's kernels (SPEC §3): its formulas and its overloads of the generic
functions of :mod:`possearch.belief._kernels` (:class:`~possearch.belief._forms.BayesForm`).

:mod:`possearch.belief.bayes` holds the NumPy reference they are tested against.
"""

from __future__ import annotations

import math

import numpy as np

from possearch._jit import njit, overload, types
from possearch._splitmix import next_uniform
from possearch.belief._forms import BayesForm
from possearch.belief._kernels import (
    _field,
    _is,
    bound_gain,
    cell_gain,
    cell_presence,
    cell_update,
    chain_scan,
    chain_undo,
    exact_mode,
    gain_of_terms,
    reward_terms,
    seq_scan,
    seq_undo,
    tree_scan,
)
from possearch.world._geometry import buffers, gather
from possearch.world._tables import cell_probability, curve_value, hermite_basis, hermite_column


@njit(cache=True)
def binary_entropy(p):
    """``-p log2 p - (1-p) log2(1-p)`` in bits, ``0 log 0 = 0`` (eq. 1 summand)."""
    r = 0.0
    if p > 0.0:
        r -= p * math.log2(p)
    q = 1.0 - p
    if q > 0.0:
        r -= q * math.log2(q)
    return r


@njit(cache=True)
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


@njit(cache=True)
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


@njit(cache=True, inline="always")  # arrays cross this call: inline it
def bayes_detection(form, ta, tb, r):
    """The searcher's cell-level ``D~(r)`` (SPEC §2.4)."""
    d = curve_value(form.pd, ta, tb, r)
    if form.combined:
        d = cell_probability(d, form.fa)
    return d


@overload(reward_terms, inline="always")
def _reward_terms(form, ta, tb, tt, r):
    if not _is(form, BayesForm):
        return None
    if isinstance(_field(form, "table"), types.NoneType):

        def bayes_direct(form, ta, tb, tt, r):
            d = bayes_detection(form, ta, tb, r)
            return d, binary_entropy(d)

        return bayes_direct

    def bayes_table(form, ta, tb, tt, r):
        i, b0, b1, b2, b3 = hermite_basis(form.table.h, tt.shape[0], r)
        return hermite_column(tt, i, b0, b1, b2, b3, 0), hermite_column(tt, i, b0, b1, b2, b3, 2)

    return bayes_table


@overload(cell_gain, inline="always")
def _cell_gain(form, ta, tb, tt, state, c, r):
    if not _is(form, BayesForm):
        return None

    def bayes(form, ta, tb, tt, state, c, r):
        d, hd = reward_terms(form, ta, tb, tt, r)
        return bayes_gain(state[0, c], d, hd, form.fa, form.hf, form.zeta, form.exact)

    return bayes


@overload(cell_update, inline="always")
def _cell_update(form, ta, tb, tt, state, c, r, report):
    if not _is(form, BayesForm):
        return None

    def bayes(form, ta, tb, tt, state, c, r, report):
        p = state[0, c]
        pn, bad = bayes_posterior(p, report, bayes_detection(form, ta, tb, r), form.fa)
        state[0, c] = pn
        return binary_entropy(pn) - binary_entropy(p), bad, pn

    return bayes


@overload(cell_presence, inline="always")
def _cell_presence(form, state, c):
    if not _is(form, BayesForm):
        return None
    return lambda form, state, c: state[0, c]


@overload(gain_of_terms, inline="always")
def _gain_of_terms(form, state, c, t1, t2):
    if not _is(form, BayesForm):
        return None
    return lambda form, state, c, t1, t2: bayes_gain(state[0, c], t1, t2, form.fa, form.hf,
                                                     form.zeta, form.exact)  # fmt: skip


# -- look-ahead (SPEC §10.7): the exact joint reward of a sequence of scans ------------------
@njit(cache=True)
def xlog2x(p):
    return p * math.log2(p) if p > 0.0 else 0.0


@njit(cache=True)
def exact_scan(form, ta, tb, tt, state, w, level, apply):
    """Exact Bayes: the summed gain of the scan at ``level`` after the scans below it;
    ``apply`` records its outcomes for deeper levels."""
    f = form.fa
    total = 0.0
    cells, ranges, slot_of, count, wa, wb, hz, top = (
        w.cells,
        w.ranges,
        w.slot_of,
        w.seen,
        w.a,
        w.b,
        w.hz,
        w.top,
    )
    last = top.shape[0] - 1
    if apply:
        top[level] = top[last]
    for j in range(w.size[level]):
        c = cells[level, j]
        d, hd = reward_terms(form, ta, tb, tt, ranges[level, j])
        p = state[0, c]
        k = slot_of[c]
        s = 0 if k < 0 else count[k]
        h_old = 0.0 if k < 0 else hz[k, s]
        if apply and k < 0:
            k = top[last]
            top[last] += 1
            slot_of[c] = k
            w.slot_cell[k] = c
            count[k] = 0
            wa[k, 0] = 1.0
            wb[k, 0] = 1.0
            hz[k, 0] = 0.0
        n = 1 << s
        o = n - 1
        o2 = 2 * n - 1
        h_new = 0.0
        for i in range(n):
            ai = 1.0 if k < 0 else wa[k, o + i]
            bi = 1.0 if k < 0 else wb[k, o + i]
            a1 = ai * d
            b1 = bi * f
            a0 = ai * (1.0 - d)
            b0 = bi * (1.0 - f)
            h_new -= xlog2x(p * a1 + (1.0 - p) * b1) + xlog2x(p * a0 + (1.0 - p) * b0)
            if apply:
                wa[k, o2 + i] = a1
                wb[k, o2 + i] = b1
                wa[k, o2 + n + i] = a0
                wb[k, o2 + n + i] = b0
        if apply:
            hz[k, s + 1] = h_new
            count[k] = s + 1
        total += h_new - h_old - p * hd - (1.0 - p) * form.hf
    return total


@njit(cache=True)
def exact_undo(w, level):
    for j in range(w.size[level]):
        w.seen[w.slot_of[w.cells[level, j]]] -= 1
    last = w.top.shape[0] - 1
    for k in range(w.top[level], w.top[last]):
        w.slot_of[w.slot_cell[k]] = -1
    w.top[last] = w.top[level]


@overload(seq_scan)
def _seq_scan(form, ta, tb, tt, state, w, level, apply):
    if not _is(form, BayesForm):
        return None

    def bayes(form, ta, tb, tt, state, w, level, apply):
        if form.exact:
            return exact_scan(form, ta, tb, tt, state, w, level, apply)
        return chain_scan(form, ta, tb, tt, state, w, level, apply)

    return bayes


@overload(seq_undo)
def _seq_undo(form, state, w, level):
    if not _is(form, BayesForm):
        return None

    def bayes(form, state, w, level):
        if form.exact:
            exact_undo(w, level)
        else:
            chain_undo(state, w, level)

    return bayes


@overload(bound_gain, inline="always")
def _bound_gain(form, ta, tb, tt, state, c, r):
    if not _is(form, BayesForm):
        return None

    def bayes(form, ta, tb, tt, state, c, r):
        d, hd = reward_terms(form, ta, tb, tt, r)
        return bayes_gain(state[0, c], d, hd, form.fa, form.hf, form.zeta, True)

    return bayes


@overload(exact_mode)
def _exact_mode(form):
    if not _is(form, BayesForm):
        return None
    return lambda form: form.exact


# -- tree search (mcts, SPEC §10.7): one scan of a sampled descent -----------------------------
@njit(cache=True)
def sampled_scan(form, ta, tb, tt, state, w, level, rs):
    """Exact Bayes in the tree: the scan's expected gain on the state the sampled outcomes
    below it left, then an outcome per cell drawn from its predictive report probability
    ``q = D P + F (1 - P)`` and the state advanced by it (saved for the undo). Summed over
    the levels, the gains are an unbiased estimate of the sequence's joint reward (the chain
    rule of mutual information)."""
    total = 0.0
    cells, ranges, saved = w.cells, w.ranges, w.saved
    for j in range(w.size[level]):
        c = cells[level, j]
        r = ranges[level, j]
        total += cell_gain(form, ta, tb, tt, state, c, r)
        p = state[0, c]
        saved[level, 0, j] = p
        q = bayes_detection(form, ta, tb, r) * p + form.fa * (1.0 - p)
        cell_update(form, ta, tb, tt, state, c, r, next_uniform(rs) < q)
    return total


@overload(tree_scan)
def _tree_scan(form, ta, tb, tt, state, w, level, apply, rs):
    if not _is(form, BayesForm):
        return None

    def bayes(form, ta, tb, tt, state, w, level, apply, rs):
        if form.exact and apply:
            return sampled_scan(form, ta, tb, tt, state, w, level, rs)
        return chain_scan(form, ta, tb, tt, state, w, level, apply)

    return bayes


# -- the greedy choice without every reward (issue 37): bound first, exact where it matters ---
#: Bins of the tangent table of ``h`` (:func:`possearch.belief.bayes.entropy_tangents`).
TANGENT_BINS = 4096
#: Added to each tangent's intercept: the table's own rounding is below 1e-15.
TANGENT_SLACK = 1e-12


@njit(cache=True)
def tangent_entropy(tq, q):
    """An upper bound of ``h(q)`` without a logarithm: the tangent of ``h`` (concave, so above
    it everywhere) at the middle of ``q``'s bin; ``binary_entropy`` itself in the end bins
    and outside ``(0, 1)``, where a tangent is steep or ``h`` is extended."""
    n = tq.shape[0] - 1
    x = q * n
    if not (x >= 1.0 and x < n - 1):
        return binary_entropy(q)
    k = int(x)
    return tq[k, 0] + tq[k, 1] * q


@njit(cache=True)
def tangent_bounds(form, ta, tb, tt, tq, state, g, radius, alt, ex, ey, admissible):
    """An upper bound of :func:`~possearch.belief._kernels.pose_rewards_split`'s sum at each
    admissible end pose (``-inf`` elsewhere; ``inf`` where the state holds a NaN): the
    sensor's terms of every cell as that kernel reads them, ``h(q)`` replaced by
    :func:`tangent_entropy`, plus the rounding of both sums."""
    n = ex.shape[0]
    bound = np.full(n, -np.inf)
    cells, ranges = buffers(g, radius)
    t1 = np.empty(cells.shape[0])
    t2 = np.empty(cells.shape[0])
    f = form.fa
    hf = form.hf
    # the rounding of a sum of m terms is at most (m - 1) eps sum|terms| (Higham), each
    # term's own a few eps of it; |term| <= big (the table's lines on [0, 1], p, h(d), h(F))
    big = tq[0, 2] + 2.0 + hf
    eps = 2.220446049250313e-16
    for a in range(n):
        if not admissible[a]:
            continue
        m = gather(ex[a], ey[a], g, radius, alt, cells, ranges)
        for j in range(m):
            t1[j], t2[j] = reward_terms(form, ta, tb, tt, ranges[j])
        total = 0.0
        for j in range(m):
            p = state[0, cells[j]]
            q = t1[j] * p + f * (1.0 - p)
            total += tangent_entropy(tq, q) - p * t2[j] - (1.0 - p) * hf
        total += m * TANGENT_SLACK + 2.0 * (m + 4) * eps * m * big
        bound[a] = np.inf if total != total else total
    return bound


@njit(cache=True)
def contending_sums(form, ta, tb, tt, tq, state, g, radius, alt, ex, ey, admissible,
                    n_active, tie_tolerance):  # fmt: skip
    """:func:`~possearch.belief._kernels.pose_rewards_split` where SPEC §5's tie rule may
    choose: the summed gain of one scan at each end pose, exact (the same bits) at every pose
    the rule could pick, ``-inf`` at the others, 0 where not admissible.

    Exact mode with the reward table only. The :func:`tangent_bounds` of every pose (no
    logarithm), then the exact sums (the terms read again, the same bits), largest bound
    first, while a bound can still reach the tie band ``best - tie_tolerance |best|`` of
    the rewards (sums over ``n_active``, as :func:`~possearch.planning._kernels.choose`
    reads them). A pose left out has ``sum <= bound < band``: the rule would not pick it,
    and it is not the best.
    """
    n = ex.shape[0]
    out = np.zeros(n)
    bound = tangent_bounds(form, ta, tb, tt, tq, state, g, radius, alt, ex, ey, admissible)
    todo = admissible.copy()
    cells, ranges = buffers(g, radius)
    t1 = np.empty(cells.shape[0])
    t2 = np.empty(cells.shape[0])
    best = -np.inf  # the largest exact sum so far
    while True:
        a = -1
        for i in range(n):
            if todo[i] and (a < 0 or bound[i] > bound[a]):
                a = i
        if a < 0:
            break
        if best > -np.inf:
            r_best = best / n_active
            if bound[a] / n_active < r_best - tie_tolerance * abs(r_best):
                break  # and every other bound is below this one
        todo[a] = False
        m = gather(ex[a], ey[a], g, radius, alt, cells, ranges)
        for j in range(m):
            t1[j], t2[j] = reward_terms(form, ta, tb, tt, ranges[j])
        total = 0.0
        for j in range(m):
            total += gain_of_terms(form, state, cells[j], t1[j], t2[j])
        out[a] = total
        if total > best:
            best = total
    for i in range(n):
        if todo[i]:
            out[i] = -np.inf
    return out
