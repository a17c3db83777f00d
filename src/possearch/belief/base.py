"""What every information state shares, and its public face to planners and missions.

A belief holds per-cell state variables as rows of one array ``state`` of shape
``(n_vars, n_cells)`` (Bayes: ``P``; possibilistic: ``Pi1, Pi0``). Its information
measure is the mean over the *active* cells of a per-cell uncertainty ``u`` (entropy
``h(P)`` for Bayes, ``1 - |Pi1 - Pi0|`` for the possibilistic maps; SPEC §10.3), and the
reward of a scan is the decrease of that mean that the scan is expected (or hypothesised)
to bring.

**The public face** (all a planner, a mission or a driver may use; STYLE 16):
:meth:`GridBelief.rewards_at` (one scan at each candidate pose),
:meth:`GridBelief.contending_rewards` (the same where SPEC §5's tie rule may choose),
:meth:`GridBelief.reward_of_scans` (a sequence of scans applied in order),
:meth:`GridBelief.update_reports` (apply a scan), :meth:`GridBelief.predict` (SPEC §11.1),
:meth:`GridBelief.copy`, :meth:`GridBelief.uncertainty_map`, the summaries (``information``,
``estimate_mask``, ``n_estimates``, ``impossible``), the declared
:meth:`GridBelief.capabilities` and, for compiled planners, :meth:`GridBelief.compiled` with
the functions of :mod:`possearch.belief.compiled`.

**What a subclass implements**: the NumPy science (``params``, ``posterior``,
``uncertainty``, ``presence``, ``expected_uncertainty``) -- enough for every planner, through
the NumPy defaults of the public methods -- and, optionally, :meth:`GridBelief.kernel_form`,
its compiled parameter record; the built-in beliefs run their kernels
(:mod:`possearch.belief._kernels`) and keep the NumPy path as the oracle the tests compare
with (:mod:`possearch.reference`). Which path runs is decided here, nowhere above.

Because an update only touches the cells of the sensing area, the sum of ``u``, the
estimate mask and its count are kept incrementally: a step costs what the sensor sees,
not what the area holds.
"""

from __future__ import annotations

import copy
import math
from abc import ABC, abstractmethod
from dataclasses import dataclass
from typing import Any, NamedTuple

import numpy as np
from numpy.typing import NDArray

from possearch._jit import c_vector, compiled_for
from possearch.belief._forms import BayesForm, PossForm
from possearch.belief._kernels import (
    apply_report_cells,
    apply_scan,
    pose_rewards,
    pose_rewards_split,
)
from possearch.world.grid import Grid

Params = tuple[NDArray[np.float64], ...]
Scans = list[tuple[NDArray[np.int64], NDArray[np.float64]]]


@dataclass(frozen=True)
class Capabilities:
    """What a belief declares about itself, so that planners need not know its type.

    Attributes
    ----------
    compiled : :meth:`GridBelief.compiled` returns a record the compiled drivers take
    reward : ``"exact"`` (an expectation over every outcome: Bayes, eq. 4), ``"hypothesis"``
        (one hypothesised outcome, eq. 17) or ``"checking"`` (docs/robust.md; not a
        decrease of the uncertainty, so no uncertainty bound applies)
    submodular : the reward of a sequence of scans is submodular in the scans (Bayes'
        exact joint reward: what a scan adds after others is at most what it brings alone)
    range_bound : in addition, a scan's gain on a cell does not rise with range (its
        detection probability falls with range: Blackwell's garbling), so the compiled
        ``exact_bound`` bounds what a scan from anywhere within reach can add
    moving : the belief models targets that move (SPEC §12): planners tell it each scan's
        time and pose (``rewards_at(..., times)``, ``reward_of_scans(..., times, poses)``),
        and the formulas of static targets do not hold for it (SPEC §11.2's bound: NaN;
        a map's lanes over the whole area: the lawnmower flies the ensemble's region);
        False: a map of targets that stand still, told nothing of time
    contending : :meth:`GridBelief.contending_rewards` scores only the actions SPEC §5's
        tie rule may choose, for less than every reward costs (Bayes' exact reward with its
        table); the greedy planner then asks for it instead of :meth:`GridBelief.rewards_at`
    """

    compiled: bool
    reward: str
    submodular: bool = False
    range_bound: bool = False
    moving: bool = False
    contending: bool = False

    @property
    def uncertainty_bound(self) -> bool:
        """A scan removes at most the uncertainty of the cells it sees, and a hypothesised
        update may raise a cell to at most 1 (every reward but ``checking``)."""
        return self.reward != "checking"


class CompiledBelief(NamedTuple):
    """A belief as compiled drivers take it: the parameter record, its arrays ``(ta, tb,
    tt)``, a private copy of the state (drivers advance and restore it in place) and the
    sensing geometry."""

    form: Any
    ta: NDArray
    tb: NDArray
    tt: NDArray
    state: NDArray[np.float64]
    max_range_m: float
    altitude_m: float


def as_grid(grid: Grid | int) -> Grid:
    """A grid, or ``n`` cells in a row of 1 m cells (for small hand-made tests)."""
    return grid if isinstance(grid, Grid) else Grid(int(grid), 1, 1.0)


def plain_poses(ex: Any, ey: Any, admissible: Any) -> bool:
    """Poses and flags as the bound rewards' entry point takes them (:func:`c_vector`)."""
    return (c_vector(ex, np.float64) and c_vector(ey, np.float64)
            and c_vector(admissible, np.bool_))  # fmt: skip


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
    #: the belief models moving targets (SPEC §12); the maps assume they stand still
    moving = False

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
        self._caps: Capabilities | None = None
        self._formed = False
        # the compiled kernels' entry points, bound to this belief's own arguments
        self._bound_rewards: tuple | None = None
        self._bound_update: tuple | None = None

    # -- the science, per subclass -------------------------------------------------------
    def kernel_form(self) -> tuple[Any, NDArray, NDArray, NDArray] | None:
        """``(record, ta, tb, tt)``: the NamedTuple of scalars the compiled kernels take and
        its arrays (the curve's tables, the reward table); built once, then cached. None
        (the default): the belief runs on its NumPy functions alone."""
        return None

    @property
    def assumed_curve(self) -> Any:
        """The precise target detection curve this belief assumes (a Bayes map's Pd), or
        None (the default: a belief that assumes no single curve). Search-theory accounting
        reports the POS of that curve beside the true one (SPEC §11.2)."""
        return None

    @property
    def reward_kind(self) -> str:
        """``"exact"``, ``"hypothesis"`` (default) or ``"checking"``: see :class:`Capabilities`."""
        return "hypothesis"

    def capabilities(self) -> Capabilities:
        """What planners may rely on (see :class:`Capabilities`); cached."""
        if self._caps is None:
            self._caps = self.declare()
        return self._caps

    def declare(self) -> Capabilities:
        """The belief's :class:`Capabilities` (override to declare more)."""
        return Capabilities(self.form is not None, self.reward_kind, moving=self.moving)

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
        """:meth:`kernel_form`, built once (None for a NumPy-only belief)."""
        if not self._formed:
            self._form = self.kernel_form()
            self._formed = True
        return self._form

    def compiled(self) -> CompiledBelief | None:
        """The belief for compiled drivers (:mod:`possearch.belief.compiled`), with a copy
        of its state; None for a NumPy-only belief."""
        if self.form is None:
            return None
        form, ta, tb, tt = self.form
        return CompiledBelief(form, ta, tb, tt, self.state.copy(), self.max_range_m,
                              self.altitude_m)  # fmt: skip

    def presence_map(self) -> NDArray[np.float64]:
        """Per-cell lower probability of presence (``P``, or the necessity ``Pi1 - Pi0``)."""
        return self.presence(self.state)

    def uncertainty_map(self) -> NDArray[np.float64]:
        """Per-cell uncertainty ``u`` of the map, 0 on inactive cells (bounds, figures)."""
        return np.where(self.grid.active, self.uncertainty(self.state), 0.0)

    def predict(self, t0: float, t1: float) -> tuple[NDArray[np.int64], NDArray[np.bool_]] | None:
        """What the belief would hold at time ``t1`` (s) of what it held at ``t0`` if the
        targets moved (SPEC §11.1), and what that changed: the cells whose estimate flag
        changed and their new flags, as :meth:`update_reports` returns them (estimates that
        moved, appeared or vanished), so that the tracker follows. Static targets: the
        identity, at no cost (None: nothing changed)."""
        return None

    @property
    def information(self) -> float:
        """``H_k`` (Bayes, eq. 1) or ``G_k`` (possibilistic, eq. 16): mean uncertainty."""
        return self.u_sum / self.n_active

    def copy(self) -> GridBelief:
        """An independent copy (state and summaries), sharing the immutable tables."""
        other = copy.copy(self)
        other.state = self.state.copy()
        other.estimate_mask = self.estimate_mask.copy()
        return other

    def rewards_at(
        self,
        ex: NDArray[np.float64],
        ey: NDArray[np.float64],
        admissible: NDArray[np.bool_],
        times: NDArray[np.float64] | None = None,
    ) -> NDArray[np.float64]:
        """Reward of one scan at each end pose ``(ex[a], ey[a])``; 0 where not admissible.

        ``ex, ey``: float64 arrays, ``admissible``: a bool array, all of one length.
        ``times``: each scan's time (s), for a belief of moving targets (SPEC §12.5: the
        belief read at the scan's time); a map of static targets ignores it.
        """
        if self.form is None:
            return self.numpy_rewards(ex, ey, admissible)
        whole, state, g = self.form, self.state, self.grid.form
        form, ta, tb, tt = whole
        args = (form, ta, tb, tt, state, g, self.max_range_m, self.altitude_m, ex, ey, admissible)
        # the kernel's entry point, bound to this belief's own arguments (the same objects:
        # a copy's new state binds again) while the poses come as plain vectors: numba's
        # typing of the record and the grid's is a twentieth of the call (compiled_for)
        b = self._bound_rewards
        if (
            b is not None
            and b[0] is whole
            and b[1] is state
            and b[2] is g
            and plain_poses(ex, ey, admissible)
        ):
            sums = b[3](*args)
        else:
            kernel = pose_rewards_split if isinstance(form, (BayesForm, PossForm)) else pose_rewards
            sums = kernel(*args)
            if plain_poses(ex, ey, admissible):
                self._bound_rewards = (whole, state, g, compiled_for(kernel, args) or kernel)
        return sums / self.n_active

    def contending_rewards(
        self,
        ex: NDArray[np.float64],
        ey: NDArray[np.float64],
        admissible: NDArray[np.bool_],
        tie_tolerance: float,
    ) -> NDArray[np.float64]:
        """:meth:`rewards_at` of a map of static targets where only the choice of SPEC §5
        is wanted: exact at every action the tie rule (``tie_tolerance``) may choose; an
        entry may be ``-inf`` where the reward is proved below the tie band. This default
        scores every action; a belief that can bound its rewards cheaply overrides it
        (:class:`~possearch.belief.bayes.BayesMap`)."""
        return self.rewards_at(ex, ey, admissible)

    def update_reports(
        self,
        cells: NDArray[np.int64],
        ranges: NDArray[np.float64],
        report_cells: NDArray[np.int64],
        pose: tuple[float, float] | None = None,
    ) -> tuple[NDArray[np.int64], NDArray[np.bool_]]:
        """Apply one scan: the sensing area (sorted active cells, ranges) and the sorted
        cells that hold a report. Reports outside the sensing area are ignored (SPEC §2.4).
        ``pose``: where the scan was made (a particle belief reads each particle's own
        range from it; a map needs only the cells' ranges).

        Returns the cells whose estimate flag changed and their new flags.
        """
        if self.form is None:
            return self.numpy_update(cells, ranges, np.isin(cells, report_cells))
        whole, state, marks = self.form, self.state, self.estimate_mask
        args = (*whole, state, marks, cells, ranges, report_cells, self.tau)
        b = self._bound_update  # as the rewards' (see rewards_at)
        if (b is not None and b[0] is whole and b[1] is state and b[2] is marks
                and c_vector(cells, np.int64) and c_vector(ranges, np.float64)
                and c_vector(report_cells, np.int64)):  # fmt: skip
            out = b[3](*args)
        else:
            out = apply_report_cells(*args)
            if (c_vector(cells, np.int64) and c_vector(ranges, np.float64)
                    and c_vector(report_cells, np.int64)):  # fmt: skip
                entry = compiled_for(apply_report_cells, args) or apply_report_cells
                self._bound_update = (whole, state, marks, entry)
        return self._account(*out)

    def update(
        self, cells: NDArray[np.int64], ranges: NDArray[np.float64], report: NDArray[np.bool_]
    ) -> tuple[NDArray[np.int64], NDArray[np.bool_]]:
        """:meth:`update_reports` with the measurement as a flag per sensing-area cell."""
        if self.form is None:
            return self.numpy_update(cells, ranges, np.asarray(report, dtype=bool))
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

    def reward_of_scans(
        self,
        scans: Scans,
        times: list[float] | None = None,
        poses: list[tuple[float, float]] | None = None,
    ) -> float:
        """Reward of one action with several scans, applied in order (SPEC §5).

        The default looks ahead scan by scan with the hypothesised measurement of
        :meth:`hypothesis`; Bayes with the exact expectation overrides it. ``times`` and
        ``poses`` (each scan's time and position) are for beliefs of moving targets; a map
        ignores them.
        """
        union = np.unique(np.concatenate([c for c, _ in scans]))
        state = self.state[:, union].copy()
        before = float(np.sum(self.uncertainty(state)))
        checking = self.capabilities().reward == "checking"
        total = 0.0
        for cells, ranges in scans:
            pos = np.searchsorted(union, cells)
            sub = state[:, pos]
            params = self.params(ranges)
            if checking:  # each scan's checking gain, the state advanced by the hypothesis
                total += float(np.sum(self.cell_gains(sub, params)))
            new, _ = self.posterior(sub, self.hypothesis(sub), params)
            state[:, pos] = new
        if checking:
            return total / self.n_active
        return (before - float(np.sum(self.uncertainty(state)))) / self.n_active

    def transit_goal(
        self, rewards: NDArray[np.float64], times: NDArray[np.float64]
    ) -> NDArray[np.float64] | None:
        """Where to fly when no action is worth its scan (SPEC §12.5): a point per action
        ``(n_actions, 2)`` (the planner takes the admissible action whose end pose is nearest
        its point), or None (the default: fly the best reward). Asked only of beliefs whose
        :meth:`capabilities` say ``moving``."""
        return None

    def datum(self, t: float) -> tuple[float, float] | None:
        """Where a moving object is expected at time ``t`` (SPEC §12.5: the ensemble's
        weighted mean, the centre of an expanding square); None for a map of static
        targets."""
        return None

    def region(self, t: float, level: float) -> NDArray[np.int64] | None:
        """The smallest set of cells that holds ``level`` of the unlocated mass at time
        ``t`` (SPEC §12.5: the lawnmower's 90 % region); None for a map of static targets."""
        return None

    def hypothesis(self, state: NDArray[np.float64]) -> NDArray[np.bool_]:
        """The single hypothesised measurement: a report where ``presence > zeta`` (eq. 17)."""
        return self.presence(state) > self.zeta

    def maps(self) -> dict[str, NDArray[np.float64]]:
        """Named full maps for figures and export."""
        return {name: self.state[i] for i, name in enumerate(self.variables)}

    # -- the NumPy path: NumPy-only beliefs run on it; for compiled ones it is the oracle ---
    def numpy_rewards(
        self, ex: NDArray[np.float64], ey: NDArray[np.float64], admissible: NDArray[np.bool_]
    ) -> NDArray[np.float64]:
        """:meth:`rewards_at` computed with the NumPy functions."""
        cells, ranges, valid = self.grid.disks(ex, ey, self.max_range_m, self.altitude_m)
        valid &= np.asarray(admissible, dtype=bool)[:, None]
        group, slot = np.nonzero(valid)
        cells, ranges = cells[group, slot], ranges[group, slot]
        gain = self.cell_gains(self.state[:, cells], self.params(ranges))
        return np.bincount(group, weights=gain, minlength=ex.shape[0]) / self.n_active

    def cell_gains(self, state: NDArray[np.float64], params: Params) -> NDArray[np.float64]:
        """Per-cell reward of one scan (NumPy): the expected or hypothesised decrease of u."""
        return self.uncertainty(state) - self.expected_uncertainty(state, params)

    def numpy_update(
        self, cells: NDArray[np.int64], ranges: NDArray[np.float64], report: NDArray[np.bool_]
    ) -> tuple[NDArray[np.int64], NDArray[np.bool_]]:
        """:meth:`update` computed with the NumPy functions; the same return."""
        old = self.state[:, cells]
        new, impossible = self.posterior(old, report, self.params(ranges))
        self.impossible += int(np.count_nonzero(impossible))
        self.u_sum += float(np.sum(self.uncertainty(new)) - np.sum(self.uncertainty(old)))
        self.state[:, cells] = new
        est = self.is_estimate(new)
        was = self.estimate_mask[cells]
        self.n_estimates += int(np.count_nonzero(est)) - int(np.count_nonzero(was))
        self.estimate_mask[cells] = est
        changed = est != was
        return np.asarray(cells, dtype=np.int64)[changed], est[changed]
