"""One search mission: plan -> move -> sense -> update -> estimate (SPEC §1).

:func:`run_mission` composes the models; it holds no equation of its own. Its cost per
step depends on the sensing area and the number of estimates, never on the number of
cells of S (issue 6): the information measure, the estimate set and the true-positive
count are all kept incrementally.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from possearch.assignment import IncrementalOSPA
from possearch.belief.base import GridBelief
from possearch.grid import Grid
from possearch.methods import make_belief
from possearch.motion import coordinated_turn
from possearch.planner import GreedyPlanner, Planner, PlanView
from possearch.scenario import Scenario
from possearch.sensor import scan_in_area

#: per-step columns, in output order (SPEC §6; issue 2)
STEP_COLUMNS: tuple[str, ...] = (
    "k",
    "time_s",
    "x_m",
    "y_m",
    "heading_rad",
    "turn_rate_rad_s",
    "duration_s",
    "n_reports",
    "n_estimates",
    "true_positives",
    "false_positives",
    "targets_detected",
    "information",
    "ospa_m",
    "impossible",
)
INT_COLUMNS = frozenset(
    {
        "k",
        "n_reports",
        "n_estimates",
        "true_positives",
        "false_positives",
        "targets_detected",
        "impossible",
    }
)


def place_targets(rng: np.random.Generator, scenario: Scenario) -> NDArray[np.float64]:
    """True target positions, shape ``(count, 2)``, metres (SPEC §7).

    ``corners``: ``ceil(count/2)`` in the north-west and the rest in the south-east corner
    square of side ``corner_m``; ``uniform``: anywhere in S. Distinct cells, positions
    uniform inside their cells.
    """
    g = scenario.grid
    t = scenario.targets
    if t.placement == "uniform":
        cells = rng.choice(g.n_cells, size=t.count, replace=False)
    else:
        k = round(t.corner_m / g.cell_m)
        n_nw = math.ceil(t.count / 2)
        parts = []
        for n, ix0, iy0 in ((n_nw, 0, g.ny - k), (t.count - n_nw, g.nx - k, 0)):
            local = rng.choice(k * k, size=n, replace=False)
            parts.append((iy0 + local // k) * g.nx + ix0 + local % k)
        cells = np.concatenate(parts)
    cells = np.asarray(cells, dtype=np.int64)
    offset = rng.random((cells.size, 2))
    ix, iy = cells % g.nx, cells // g.nx
    return np.column_stack([(ix + offset[:, 0]) * g.cell_m, (iy + offset[:, 1]) * g.cell_m])


@dataclass
class Pose:
    x: float
    y: float
    theta: float


def start_pose(scenario: Scenario, jitter_rng: np.random.Generator | None = None) -> Pose:
    """The configured start pose, jittered when ``start_jitter_m/deg`` are set (SPEC §7).

    A jittered position is clipped into S so the mission can start.
    """
    d = scenario.drone
    x, y, th = d.start_x_m, d.start_y_m, math.radians(d.start_heading_deg)
    if jitter_rng is not None and (d.start_jitter_m > 0 or d.start_jitter_deg > 0):
        z = jitter_rng.standard_normal(3)
        g = scenario.grid
        x = float(np.clip(x + d.start_jitter_m * z[0], 0.0, g.width_m))
        y = float(np.clip(y + d.start_jitter_m * z[1], 0.0, g.height_m))
        th = th + math.radians(d.start_jitter_deg) * float(z[2])
    return Pose(x, y, th)


@dataclass
class MissionResult:
    """What one mission produced: per-step columns, the trajectory, the final belief."""

    method: str
    columns: dict[str, NDArray]
    targets: NDArray[np.float64]
    start: Pose
    belief: GridBelief
    grid: Grid
    path: NDArray[np.float64] = field(default_factory=lambda: np.zeros((0, 2)))

    @property
    def n_steps(self) -> int:
        return int(self.columns["k"].size)

    def final(self) -> dict[str, float | int]:
        return {c: _scalar(self.columns[c][-1]) for c in STEP_COLUMNS} if self.n_steps else {}


def _scalar(v: object) -> float | int:
    return int(v) if isinstance(v, np.integer) else float(v)  # type: ignore[arg-type]


class EstimateTracker:
    """The estimate set, its true positives and its OSPA, kept incrementally.

    OSPA follows the estimate set through :class:`~possearch.assignment.IncrementalOSPA`,
    which repairs the optimal assignment after each change instead of solving it afresh.
    """

    def __init__(self, grid: Grid, targets: NDArray[np.float64], cutoff: float, order: float):
        self.grid = grid
        self.targets = targets
        self.target_cells = {int(c) for c in grid.cell_of(targets[:, 0], targets[:, 1])}
        self.cells: set[int] = set()
        self.tp = 0
        self._ospa = IncrementalOSPA(targets, cutoff, order)

    def reset_from(self, mask: NDArray[np.bool_]) -> None:
        on = np.nonzero(mask)[0]
        self.apply(on, np.ones(on.size, dtype=bool))

    def apply(self, flipped: NDArray[np.int64], now: NDArray[np.bool_]) -> None:
        if flipped.size == 0:
            return
        added = []
        for c, on in zip(flipped.tolist(), now.tolist(), strict=True):
            if on:
                self.cells.add(c)
                self.tp += c in self.target_cells
                added.append(c)
            else:
                self.cells.discard(c)
                self.tp -= c in self.target_cells
                self._ospa.remove(c)
        if added:
            self._ospa.add_many(added, self.grid.cell_centre(np.asarray(added, dtype=np.int64)))

    @property
    def ospa(self) -> float:
        return self._ospa.value


def _compiled_scan(rng, grid, x, y, targets, truth, true_pd, fov_cells):
    """:func:`possearch.sensor.scan_in_area` with the same draws, in one compiled call."""
    from possearch.kernels import scan_reports

    n_t = targets.shape[0]
    u = rng.random(n_t)
    noise = rng.standard_normal((2, n_t))
    fa_u = rng.random(fov_cells.shape[0])
    tab, h, t = true_pd.tab_a, true_pd.ha, true_pd.ta
    return scan_reports(
        x,
        y,
        targets,
        tab,
        h,
        t,
        truth.max_range_m,
        truth.altitude_m,
        truth.sigma_range_m,
        truth.sigma_bearing_rad,
        u,
        noise,
        fa_u,
        truth.false_alarm,
        fov_cells,
        grid.nx,
        grid.ny,
        grid.cell_m,
    )


def run_mission(
    scenario: Scenario,
    method: str,
    targets: NDArray[np.float64],
    rng: np.random.Generator,
    start: Pose | None = None,
    steps: int | None = None,
    planner: Planner | None = None,
    stop_epsilon: float | None = None,
    on_step: Callable[[int, GridBelief, Pose], None] | None = None,
    engine: str = "auto",
) -> MissionResult:
    """Fly one mission of ``method`` against the given true ``targets``.

    Parameters
    ----------
    rng : the sensing stream (detections, noise, false alarms)
    start : start pose (default: the configured one, no jitter)
    steps : number of decision steps (default ``search.max_steps``)
    stop_epsilon : stop when the information gain of a step is below it (SPEC §4.4);
        default ``search.stop_epsilon``; 0 turns the rule off
    on_step : called after each step with ``(k, belief, pose)`` (figures, animation)
    engine : ``"auto"``, ``"numba"`` or ``"numpy"`` (see :func:`possearch.make_belief`)
    """
    grid = scenario.grid
    truth = scenario.truth
    actions = scenario.drone.actions
    belief = make_belief(scenario, method, engine)
    planner = planner or GreedyPlanner()
    pose = start or start_pose(scenario)
    start_copy = Pose(pose.x, pose.y, pose.theta)
    k_max = steps if steps is not None else scenario.search.max_steps
    eps = scenario.search.stop_epsilon if stop_epsilon is None else stop_epsilon
    tracker = EstimateTracker(grid, targets, scenario.ospa.cutoff_m, scenario.ospa.order)
    tracker.reset_from(belief.estimate_mask)
    detected = np.zeros(targets.shape[0], dtype=bool)
    true_pd = None
    if belief.engine == "numba":
        from possearch.kernels import curve_pair

        true_pd = curve_pair(truth.pd, truth.max_range_m)
    records: list[tuple] = []  # one tuple per step, in STEP_COLUMNS order
    path = [(pose.x, pose.y)]
    time_s = 0.0
    speed = scenario.drone.speed_mps
    single_scan = actions.scan_interval_s <= 0.0
    for k in range(1, k_max + 1):
        view = PlanView(
            grid,
            pose.x,
            pose.y,
            pose.theta,
            speed,
            actions,
            belief,
            truth.max_range_m,
            truth.altitude_m,
            scenario.search.tie_tolerance,
        )
        a = planner.plan(view)
        omega = float(actions.omega[a])
        duration = float(actions.duration[a])
        info_before = belief.information
        n_reports = 0
        if single_scan:
            ex, ey, eth = actions.end_poses(pose.x, pose.y, pose.theta, speed)
            sx, sy, sth = ex[a : a + 1], ey[a : a + 1], eth[a : a + 1]
        else:
            sx, sy, sth = coordinated_turn(
                pose.x, pose.y, pose.theta, speed, omega, actions.scan_times(duration)
            )
        for i in range(sx.shape[0]):
            px, py = float(sx[i]), float(sy[i])
            fov_cells, fov_ranges = belief.sensing_area(
                grid, px, py, truth.max_range_m, truth.altitude_m
            )
            if true_pd is not None:
                report_cells, seen = _compiled_scan(
                    rng, grid, px, py, targets, truth, true_pd, fov_cells
                )
            else:
                scan = scan_in_area(rng, grid, px, py, targets, truth, fov_cells, fov_ranges)
                report_cells, seen = scan.report_cells, scan.detected
            detected |= seen
            n_reports += report_cells.size
            flipped, now = belief.update_reports(fov_cells, fov_ranges, report_cells)
            tracker.apply(flipped, now)
            path.append((px, py))
        pose = Pose(float(sx[-1]), float(sy[-1]), float(sth[-1]))
        time_s += duration
        n_est = len(tracker.cells)
        records.append(
            (
                k,
                time_s,
                pose.x,
                pose.y,
                (pose.theta + math.pi) % (2.0 * math.pi) - math.pi,
                omega,
                duration,
                n_reports,
                n_est,
                tracker.tp,
                n_est - tracker.tp,
                int(np.count_nonzero(detected)),
                belief.information,
                tracker.ospa,
                belief.impossible,
            )
        )
        if on_step is not None:
            on_step(k, belief, pose)
        if eps > 0 and info_before - belief.information < eps:
            break
    by_column = list(zip(*records, strict=True)) if records else [()] * len(STEP_COLUMNS)
    columns = {
        c: np.asarray(v, dtype=np.int64 if c in INT_COLUMNS else np.float64)
        for c, v in zip(STEP_COLUMNS, by_column, strict=True)
    }
    return MissionResult(method, columns, targets, start_copy, belief, grid, np.asarray(path))
