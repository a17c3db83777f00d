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

from possearch._jit import njit, overload, types
from possearch._splitmix import next_uniform
from possearch.world._geometry import box, buffers, gather
from possearch.world._tables import (
    Cubic,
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

    pd: Hermite | Linear | Cubic | Mix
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
    checking: bool = False  # the checking reward (docs/robust.md) instead of eq. 17


class ProfileForm(NamedTuple):
    """Profile-likelihood maps (SPEC §10.8) as the kernels take it.

    Band positions ``t_j`` (j < n_t) times false-alarm values ``F_f`` (f < n_f; one when F
    is precise); state rows ``L1[j n_f + f]``, ``L0[f]``, with ``shared`` the rows ``M[j n_f +
    f]`` (the cell's own term ``max(L1, L0)`` of the evidence S at the last refresh, SPEC
    §10.8), then ``Pi1``, ``Pi0``. ``coupling`` (shared only; empty otherwise) holds that
    refresh's ``S``: the finite sums ``S[k]``, the count of cells whose term is -inf at each k,
    then the total of those counts (0: no term is -inf, the common case); a cell's other-cell
    evidence ``W = S - M`` is computed from the two (:func:`shared_evidence`)
    exactly as the refresh would have stored it, so a cell never observed needs no row
    written. The array is the belief's own (copied with it), the one mutable field.
    The per-scan log-likelihoods come from one of (at most one table is set; its array is
    ``tt``): ``loglik``, Hermite nodes of ``log q_j`` and ``log(1 - q_j)`` for every member
    (columns 4j, 4j + 2; precise F); ``members``, the parameters family's eq. 18 curves
    (columns 2j); ``pair``, the band's two eq. 18 curves; or the band's tables ``(ta, tb)``.
    """

    band: Mix
    loglik: Hermite | None
    members: Hermite | None
    pair: Hermite | None
    n_t: int
    n_f: int
    fa_lo: float
    fa_hi: float
    combined: bool
    zeta: float
    checking: bool
    shared: bool
    coupling: np.ndarray


# -- formulas, once ----------------------------------------------------------------------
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
def interval_possibilities(lo, hi):
    """Eqs. 8-9: possibilities of a report and of no report from ``[lo, hi]``."""
    m = max(1.0 - lo, hi)
    return hi / m, (1.0 - lo) / m


@njit(cache=True)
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


@njit(cache=True)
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


@njit(cache=True)
def checking_gain(n, m1, n1, m0, n0):
    """The checking reward of one cell (docs/robust.md): the change of the presence degree
    ``N = Pi1 - Pi0`` under each outcome, weighted by the outcome's possibility ``m_z``
    normalised over both: ``(m1 |N1 - N| + m0 |N0 - N|) / (m1 + m0)``."""
    total = m1 + m0
    if total <= 0.0:
        return 0.0
    return (m1 * abs(n1 - n) + m0 * abs(n0 - n)) / total


@njit(cache=True)
def possibilistic_checking(pi1, pi0, lo, hi, f1, f0):
    """:func:`checking_gain` of the paper's maps: ``m_z`` is the normaliser of eqs. 10-13,
    the possibility of outcome z."""
    d1, d0 = interval_possibilities(lo, hi)
    a1 = d1 * pi1
    a0 = f1 * pi0
    m1 = max(a1, a0)
    b1 = d0 * pi1
    b0 = f0 * pi0
    m0 = max(b1, b0)
    n1 = 0.0
    if m1 > 0.0:
        n1 = (a1 - a0) / m1
    n0 = 0.0
    if m0 > 0.0:
        n0 = (b1 - b0) / m0
    return checking_gain(pi1 - pi0, m1, n1, m0, n0)


@njit(cache=True)  # not numba-inlined: nested in inlined overloads it trips numba's IR
def log_likelihood(q, report):  # checks; LLVM inlines it all the same
    """``log q`` for a report, ``log(1 - q)`` for a miss; -inf where impossible."""
    out = -math.inf
    if report:
        if q > 0.0:
            out = math.log(q)
    elif q < 1.0:
        out = math.log1p(-q)
    return out


@njit(cache=True)
def cell_loglik(d, fa, combined, report):
    """:func:`log_likelihood` of the cell-level ``q = D + F (1 - D)`` (or ``D``, SPEC §2.4)."""
    q = d
    if combined:
        q = cell_probability(d, fa)
    return log_likelihood(q, report)


@njit(cache=True)
def possibilities_of_logs(a1, a0):
    """``(Pi1, Pi0)`` from the log-possibilities of presence and absence (max is 1)."""
    top = max(a1, a0)
    if top == -math.inf:
        return 1.0, 1.0  # both impossible: never stored (the update keeps the prior)
    return math.exp(a1 - top), math.exp(a0 - top)


@njit(cache=True)
def profile_fa(form, f):
    """The false-alarm value ``F_f`` of the profile's grid."""
    if form.n_f == 1:
        return form.fa_lo
    return form.fa_lo + f * (form.fa_hi - form.fa_lo) / (form.n_f - 1)


def member_basis(form, ta, tb, tt, r):  # pragma: no cover - compiled overloads only
    """What every member's log-likelihood at range ``r`` needs: ``(lo, hi, i, b0..b3)``."""
    raise NotImplementedError


def member_loglik(form, tt, basis, j, fa, report):  # pragma: no cover - compiled only
    """The log-likelihood of a report (or a miss) under member j with false alarms ``fa``."""
    raise NotImplementedError


def _none(form, name: str) -> bool:
    return isinstance(_field(form, name), types.NoneType)


@overload(member_basis, inline="always")
def _member_basis(form, ta, tb, tt, r):
    if not _is(form, ProfileForm):
        return None
    for name in ("loglik", "members", "pair"):
        if not _none(form, name):
            if name == "pair":

                def pair(form, ta, tb, tt, r):
                    i, b0, b1, b2, b3 = hermite_basis(form.pair.h, tt.shape[0], r)
                    va = hermite_column(tt, i, b0, b1, b2, b3, 0)
                    vb = hermite_column(tt, i, b0, b1, b2, b3, 2)
                    return min(va, vb), max(va, vb), i, b0, b1, b2, b3

                return pair
            if name == "loglik":

                def loglik(form, ta, tb, tt, r):
                    i, b0, b1, b2, b3 = hermite_basis(form.loglik.h, tt.shape[0], r)
                    return 0.0, 0.0, i, b0, b1, b2, b3

                return loglik

            def members(form, ta, tb, tt, r):
                i, b0, b1, b2, b3 = hermite_basis(form.members.h, tt.shape[0], r)
                return 0.0, 0.0, i, b0, b1, b2, b3

            return members

    def band(form, ta, tb, tt, r):
        lo, hi = band_bounds(form.band, ta, tb, r)
        return lo, hi, 0, 0.0, 0.0, 0.0, 0.0

    return band


@overload(member_loglik, inline="always")
def _member_loglik(form, tt, basis, j, fa, report):
    if not _is(form, ProfileForm):
        return None
    if not _none(form, "loglik"):

        def table(form, tt, basis, j, fa, report):
            col = 4 * j + 2 - 2 * report
            return hermite_column(tt, basis[2], basis[3], basis[4], basis[5], basis[6], col)

        return table
    if not _none(form, "members"):

        def parameters(form, tt, basis, j, fa, report):
            d = hermite_column(tt, basis[2], basis[3], basis[4], basis[5], basis[6], 2 * j)
            return cell_loglik(d, fa, form.combined, report)

        return parameters

    def mixture(form, tt, basis, j, fa, report):
        d = basis[0] + (j / (form.n_t - 1)) * (basis[1] - basis[0])
        return cell_loglik(d, fa, form.combined, report)

    return mixture


@njit(cache=True, inline="always")  # arrays cross this call: inline it
def shared_evidence(form, state, c, k):
    """``W(c, k) = S(k) - M(c, k)``: the other cells' evidence on position ``k`` at the last
    :func:`shared_refresh` (-inf where another cell's term is -inf)."""
    nk = form.n_t * form.n_f
    m = state[nk + form.n_f + k, c]
    if form.coupling[2 * nk] == 0.0:  # no term is -inf: m neither
        return form.coupling[k] - m
    others_inf = form.coupling[nk + k]
    if m == -math.inf:
        others_inf -= 1.0
        m = 0.0
    if others_inf > 0.0:
        return -math.inf
    return form.coupling[k] - m


@njit(cache=True, inline="always")  # arrays cross this call: inline it
def profile_logs(form, ta, tb, tt, state, c, r, report, write):
    """Log-possibilities of presence and absence of cell ``c`` before and after an outcome.

    Returns ``(A1, A0, A1', A0')``: ``A1 = max_k (W_k + L1_k)``, ``A0 = max_k (W_k + L0_f)``
    (W = 0 unless shared), primed after adding the outcome's log-likelihoods; with
    ``write`` the new ``L1``, ``L0`` are stored (the caller reverts an impossible one).
    """
    nk = form.n_t * form.n_f
    basis = member_basis(form, ta, tb, tt, r)
    a1 = -math.inf
    a0 = -math.inf
    n1 = -math.inf
    n0 = -math.inf
    for f in range(form.n_f):
        fa = profile_fa(form, f)
        l0 = state[nk + f, c]
        new0 = l0 + log_likelihood(fa, report)
        if write:
            state[nk + f, c] = new0
        for j in range(form.n_t):
            k = j * form.n_f + f
            l1 = state[k, c]
            new1 = l1 + member_loglik(form, tt, basis, j, fa, report)
            if write:
                state[k, c] = new1
            w = 0.0
            if form.shared:
                w = shared_evidence(form, state, c, k)
            a1 = max(a1, w + l1)
            a0 = max(a0, w + l0)
            n1 = max(n1, w + new1)
            n0 = max(n0, w + new0)
    return a1, a0, n1, n0


@njit(cache=True, inline="always")  # arrays cross this call: inline it
def profile_gain(form, ta, tb, tt, state, c, r):
    """Eq. 17 (hypothesised report) or the checking reward of one profile cell."""
    rows = state.shape[0]
    pi1 = state[rows - 2, c]
    pi0 = state[rows - 1, c]
    if not form.checking:
        _, _, n1, n0 = profile_logs(form, ta, tb, tt, state, c, r, (pi1 - pi0) > form.zeta, False)
        if max(n1, n0) == -math.inf:
            return 0.0
        p1, p0 = possibilities_of_logs(n1, n0)
        return abs(p1 - p0) - abs(pi1 - pi0)
    a1, a0, r1, r0 = profile_logs(form, ta, tb, tt, state, c, r, True, False)
    _, _, s1, s0 = profile_logs(form, ta, tb, tt, state, c, r, False, False)
    top = max(a1, a0)
    m1 = 0.0
    if max(r1, r0) > -math.inf:
        m1 = math.exp(max(r1, r0) - top)
    m0 = 0.0
    if max(s1, s0) > -math.inf:
        m0 = math.exp(max(s1, s0) - top)
    p1, p0 = possibilities_of_logs(r1, r0)
    q1, q0 = possibilities_of_logs(s1, s0)
    return checking_gain(pi1 - pi0, m1, p1 - p0, m0, q1 - q0)


# -- the cell-level sensor of each belief ----------------------------------------------------
@njit(cache=True, inline="always")  # arrays cross this call: inline it
def bayes_detection(form, ta, tb, r):
    """The searcher's cell-level ``D~(r)`` (SPEC §2.4)."""
    d = curve_value(form.pd, ta, tb, r)
    if form.combined:
        d = cell_probability(d, form.fa)
    return d


@njit(cache=True, inline="always")  # arrays cross this call: inline it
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
            if form.checking:
                return possibilistic_checking(state[0, c], state[1, c], lo, hi, form.f1, form.f0)
            return possibilistic_gain(state[0, c], state[1, c], lo, hi, form.f1, form.f0, form.zeta)

        return poss
    if _is(form, ProfileForm):
        return lambda form, ta, tb, tt, state, c, r: profile_gain(form, ta, tb, tt, state, c, r)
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
    if _is(form, ProfileForm):

        def profile(form, ta, tb, tt, state, c, r, report):
            rows = state.shape[0]
            pi1 = state[rows - 2, c]
            pi0 = state[rows - 1, c]
            _, _, n1, n0 = profile_logs(form, ta, tb, tt, state, c, r, report, False)
            if max(n1, n0) == -math.inf:
                return 0.0, True, pi1 - pi0  # impossible under every curve: prior kept
            profile_logs(form, ta, tb, tt, state, c, r, report, True)
            p1, p0 = possibilities_of_logs(n1, n0)
            state[rows - 2, c] = p1
            state[rows - 1, c] = p0
            return abs(pi1 - pi0) - abs(p1 - p0), False, p1 - p0

        return profile
    return None


def cell_presence(form, state, c):  # pragma: no cover - compiled overloads only
    """Lower probability of presence of cell ``c`` (the hypothesis rule compares it with zeta)."""
    raise NotImplementedError


@overload(cell_presence, inline="always")
def _cell_presence(form, state, c):
    if _is(form, BayesForm):
        return lambda form, state, c: state[0, c]
    if _is(form, PossForm):
        return lambda form, state, c: state[0, c] - state[1, c]
    if _is(form, ProfileForm):
        return lambda form, state, c: state[state.shape[0] - 2, c] - state[state.shape[0] - 1, c]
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


def gain_of_terms(form, state, c, t1, t2):  # pragma: no cover - compiled overloads only
    """:func:`cell_gain` of cell ``c`` given its :func:`reward_terms` ``(t1, t2)``."""
    raise NotImplementedError


@overload(gain_of_terms, inline="always")
def _gain_of_terms(form, state, c, t1, t2):
    if _is(form, BayesForm):
        return lambda form, state, c, t1, t2: bayes_gain(state[0, c], t1, t2, form.fa, form.hf,
                                                         form.zeta, form.exact)  # fmt: skip
    if _is(form, PossForm):

        def poss(form, state, c, t1, t2):
            if form.checking:
                return possibilistic_checking(state[0, c], state[1, c], t1, t2, form.f1, form.f0)
            return possibilistic_gain(state[0, c], state[1, c], t1, t2, form.f1, form.f0,
                                      form.zeta)  # fmt: skip

        return poss
    return None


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


@njit(cache=True)
def add_ones(s, n):
    """``s + 1.0`` done ``n`` times in a row, rounded at every addition as the loop would
    round, in O(log n): within a binade (below 2**53) adding a whole number is exact, so the
    additions that stay in it are done at once and only the one that crosses is rounded."""
    while n > 0:
        if s < 1.0 or s >= 2.0**52:
            s += 1.0
            n -= 1
            continue
        _, e = math.frexp(s)  # s < 2**e, exactly: 2**e - s by Sterbenz
        stay = math.ceil(math.ldexp(1.0, e) - s) - 1  # s + i < 2**e for i <= stay
        step = min(n, stay)
        s += float(step)
        n -= step
        if n > 0:
            s += 1.0
            n -= 1
    return s


@njit(cache=True)
def shared_refresh(form, state, touched, rank, n_active, tau, est):
    """Recompute, after the scans of a step, what the shared band position couples (SPEC
    §10.8): ``S(k) = sum_n max(L1(n, k), L0(n, f))`` over the active cells, every cell's
    ``Pi1``, ``Pi0`` from ``W = S - M`` (its own term removed), the uncertainty sum and the
    estimates; ``S`` goes to ``form.coupling``, each visited cell's ``M`` to its rows.
    Returns (uncertainty sum, estimates, cells whose flag flipped, their flags, ``S`` with
    -inf where a position is impossible).

    Only ``touched`` (sorted active cells, a superset of those whose ``L1``, ``L0`` rows are
    not all zero; ``rank``: each cell's index among the active cells) are visited. Every
    other active cell has ``L1 = L0 = 0`` (the ignorance prior, never observed): it adds an
    exact 0 to S, has ``W = S``, ``A1 = A0``, so ``Pi1 = Pi0 = 1``, ``u = 1`` and no estimate,
    and nothing of it is stored. The sums run in cell order with those cells' ones added in
    place (:func:`add_ones`), so every result is bit-for-bit the full loop's over every
    active cell: a step costs what has been observed, not what the area holds.
    """
    nt, nfa = form.n_t, form.n_f
    nk = nt * nfa
    rows = state.shape[0]
    finite = np.zeros(nk)
    n_inf = np.zeros(nk, dtype=np.int64)
    for c in touched:  # (j, f) loops, not k % n_f: an integer division per term is slow
        for f in range(nfa):
            l0 = state[nk + f, c]
            for j in range(nt):
                k = j * nfa + f
                m = max(state[k, c], l0)
                if m == -math.inf:
                    n_inf[k] += 1
                else:
                    finite[k] += m
    total_inf = 0
    for k in range(nk):
        form.coupling[k] = finite[k]
        form.coupling[nk + k] = float(n_inf[k])
        total_inf += n_inf[k]
    form.coupling[2 * nk] = float(total_inf)
    any_inf = total_inf > 0
    quiet_estimate = 0.0 > tau  # Pi1 - Pi0 = 0 of a cell never observed
    u = 0.0
    n_est = 0
    flipped = np.empty(touched.shape[0], dtype=np.int64)
    now = np.empty(touched.shape[0], dtype=np.bool_)
    nf = 0
    last = -1
    for c in touched:
        gap = rank[c] - last - 1
        last = rank[c]
        u = add_ones(u, gap)
        if quiet_estimate:
            n_est += gap
        a1 = -math.inf
        a0 = -math.inf
        for f in range(nfa):
            l0 = state[nk + f, c]
            for j in range(nt):
                k = j * nfa + f
                l1 = state[k, c]
                m = max(l1, l0)
                state[nk + nfa + k, c] = m
                if any_inf:
                    w = shared_evidence(form, state, c, k)
                else:  # no term is -inf: W = S - M (what shared_evidence gives then)
                    w = finite[k] - m
                a1 = max(a1, w + l1)
                a0 = max(a0, w + l0)
        p1, p0 = possibilities_of_logs(a1, a0)
        state[rows - 2, c] = p1
        state[rows - 1, c] = p0
        u += 1.0 - abs(p1 - p0)
        e = (p1 - p0) > tau
        if e:
            n_est += 1
        if e != est[c]:
            est[c] = e
            flipped[nf] = c
            now[nf] = e
            nf += 1
    gap = n_active - last - 1
    u = add_ones(u, gap)
    if quiet_estimate:
        n_est += gap
    s = np.where(n_inf > 0, -math.inf, finite)
    return u, n_est, flipped[:nf], now[:nf], s


# -- sequences of scans (lookahead-N, SPEC §10.7) -----------------------------------------------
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


@overload(seq_scan)
def _seq_scan(form, ta, tb, tt, state, w, level, apply):
    if _is(form, BayesForm):

        def bayes(form, ta, tb, tt, state, w, level, apply):
            if form.exact:
                return exact_scan(form, ta, tb, tt, state, w, level, apply)
            return chain_scan(form, ta, tb, tt, state, w, level, apply)

        return bayes
    # every other record (the paper's maps, profiles, a belief from outside): the hypothesis
    # chain on its own cell_gain / cell_update overloads
    return lambda form, ta, tb, tt, state, w, level, apply: chain_scan(
        form, ta, tb, tt, state, w, level, apply
    )


@overload(seq_undo)
def _seq_undo(form, state, w, level):
    if _is(form, BayesForm):

        def bayes(form, state, w, level):
            if form.exact:
                exact_undo(w, level)
            else:
                chain_undo(state, w, level)

        return bayes
    return lambda form, state, w, level: chain_undo(state, w, level)


def exact_bound(form, ta, tb, tt, state, g, radius, alt, x, y, reach):  # pragma: no cover
    raise NotImplementedError


@overload(exact_bound)
def _exact_bound(form, ta, tb, tt, state, g, radius, alt, x, y, reach):
    """Bayes: the most one scan from anywhere within ``reach`` (horizontal) of ``(x, y)``
    can bring: every cell it may see, at the least range it may see it from, on the map
    before the sequence. Valid because the joint information is submodular in the scans
    (they are independent given the cell) and, for a detection probability that does not
    rise with range, a cell's information falls with range (the farther channel is a
    garbling of the nearer one: Blackwell)."""
    if not _is(form, BayesForm):
        # any other record: the same bound from its own cell_gain (planners use it only when
        # the belief declares submodular and range_bound: a cell's gain then falls with range)
        def generic(form, ta, tb, tt, state, g, radius, alt, x, y, reach):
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
                        total += cell_gain(form, ta, tb, tt, state, c, r)
            return total

        return generic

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
                    d, hd = reward_terms(form, ta, tb, tt, r)
                    total += bayes_gain(state[0, c], d, hd, form.fa, form.hf, form.zeta, True)
        return total

    return bound


def exact_mode(form):  # pragma: no cover - compiled overloads only
    raise NotImplementedError


@overload(exact_mode)
def _exact_mode(form):
    if _is(form, BayesForm):
        return lambda form: form.exact
    return lambda form: False


# -- tree search (mcts, SPEC §10.7): one scan of a sampled or hypothesised descent ----------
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


def tree_scan(form, ta, tb, tt, state, w, level, apply, rs):  # pragma: no cover - compiled only
    raise NotImplementedError


@overload(tree_scan)
def _tree_scan(form, ta, tb, tt, state, w, level, apply, rs):
    if _is(form, BayesForm):

        def bayes(form, ta, tb, tt, state, w, level, apply, rs):
            if form.exact and apply:
                return sampled_scan(form, ta, tb, tt, state, w, level, rs)
            return chain_scan(form, ta, tb, tt, state, w, level, apply)

        return bayes
    return lambda form, ta, tb, tt, state, w, level, apply, rs: chain_scan(
        form, ta, tb, tt, state, w, level, apply
    )
