"""The records the compiled kernels of the built-in map beliefs take (SPEC §3, §4, §10.8).

A belief's parameters travel as a NamedTuple of scalars, which numba specialises on: the
overloads of :mod:`possearch.belief._kernels`' generic functions are chosen by its type.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from possearch.world._tables import Cubic, Hermite, Linear, Mix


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
