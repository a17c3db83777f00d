"""What every information state shares: incremental information, estimates and rewards.

A belief holds per-cell state variables as rows of one array ``state`` of shape
``(n_vars, n_cells)`` (Bayes: ``P``; possibilistic: ``Pi1, Pi0``). Its information
measure is the mean over the *active* cells of a per-cell uncertainty ``u`` (entropy
``h(P)`` for Bayes, ``1 - |Pi1 - Pi0|`` for the possibilistic maps; SPEC §10.3), and the
reward of a scan is the decrease of that mean that the scan is expected (or hypothesised)
to bring.

Production runs on compiled kernels (:mod:`possearch.belief._kernels`): a subclass names
its parameter record in :meth:`kernel_form`. The subclass's NumPy functions (``params``,
``posterior``, ``uncertainty``, ``presence``, ``expected_uncertainty``) are the readable
reference that :meth:`reference_rewards` and :meth:`reference_update` run, for tests.
Nothing above the belief knows which is which.

Because an update only touches the cells of the sensing area, the sum of ``u``, the
estimate mask and its count are kept incrementally: a step costs what the sensor sees,
not what the area holds.
"""

from __future__ import annotations

import copy
import math
from abc import ABC, abstractmethod
from typing import Any

import numpy as np
from numpy.typing import NDArray

from possearch.belief._kernels import apply_report_cells, apply_scan, pose_rewards
from possearch.world.grid import Grid

Params = tuple[NDArray[np.float64], ...]
Scans = list[tuple[NDArray[np.int64], NDArray[np.float64]]]


def as_grid(grid: Grid | int) -> Grid:
    """A grid, or ``n`` cells in a row of 1 m cells (for small hand-made tests)."""
    return grid if isinstance(grid, Grid) else Grid(int(grid), 1, 1.0)


class GridBelief(ABC):
    """Base class: a map over the cells of a grid with incremental summaries.

    Parameters
    ----------
    grid : the area (its active mask decides which cells count)
    initial : ``(n_vars, n_cells)`` initial state (from the prior, SPEC §10.3)
    tau : estimate threshold on :meth:`presence` (SPEC §6)
    zeta : threshold of the hypothesised report (eq. 17)
    max_range_m, altitude_m : the sensing geometry (known to every method, SPEC §2.2);
        default: the grid's diagonal, no altitude
    """

    #: names of the rows of ``state`` (for outputs and figures)
    variables: tuple[str, ...] = ()

    def __init__(
        self,
        grid: Grid | int,
        initial: NDArray[np.float64],
        tau: float,
        zeta: float,
        max_range_m: float | None = None,
        altitude_m: float = 0.0,
    ) -> None:
        self.grid = as_grid(grid)
        g = self.grid
        self.n_cells = g.n_cells
        self.n_active = g.n_active
        self.tau = float(tau)
        self.zeta = float(zeta)
        self.max_range_m = float(
            max_range_m if max_range_m is not None else math.hypot(g.width_m, g.height_m)
        )
        self.altitude_m = float(altitude_m)
        self.state = np.array(initial, dtype=np.float64, order="C").reshape(-1, self.n_cells)
        active = g.active
        self.u_sum = float(np.sum(self.uncertainty(self.state[:, active])))
        self.estimate_mask = self.is_estimate(self.state) & active
        self.n_estimates = int(np.count_nonzero(self.estimate_mask))
        #: observations the model calls impossible (prior kept; SPEC §3, §4.2)
        self.impossible = 0
        self._form: Any = None

    # -- the science, per subclass -------------------------------------------------------
    @abstractmethod
    def kernel_form(self) -> tuple[Any, NDArray, NDArray, NDArray]:
        """``(record, ta, tb, tt)``: the NamedTuple of scalars the compiled kernels take and
        its arrays (the curve's tables, the reward table); built once, then cached."""

    @abstractmethod
    def params(self, ranges: NDArray[np.float64]) -> Params:
        """Cell-level sensor parameters for cells at the given slant ranges (NumPy)."""

    @abstractmethod
    def posterior(
        self, state: NDArray[np.float64], report: NDArray[np.bool_], params: Params
    ) -> tuple[NDArray[np.float64], NDArray[np.bool_]]:
        """Updated ``state`` (n_vars, K) after a report / no report, and the impossible mask."""

    @abstractmethod
    def uncertainty(self, state: NDArray[np.float64]) -> NDArray[np.float64]:
        """Per-cell uncertainty ``u`` whose mean over active cells is the information."""

    @abstractmethod
    def presence(self, state: NDArray[np.float64]) -> NDArray[np.float64]:
        """Lower probability of presence: ``P`` (Bayes) or ``Pi1 - Pi0`` (necessity, eq. 14)."""

    def is_estimate(self, state: NDArray[np.float64]) -> NDArray[np.bool_]:
        """True where the cell is believed to hold a target: ``presence > tau`` (SPEC §6)."""
        return self.presence(state) > self.tau

    @abstractmethod
    def expected_uncertainty(
        self, state: NDArray[np.float64], params: Params
    ) -> NDArray[np.float64]:
        """``u`` after one more scan of the cells, as the reward looks ahead (eq. 4 / 17)."""

    # -- production ------------------------------------------------------------------------
    @property
    def form(self) -> Any:
        if self._form is None:
            self._form = self.kernel_form()
        return self._form

    @property
    def information(self) -> float:
        """``H_k`` (Bayes, eq. 1) or ``G_k`` (possibilistic, eq. 16): mean uncertainty."""
        return self.u_sum / self.n_active

    def full_information(self) -> float:
        """The same number summed afresh over the active cells (an oracle for the sum)."""
        return float(np.sum(self.uncertainty(self.state[:, self.grid.active]))) / self.n_active

    def copy(self) -> GridBelief:
        """An independent copy (state and summaries), sharing the immutable tables."""
        other = copy.copy(self)
        other.state = self.state.copy()
        other.estimate_mask = self.estimate_mask.copy()
        return other

    def rewards_at(
        self, ex: NDArray[np.float64], ey: NDArray[np.float64], admissible: NDArray[np.bool_]
    ) -> NDArray[np.float64]:
        """Reward of one scan at each end pose ``(ex[a], ey[a])``; 0 where not admissible.

        ``ex, ey``: float64 arrays, ``admissible``: a bool array, all of one length.
        """
        form, ta, tb, tt = self.form
        g = self.grid.form
        sums = pose_rewards(
            form, ta, tb, tt, self.state, g, self.max_range_m, self.altitude_m, ex, ey, admissible
        )
        return sums / self.n_active

    def update_reports(
        self,
        cells: NDArray[np.int64],
        ranges: NDArray[np.float64],
        report_cells: NDArray[np.int64],
    ) -> tuple[NDArray[np.int64], NDArray[np.bool_]]:
        """Apply one scan: the sensing area (sorted active cells, ranges) and the sorted
        cells that hold a report. Reports outside the sensing area are ignored (SPEC §2.4).

        Returns the cells whose estimate flag changed and their new flags.
        """
        out = apply_report_cells(
            *self.form, self.state, self.estimate_mask, cells, ranges, report_cells, self.tau
        )
        return self._account(*out)

    def update(
        self, cells: NDArray[np.int64], ranges: NDArray[np.float64], report: NDArray[np.bool_]
    ) -> tuple[NDArray[np.int64], NDArray[np.bool_]]:
        """:meth:`update_reports` with the measurement as a flag per sensing-area cell."""
        out = apply_scan(
            *self.form,
            self.state,
            self.estimate_mask,
            np.ascontiguousarray(cells, dtype=np.int64),
            np.ascontiguousarray(ranges, dtype=np.float64),
            np.ascontiguousarray(report, dtype=np.bool_),
            self.tau,
        )
        return self._account(*out)

    def _account(
        self, du: float, imp: int, flipped: NDArray[np.int64], now: NDArray[np.bool_]
    ) -> tuple[NDArray[np.int64], NDArray[np.bool_]]:
        """Book a compiled update: uncertainty sum, impossible count, estimate count."""
        self.u_sum += du
        self.impossible += imp
        if flipped.size:
            on = int(np.count_nonzero(now))
            self.n_estimates += on - (flipped.size - on)
        return flipped, now

    def reward_of_scans(self, scans: Scans) -> float:
        """Reward of one action with several scans, applied in order (SPEC §5).

        The default looks ahead scan by scan with the hypothesised measurement of
        :meth:`hypothesis`; Bayes with the exact expectation overrides it.
        """
        union = np.unique(np.concatenate([c for c, _ in scans]))
        state = self.state[:, union].copy()
        before = float(np.sum(self.uncertainty(state)))
        checking = getattr(self, "reward", "hypothesis") == "checking"
        total = 0.0
        for cells, ranges in scans:
            pos = np.searchsorted(union, cells)
            sub = state[:, pos]
            params = self.params(ranges)
            if checking:  # each scan's checking gain, the state advanced by the hypothesis
                total += float(np.sum(self.reference_gain(sub, params)))
            new, _ = self.posterior(sub, self.hypothesis(sub), params)
            state[:, pos] = new
        if checking:
            return total / self.n_active
        return (before - float(np.sum(self.uncertainty(state)))) / self.n_active

    def hypothesis(self, state: NDArray[np.float64]) -> NDArray[np.bool_]:
        """The single hypothesised measurement: a report where ``presence > zeta`` (eq. 17)."""
        return self.presence(state) > self.zeta

    def maps(self) -> dict[str, NDArray[np.float64]]:
        """Named full maps for figures and export."""
        return {name: self.state[i] for i, name in enumerate(self.variables)}

    # -- the NumPy reference ------------------------------------------------------------------
    def reference_rewards(
        self, ex: NDArray[np.float64], ey: NDArray[np.float64], admissible: NDArray[np.bool_]
    ) -> NDArray[np.float64]:
        """:meth:`rewards_at` computed with the NumPy functions (an oracle for tests)."""
        cells, ranges, valid = self.grid.disks(ex, ey, self.max_range_m, self.altitude_m)
        valid &= np.asarray(admissible, dtype=bool)[:, None]
        group, slot = np.nonzero(valid)
        cells, ranges = cells[group, slot], ranges[group, slot]
        gain = self.reference_gain(self.state[:, cells], self.params(ranges))
        return np.bincount(group, weights=gain, minlength=ex.shape[0]) / self.n_active

    def reference_gain(self, state: NDArray[np.float64], params: Params) -> NDArray[np.float64]:
        """Per-cell reward of one scan (NumPy): the expected or hypothesised decrease of u."""
        return self.uncertainty(state) - self.expected_uncertainty(state, params)

    def reference_update(
        self, cells: NDArray[np.int64], ranges: NDArray[np.float64], report: NDArray[np.bool_]
    ) -> None:
        """:meth:`update` computed with the NumPy functions (an oracle for tests)."""
        old = self.state[:, cells]
        new, impossible = self.posterior(old, report, self.params(ranges))
        self.impossible += int(np.count_nonzero(impossible))
        self.u_sum += float(np.sum(self.uncertainty(new)) - np.sum(self.uncertainty(old)))
        self.state[:, cells] = new
        est = self.is_estimate(new)
        self.n_estimates += int(np.count_nonzero(est)) - int(
            np.count_nonzero(self.estimate_mask[cells])
        )
        self.estimate_mask[cells] = est
