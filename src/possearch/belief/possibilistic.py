"""Possibilistic presence/absence maps (SPEC §4; paper eqs. 8-17).

Plain functions on arrays, and :class:`PossibilisticMap` which holds the two maps.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from possearch.belief.base import GridBelief, Params
from possearch.sensor import Band, cell_detection


def interval_possibilities(
    lo: NDArray[np.float64] | float, hi: NDArray[np.float64] | float
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Possibilities of a report (``X1``) and of no report (``X0``) from ``[lo, hi]``.

    Paper eqs. 8-9: ``X1 = hi / max(1 - lo, hi)``, ``X0 = (1 - lo) / max(1 - lo, hi)``.
    Used with the detection band (``D1, D0``) and the false-alarm interval (``F1, F0``).
    For ``0 <= lo <= hi <= 1`` the denominator is at least 1/2, so no division by 0.
    """
    lo = np.asarray(lo, dtype=np.float64)
    hi = np.asarray(hi, dtype=np.float64)
    m = np.maximum(1.0 - lo, hi)
    return hi / m, (1.0 - lo) / m


def possibilistic_posterior(
    pi1: NDArray[np.float64],
    pi0: NDArray[np.float64],
    report: NDArray[np.bool_],
    d1: NDArray[np.float64],
    d0: NDArray[np.float64],
    f1: NDArray[np.float64] | float,
    f0: NDArray[np.float64] | float,
) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.bool_]]:
    """Possibilistic Bayes-like update of one scan (paper eqs. 10-13).

    no report: ``Pi1' = D0 Pi1 / m``, ``Pi0' = F0 Pi0 / m``, ``m = max(D0 Pi1, F0 Pi0)``;
    report:    ``Pi1' = D1 Pi1 / m``, ``Pi0' = F1 Pi0 / m``, ``m = max(D1 Pi1, F1 Pi0)``.

    Where ``m = 0`` (an impossible observation) the prior is kept and flagged.
    """
    a1 = np.where(report, d1, d0) * pi1
    a0 = np.where(report, f1, f0) * pi0
    m = np.maximum(a1, a0)
    impossible = m <= 0.0
    safe = np.where(impossible, 1.0, m)
    return (
        np.where(impossible, pi1, a1 / safe),
        np.where(impossible, pi0, a0 / safe),
        impossible,
    )


def possibilistic_uncertainty(
    pi1: NDArray[np.float64], pi0: NDArray[np.float64]
) -> NDArray[np.float64]:
    """Per-cell term of the possibilistic entropy ``1 - |Pi1 - Pi0|`` (paper eq. 16)."""
    return 1.0 - np.abs(pi1 - pi0)


class PossibilisticMap(GridBelief):
    """Possibility of presence ``Pi1`` and of absence ``Pi0``, both 1 initially (SPEC §4).

    Parameters
    ----------
    n_cells : number of cells of S
    band : the band of detection curves ``[lo(d), hi(d)]``
    fa_lo, fa_hi : the false-alarm interval (equal for a precise F)
    detection_model : ``"combined"`` (cell-level ``1-(1-D)(1-F)`` on both bounds) or
        ``"paper"`` (SPEC §2.4)
    tau : estimate threshold on the necessity of presence ``Pi1 - Pi0`` (SPEC §6)
    zeta : threshold of the hypothesised report (paper eq. 17; paper 0.8)
    """

    variables = ("Pi1", "Pi0")

    def __init__(
        self,
        n_cells: int,
        band: Band,
        fa_lo: float,
        fa_hi: float,
        detection_model: str = "combined",
        tau: float = 0.8,
        zeta: float = 0.8,
    ) -> None:
        self.band = band
        self.fa_lo = float(fa_lo)
        self.fa_hi = float(fa_hi)
        self.detection_model = detection_model
        f1, f0 = interval_possibilities(self.fa_lo, self.fa_hi)
        self.f1, self.f0 = float(f1), float(f0)
        super().__init__(n_cells, (1.0, 1.0), tau, zeta)

    def kernel_args(self, max_range_m: float) -> tuple | None:
        from possearch.kernels import curve_pair, pair_table
        from possearch.sensor import EnvelopeCurve

        lo, hi = self.band.lo, self.band.hi
        if not (isinstance(lo, EnvelopeCurve) and isinstance(hi, EnvelopeCurve)):
            return None
        if not (lo.a is hi.a and lo.b is hi.b and lo.kind == "min" and hi.kind == "max"):
            return None
        pair = curve_pair(lo, max_range_m)
        if pair is None:
            return None
        self._table = pair_table(lo.a, lo.b, max_range_m)
        combined = self.detection_model == "combined"
        return (1, *pair.args(), 0.0, self.fa_lo, self.fa_hi, self.f1, self.f0, combined)

    def _reward_kernel(self) -> tuple | None:
        table = getattr(self, "_table", None)
        if self._kernel is None or table is None:
            return super()._reward_kernel()
        from possearch.kernels import poss_rewards_tab

        return poss_rewards_tab, (self.state, table[0], table[1], *self._kernel[9:14], self.zeta)

    def params(self, ranges: NDArray[np.float64]) -> Params:
        pd_lo, pd_hi = self.band.bounds(ranges)
        lo = cell_detection(pd_lo, self.fa_lo, self.detection_model)
        hi = cell_detection(pd_hi, self.fa_hi, self.detection_model)
        return interval_possibilities(lo, hi)

    def posterior(
        self, state: NDArray[np.float64], report: NDArray[np.bool_], params: Params
    ) -> tuple[NDArray[np.float64], NDArray[np.bool_]]:
        pi1, pi0, imp = possibilistic_posterior(
            state[0], state[1], report, params[0], params[1], self.f1, self.f0
        )
        return np.stack([pi1, pi0]), imp

    def uncertainty(self, state: NDArray[np.float64]) -> NDArray[np.float64]:
        return possibilistic_uncertainty(state[0], state[1])

    def presence(self, state: NDArray[np.float64]) -> NDArray[np.float64]:
        return state[0] - state[1]

    def expected_uncertainty(
        self, state: NDArray[np.float64], params: Params
    ) -> NDArray[np.float64]:
        new, _ = self.posterior(state, self.hypothesis(state), params)
        return self.uncertainty(new)

    def maps(self) -> dict[str, NDArray[np.float64]]:
        return {
            "Pi1": self.state[0],
            "Pi0": self.state[1],
            "necessity": 1.0 - self.state[1],
        }
