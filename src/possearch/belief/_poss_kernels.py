"""The possibilistic maps' kernels (SPEC §4, and the checking reward of docs/robust.md):
their formulas and their overloads of the generic functions of
:mod:`possearch.belief._kernels` (:class:`~possearch.belief._forms.PossForm`).

:mod:`possearch.belief.possibilistic` holds the NumPy reference they are tested against.
"""

from __future__ import annotations

from possearch._jit import njit, overload, types
from possearch.belief._forms import PossForm
from possearch.belief._kernels import (
    _field,
    _is,
    cell_gain,
    cell_presence,
    cell_update,
    gain_of_terms,
    reward_terms,
)
from possearch.world._tables import band_bounds, cell_probability, hermite_basis, hermite_column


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


@njit(cache=True, inline="always")  # arrays cross this call: inline it
def band_detection(form, ta, tb, r):
    """The band's cell-level ``(D~_lo(r), D~_hi(r))`` (SPEC §2.4)."""
    lo, hi = band_bounds(form.band, ta, tb, r)
    if form.combined:
        lo = cell_probability(lo, form.fa_lo)
        hi = cell_probability(hi, form.fa_hi)
    return lo, hi


@overload(reward_terms, inline="always")
def _reward_terms(form, ta, tb, tt, r):
    if not _is(form, PossForm):
        return None
    if isinstance(_field(form, "table"), types.NoneType):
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


@overload(cell_gain, inline="always")
def _cell_gain(form, ta, tb, tt, state, c, r):
    if not _is(form, PossForm):
        return None

    def poss(form, ta, tb, tt, state, c, r):
        lo, hi = reward_terms(form, ta, tb, tt, r)
        if form.checking:
            return possibilistic_checking(state[0, c], state[1, c], lo, hi, form.f1, form.f0)
        return possibilistic_gain(state[0, c], state[1, c], lo, hi, form.f1, form.f0, form.zeta)

    return poss


@overload(cell_update, inline="always")
def _cell_update(form, ta, tb, tt, state, c, r, report):
    if not _is(form, PossForm):
        return None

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


@overload(cell_presence, inline="always")
def _cell_presence(form, state, c):
    if not _is(form, PossForm):
        return None
    return lambda form, state, c: state[0, c] - state[1, c]


@overload(gain_of_terms, inline="always")
def _gain_of_terms(form, state, c, t1, t2):
    if not _is(form, PossForm):
        return None

    def poss(form, state, c, t1, t2):
        if form.checking:
            return possibilistic_checking(state[0, c], state[1, c], t1, t2, form.f1, form.f0)
        return possibilistic_gain(state[0, c], state[1, c], t1, t2, form.f1, form.f0,
                                  form.zeta)  # fmt: skip

    return poss
