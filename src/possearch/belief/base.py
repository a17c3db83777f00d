"""What every information state shares: incremental information, estimates and rewards.

A belief holds per-cell state variables as rows of one array ``state`` of shape
``(n_vars, n_cells)`` (Bayes: ``P``; possibilistic: ``Pi1, Pi0``). Its information
measure is the mean over all cells of a per-cell *uncertainty* ``u`` (entropy ``h(P)``
for Bayes, ``1 - |Pi1 - Pi0|`` for the possibilistic maps), and the reward of an action
is the decrease of that mean that the action is expected (or hypothesised) to bring.

Because an update only touches the cells of the sensing area, the sum of ``u``, the
estimate mask and its count are kept incrementally: a step costs what the sensor sees,
not what the area holds (issue 6). Subclasses provide five array functions: ``params``
(cell-level sensor parameters from ranges), ``posterior``, ``uncertainty``,
``presence`` and ``expected_uncertainty`` (the look-ahead used by the reward).
"""

from __future__ import annotations

from abc import ABC, abstractmethod

import numpy as np
from numpy.typing import NDArray

from possearch.grid import Grid

Params = tuple[NDArray[np.float64], ...]


class GridBelief(ABC):
    """Base class: a map over ``n_cells`` cells with incremental summaries."""

    #: names of the rows of ``state`` (for outputs and figures)
    variables: tuple[str, ...] = ()

    def __init__(self, n_cells: int, initial: tuple[float, ...], tau: float, zeta: float) -> None:
        self.n_cells = int(n_cells)
        self.tau = float(tau)
        self.zeta = float(zeta)
        self.state = np.empty((len(initial), self.n_cells), dtype=np.float64)
        for i, v in enumerate(initial):
            self.state[i] = v
        u0 = float(self.uncertainty(self.state[:, :1])[0])
        self.u_sum = u0 * self.n_cells
        est0 = bool(self.is_estimate(self.state[:, :1])[0])
        self.estimate_mask = np.full(self.n_cells, est0, dtype=bool)
        self.n_estimates = self.n_cells if est0 else 0
        #: observations the model calls impossible (prior kept; SPEC §3, §4.2)
        self.impossible = 0
        #: compiled-kernel arguments (see :mod:`possearch.kernels`), None for NumPy
        self._kernel: tuple | None = None
        self.engine = "numpy"

    # -- engines -----------------------------------------------------------------------
    def kernel_args(self, max_range_m: float) -> tuple | None:
        """``(kind, *curve_pair, fa, fa_lo, fa_hi, f1, f0, combined)`` or None (NumPy only).

        ``max_range_m``: the largest range the kernels will be asked about.
        """
        return None

    def use_engine(self, engine: str = "auto", max_range_m: float = 0.0) -> GridBelief:
        """Choose ``"numba"`` kernels, the ``"numpy"`` path, or ``"auto"`` (numba if it can).

        Both give the same numbers up to rounding (tests check it); numba is faster.
        """
        if engine not in ("auto", "numba", "numpy"):
            raise ValueError(f"engine: {engine!r} is not 'auto', 'numba' or 'numpy'")
        args = None
        if engine != "numpy":
            try:
                args = self.kernel_args(max_range_m)
            except ImportError:
                if engine == "numba":
                    raise
        if engine == "numba" and args is None:
            raise ValueError("engine 'numba': this belief's curves have no compiled form")
        self._kernel = args
        self.engine = "numba" if args is not None else "numpy"
        return self

    # -- the science, per subclass -------------------------------------------------------
    @abstractmethod
    def params(self, ranges: NDArray[np.float64]) -> Params:
        """Cell-level sensor parameters for cells at the given slant ranges."""

    @abstractmethod
    def posterior(
        self, state: NDArray[np.float64], report: NDArray[np.bool_], params: Params
    ) -> tuple[NDArray[np.float64], NDArray[np.bool_]]:
        """Updated ``state`` (n_vars, K) after a report / no report, and the impossible mask."""

    @abstractmethod
    def uncertainty(self, state: NDArray[np.float64]) -> NDArray[np.float64]:
        """Per-cell uncertainty ``u`` whose mean over all cells is the information measure."""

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

    # -- shared machinery ------------------------------------------------------------------
    @property
    def information(self) -> float:
        """``H_k`` (Bayes, eq. 1) or ``G_k`` (possibilistic, eq. 16): mean uncertainty."""
        return self.u_sum / self.n_cells

    def full_information(self) -> float:
        """The same number summed afresh over every cell (an oracle for the running sum)."""
        return float(np.sum(self.uncertainty(self.state))) / self.n_cells

    def sensing_area(
        self, grid: Grid, x: float, y: float, radius_m: float, altitude_m: float = 0.0
    ) -> tuple[NDArray[np.int64], NDArray[np.float64]]:
        """The sorted cells within ``radius_m`` of ``(x, y)`` and their slant ranges."""
        if self._kernel is not None:
            from possearch import kernels

            return kernels.disk(x, y, grid.nx, grid.ny, grid.cell_m, radius_m, altitude_m)
        return grid.disk(x, y, radius_m, altitude_m)

    def update_reports(
        self,
        cells: NDArray[np.int64],
        ranges: NDArray[np.float64],
        report_cells: NDArray[np.int64],
    ) -> tuple[NDArray[np.int64], NDArray[np.bool_]]:
        """:meth:`update` with the measurement set given as sorted reporting cells.

        Reports outside the sensing area are ignored (SPEC §2.4: cells outside L_k are not
        updated).
        """
        if self._kernel is not None:
            from possearch import kernels

            du, imp, flipped, now = kernels.apply_report_cells(
                cells,
                ranges,
                report_cells,
                self.state,
                self.estimate_mask,
                *self._kernel,
                self.tau,
            )
            return self._account(du, imp, flipped, now)
        reported = np.isin(cells, report_cells, assume_unique=True)
        return self.update(cells, ranges, reported)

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

    def update(
        self, cells: NDArray[np.int64], ranges: NDArray[np.float64], report: NDArray[np.bool_]
    ) -> tuple[NDArray[np.int64], NDArray[np.bool_]]:
        """Apply one scan to the cells of the sensing area.

        Parameters
        ----------
        cells : distinct flat indices of the sensing area L_k
        ranges : their slant ranges, metres
        report : True where the cell holds at least one report

        Returns
        -------
        flipped : cells whose estimate flag changed
        now : their new flag
        """
        if self._kernel is not None:
            from possearch import kernels

            du, imp, flipped, now = kernels.apply_scan(
                cells, ranges, report, self.state, self.estimate_mask, *self._kernel, self.tau
            )
            return self._account(du, imp, flipped, now)
        old = self.state[:, cells]
        new, impossible = self.posterior(old, report, self.params(ranges))
        self.impossible += int(np.count_nonzero(impossible))
        self.u_sum += float(np.sum(self.uncertainty(new)) - np.sum(self.uncertainty(old)))
        self.state[:, cells] = new
        est = self.is_estimate(new)
        changed = est != self.estimate_mask[cells]
        flipped = cells[changed]
        now = est[changed]
        self.estimate_mask[flipped] = now
        self.n_estimates += int(np.count_nonzero(now)) - int(np.count_nonzero(~now))
        return flipped, now

    def rewards(
        self,
        group: NDArray[np.int64],
        cells: NDArray[np.int64],
        ranges: NDArray[np.float64],
        n_groups: int,
    ) -> NDArray[np.float64]:
        """Reward of ``n_groups`` single-scan actions at once.

        ``group[j]`` names the action whose sensing area holds ``cells[j]`` at range
        ``ranges[j]``. The reward is the decrease of the mean uncertainty, ``(1/n_c) *
        sum over the action's cells of (u - E[u'])`` (eq. 4 for Bayes, eq. 17 for the
        possibilistic maps); cells outside the sensing area do not change.
        """
        state = self.state[:, cells]
        gain = self.uncertainty(state) - self.expected_uncertainty(state, self.params(ranges))
        return np.bincount(group, weights=gain, minlength=n_groups) / self.n_cells

    def pose_rewards(
        self,
        grid: Grid,
        ex: NDArray[np.float64],
        ey: NDArray[np.float64],
        admissible: NDArray[np.bool_],
        radius_m: float,
        altitude_m: float = 0.0,
    ) -> NDArray[np.float64]:
        """Reward of one scan at each end pose ``(ex[a], ey[a])``; 0 where not admissible."""
        spec = self._reward_kernel() if self._kernel is not None else None
        if spec is not None:
            kernel, args = spec
            geometry = (grid.nx, grid.ny, grid.cell_m, radius_m, altitude_m)
            return kernel(ex, ey, admissible, *geometry, *args) / self.n_cells
        cells, ranges, valid = grid.disks(ex, ey, radius_m, altitude_m)
        valid &= admissible[:, None]
        group, slot = np.nonzero(valid)
        return self.rewards(group, cells[group, slot], ranges[group, slot], ex.shape[0])

    #: Bayes: exact expectation (True) or single hypothesis; unused by other beliefs
    reward_exact = True

    def _reward_kernel(self) -> tuple | None:
        """``(kernel, args)``: the compiled reward and its arguments after the geometry."""
        from possearch import kernels

        k = self._kernel
        if k is None:
            return None
        if k[0] == 0:  # Bayes: curve pair, F, combined
            return kernels.bayes_rewards, (
                self.state,
                *k[1:8],
                k[8],
                k[13],
                self.zeta,
                self.reward_exact,
            )
        # possibilistic: band, F interval and its possibilities, combined
        return kernels.poss_rewards, (self.state, *k[1:7], *k[9:14], self.zeta)

    def reward_of_scans(self, scans: list[tuple[NDArray[np.int64], NDArray[np.float64]]]) -> float:
        """Reward of one action with several scans, applied in order (SPEC §5).

        The default looks ahead scan by scan with the hypothesised measurement of
        :meth:`hypothesis`; Bayes with the exact expectation overrides it.
        """
        union = np.unique(np.concatenate([c for c, _ in scans]))
        state = self.state[:, union].copy()
        before = float(np.sum(self.uncertainty(state)))
        for cells, ranges in scans:
            pos = np.searchsorted(union, cells)
            sub = state[:, pos]
            new, _ = self.posterior(sub, self.hypothesis(sub), self.params(ranges))
            state[:, pos] = new
        return (before - float(np.sum(self.uncertainty(state)))) / self.n_cells

    def hypothesis(self, state: NDArray[np.float64]) -> NDArray[np.bool_]:
        """The single hypothesised measurement: a report where ``presence > zeta`` (eq. 17)."""
        return self.presence(state) > self.zeta

    def maps(self) -> dict[str, NDArray[np.float64]]:
        """Named full maps for figures and export."""
        return {name: self.state[i] for i, name in enumerate(self.variables)}
