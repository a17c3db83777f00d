"""The profile-likelihood maps' kernels (SPEC §10.8, ``possibilistic-profile`` and
``-shared``): their formulas and their overloads of the generic functions of
:mod:`possearch.belief._kernels` (:class:`~possearch.belief._forms.ProfileForm`).

:mod:`possearch.belief.profile` holds the NumPy reference they are tested against.
"""

from __future__ import annotations

import math

import numpy as np

from possearch._jit import njit, overload, types
from possearch.belief._forms import ProfileForm
from possearch.belief._kernels import _field, _is, cell_gain, cell_presence, cell_update
from possearch.belief._poss_kernels import checking_gain
from possearch.world._tables import band_bounds, cell_probability, hermite_basis, hermite_column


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


@overload(cell_gain, inline="always")
def _cell_gain(form, ta, tb, tt, state, c, r):
    if not _is(form, ProfileForm):
        return None
    return lambda form, ta, tb, tt, state, c, r: profile_gain(form, ta, tb, tt, state, c, r)


@overload(cell_update, inline="always")
def _cell_update(form, ta, tb, tt, state, c, r, report):
    if not _is(form, ProfileForm):
        return None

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


@overload(cell_presence, inline="always")
def _cell_presence(form, state, c):
    if not _is(form, ProfileForm):
        return None
    return lambda form, state, c: state[state.shape[0] - 2, c] - state[state.shape[0] - 1, c]
