"""Bayesian threat map (SPEC §3; paper eqs. 1-4).

Plain functions on arrays, and :class:`BayesMap` which holds the map and calls them.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from possearch.belief.base import GridBelief, Params
from possearch.sensor import Curve, cell_detection


def binary_entropy(p: NDArray[np.float64]) -> NDArray[np.float64]:
    """``-p log2 p - (1-p) log2(1-p)`` in bits, with ``0 log 0 = 0`` (paper eq. 1 summand)."""
    p = np.asarray(p, dtype=np.float64)
    q = 1.0 - p
    with np.errstate(divide="ignore", invalid="ignore"):
        h = -(
            np.where(p > 0.0, p * np.log2(np.where(p > 0.0, p, 1.0)), 0.0)
            + np.where(q > 0.0, q * np.log2(np.where(q > 0.0, q, 1.0)), 0.0)
        )
    return h


def bayes_posterior(
    p: NDArray[np.float64],
    report: NDArray[np.bool_],
    d: NDArray[np.float64],
    f: NDArray[np.float64] | float,
) -> tuple[NDArray[np.float64], NDArray[np.bool_]]:
    """Bayes update of the probability of presence (paper eqs. 2 and 3).

    no report: ``P' = (1-D) P / [(1-D) P + (1-F)(1-P)]``;
    report:    ``P' = D P / [D P + F (1-P)]``.

    Where the denominator is 0 (an impossible observation) the prior is kept and the
    cell is flagged in the second output.
    """
    f = np.broadcast_to(np.asarray(f, dtype=np.float64), np.shape(p))
    num = np.where(report, d * p, (1.0 - d) * p)
    other = np.where(report, f * (1.0 - p), (1.0 - f) * (1.0 - p))
    den = num + other
    impossible = den <= 0.0
    safe = np.where(impossible, 1.0, den)
    return np.where(impossible, p, num / safe), impossible


def report_probability(
    p: NDArray[np.float64], d: NDArray[np.float64], f: NDArray[np.float64] | float
) -> NDArray[np.float64]:
    """Predictive probability of a report, ``q = D P + F (1 - P)`` (SPEC §3)."""
    return d * p + f * (1.0 - p)


def expected_entropy(
    p: NDArray[np.float64], d: NDArray[np.float64], f: NDArray[np.float64] | float
) -> NDArray[np.float64]:
    """Exact expected entropy of each cell after one scan (SPEC §3, eq. 4 expectation).

    ``E[h(P')] = q h(P'_report) + (1 - q) h(P'_no report)``. An outcome of probability 0
    contributes 0 whatever its (undefined) posterior.
    """
    q = report_probability(p, d, f)
    p_rep, _ = bayes_posterior(p, np.ones(np.shape(p), dtype=bool), d, f)
    p_no, _ = bayes_posterior(p, np.zeros(np.shape(p), dtype=bool), d, f)
    return q * binary_entropy(p_rep) + (1.0 - q) * binary_entropy(p_no)


class BayesMap(GridBelief):
    """The threat map ``P[n] = Pr{target in n | Z_1..k}``, initially 0.5 (SPEC §3).

    Parameters
    ----------
    n_cells : number of cells of S
    pd : the detection curve this searcher believes (true, mid-point, lo, hi or any)
    false_alarm : F per cell per scan
    detection_model : ``"combined"`` or ``"paper"`` (SPEC §2.4)
    tau : estimate threshold, ``P > tau`` (SPEC §6)
    zeta : threshold of the single-hypothesis reward
    reward : ``"exact"`` expectation (default) or ``"single"`` hypothesised realisation
    """

    variables = ("P",)

    def __init__(
        self,
        n_cells: int,
        pd: Curve,
        false_alarm: float,
        detection_model: str = "combined",
        tau: float = 0.8,
        zeta: float = 0.8,
        reward: str = "exact",
    ) -> None:
        self.pd = pd
        self.false_alarm = float(false_alarm)
        self.detection_model = detection_model
        self.reward_mode = reward
        self.reward_exact = reward == "exact"
        super().__init__(n_cells, (0.5,), tau, zeta)

    def kernel_args(self, max_range_m: float) -> tuple | None:
        from possearch.kernels import bayes_table, curve_pair

        pair = curve_pair(self.pd, max_range_m)
        if pair is None:
            return None
        combined = self.detection_model == "combined"
        f = self.false_alarm
        self._table = bayes_table(self.pd, f, combined, max_range_m)
        return (0, *pair.args(), f, f, f, 0.0, 0.0, combined)

    def _reward_kernel(self) -> tuple | None:
        table = getattr(self, "_table", None)
        if self._kernel is None or table is None:
            return super()._reward_kernel()
        from possearch.kernels import bayes_rewards_tab

        args = (self.state, table[0], table[1], self.false_alarm, self.zeta, self.reward_exact)
        return bayes_rewards_tab, args

    def params(self, ranges: NDArray[np.float64]) -> Params:
        return (cell_detection(self.pd(ranges), self.false_alarm, self.detection_model),)

    def posterior(
        self, state: NDArray[np.float64], report: NDArray[np.bool_], params: Params
    ) -> tuple[NDArray[np.float64], NDArray[np.bool_]]:
        p, imp = bayes_posterior(state[0], report, params[0], self.false_alarm)
        return p[None, :], imp

    def uncertainty(self, state: NDArray[np.float64]) -> NDArray[np.float64]:
        return binary_entropy(state[0])

    def presence(self, state: NDArray[np.float64]) -> NDArray[np.float64]:
        return state[0]

    def expected_uncertainty(
        self, state: NDArray[np.float64], params: Params
    ) -> NDArray[np.float64]:
        if self.reward_mode == "single":
            new, _ = self.posterior(state, self.hypothesis(state), params)
            return self.uncertainty(new)
        return expected_entropy(state[0], params[0], self.false_alarm)

    def reward_of_scans(self, scans: list[tuple[NDArray[np.int64], NDArray[np.float64]]]) -> float:
        """Exact expected entropy decrease over several scans of one action.

        Every cell carries the tree of its possible outcomes (``2**len(scans)`` leaves,
        weighted by their predictive probabilities); a cell outside a scan's sensing area
        passes through that scan unchanged.
        """
        if self.reward_mode == "single":
            return super().reward_of_scans(scans)
        union = np.unique(np.concatenate([c for c, _ in scans]))
        p0 = self.state[0, union]
        prob = np.ones((union.size, 1))
        post = p0[:, None].copy()
        f = self.false_alarm
        for cells, ranges in scans:
            pos = np.searchsorted(union, cells)
            d = np.zeros(union.size)
            seen = np.zeros(union.size, dtype=bool)
            d[pos] = self.params(ranges)[0]
            seen[pos] = True
            dd = d[:, None]
            q = np.where(seen[:, None], report_probability(post, dd, f), 0.0)
            p_rep, _ = bayes_posterior(post, np.ones(post.shape, dtype=bool), dd, f)
            p_no, _ = bayes_posterior(post, np.zeros(post.shape, dtype=bool), dd, f)
            p_no = np.where(seen[:, None], p_no, post)
            prob = np.concatenate([prob * q, prob * (1.0 - q)], axis=1)
            post = np.concatenate([p_rep, p_no], axis=1)
        expected = np.sum(prob * binary_entropy(post))
        return float(np.sum(binary_entropy(p0)) - expected) / self.n_cells
