"""One search mission: plan -> move -> sense -> update -> estimate (SPEC §1, §10.5).

:func:`run_mission` composes the models; it holds no equation of its own. A fleet of N
drones shares one belief: in each decision step the drones, in index order, plan on the
shared state as it is then, fly one action and scan, and each scan updates the state
before the next drone plans (sequential greedy, SPEC §10.5). Estimates and OSPA are
computed once per step, after all drones. With one drone this is the 0.1 mission.

Its cost per step depends on the sensing area and the number of estimates, never on the
number of cells: the information measure, the estimate set and the true-positive count
are all kept incrementally.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence

import numpy as np
from numpy.typing import NDArray

from possearch.assignment import IncrementalOSPA
from possearch.belief.base import GridBelief
from possearch.config.scenario import Scenario
from possearch.methods import check_tau_keys, make_belief, make_planner, parse_method
from possearch.planning.base import Planner, PlanView
from possearch.records import INT_COLUMNS, STEP_COLUMNS, MissionResult, Pose
from possearch.seeding import drone_sensing, streams
from possearch.world import targets as world_targets
from possearch.world.grid import Grid
from possearch.world.motion import coordinated_turn
from possearch.world.sensor import Simulator


def place_targets(rng: np.random.Generator, scenario: Scenario) -> NDArray[np.float64]:
    """True target positions of a scenario, shape ``(count, 2)`` (SPEC §7, §10.3)."""
    t = scenario.targets
    return world_targets.place(rng, scenario.grid, t.count, t.placement, t.corner_m)


def start_poses(
    scenario: Scenario, jitter_rng: np.random.Generator | None = None
) -> NDArray[np.float64]:
    """Every drone's start ``(x, y, heading)``, jittered when ``start_jitter_*`` are set."""
    d = scenario.drone
    return world_targets.jitter(
        scenario.start_poses(),
        scenario.grid,
        d.start_jitter_m,
        math.radians(d.start_jitter_deg),
        jitter_rng,
    )


def start_pose(scenario: Scenario, jitter_rng: np.random.Generator | None = None) -> Pose:
    """The first drone's start pose (the 0.1 single-drone API)."""
    x, y, th = start_poses(scenario, jitter_rng)[0]
    return Pose(float(x), float(y), float(th))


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


OnStep = Callable[[int, GridBelief, NDArray[np.float64]], None]


def run_mission(
    scenario: Scenario,
    method: str,
    targets: NDArray[np.float64],
    rng: np.random.Generator | Sequence[np.random.Generator],
    starts: NDArray[np.float64] | Pose | None = None,
    steps: int | None = None,
    planner: Planner | None = None,
    planner_rng: np.random.Generator | None = None,
    stop_epsilon: float | None = None,
    on_step: OnStep | None = None,
) -> MissionResult:
    """Fly one mission of ``method`` (``BELIEF[:PLANNER]``) against the given ``targets``.

    Parameters
    ----------
    rng : the sensing stream (detections, noise, false alarms): one per drone, or one
        generator for drone 0 from which the other drones' streams are spawned
    starts : ``(n_drones, 3)`` start poses (default: the configured ones, no jitter); a
        :class:`Pose` for one drone
    steps : number of decision steps (default ``search.max_steps``)
    planner : overrides the method's planner; ``planner_rng`` is its stream
    stop_epsilon : stop when the information gain of a step is below it (SPEC §4.4);
        default ``search.stop_epsilon``; 0 turns the rule off
    on_step : called after each step with ``(k, belief, poses)`` (figures, animation)
    """
    m = parse_method(method)
    check_tau_keys(scenario)
    grid = scenario.grid
    actions = scenario.drone.actions
    speed = scenario.drone.speed_mps
    belief = make_belief(scenario, m)
    planner = planner or make_planner(scenario, m)
    if planner_rng is None:
        planner_rng = np.random.default_rng(0)
    simulator = Simulator(grid, scenario.truth)
    if starts is None:
        starts = scenario.start_poses()
    elif isinstance(starts, Pose):
        starts = np.array([[starts.x, starts.y, starts.theta]])
    poses = np.array(starts, dtype=np.float64).reshape(-1, 3)
    start_copy = poses.copy()
    n_drones = poses.shape[0]
    if isinstance(rng, np.random.Generator):
        rngs = [rng, *rng.spawn(n_drones - 1)] if n_drones > 1 else [rng]
    else:
        rngs = list(rng)
    if len(rngs) != n_drones:
        raise ValueError(f"{len(rngs)} sensing streams for {n_drones} drones")
    fleet = scenario.fleet
    # independent coordination: each drone plans on a map of its own scans (SPEC §10.5)
    own = (
        [make_belief(scenario, m) for _ in range(n_drones)]
        if fleet.coordination == "independent" and n_drones > 1
        else None
    )
    k_max = steps if steps is not None else scenario.search.max_steps
    eps = scenario.search.stop_epsilon if stop_epsilon is None else stop_epsilon
    tracker = EstimateTracker(grid, targets, scenario.ospa.cutoff_m, scenario.ospa.order)
    tracker.reset_from(belief.estimate_mask)
    detected = np.zeros(targets.shape[0], dtype=bool)
    records: list[tuple] = []  # one tuple per drone per step, in STEP_COLUMNS order
    paths: list[list[tuple[float, float]]] = [[(float(x), float(y))] for x, y, _ in poses]
    clock = [0.0] * n_drones  # each drone's flight time, s
    single_scan = actions.scan_interval_s <= 0.0
    tie = scenario.search.tie_tolerance
    pl = scenario.planner
    reach = pl.reach_steps if pl.admissibility == "reachable" else 0
    for k in range(1, k_max + 1):
        info_before = belief.information
        drone_rows = []
        for i in range(n_drones):
            view_poses = poses.copy()
            view_poses.setflags(write=False)
            view = PlanView(
                grid,
                view_poses,
                i,
                speed,
                actions,
                belief if own is None else own[i],
                tie,
                fleet.min_separation_m,
                reach,
            )
            plan = planner.plan(view, planner_rng)
            a = plan.action
            x, y, th = poses[i].tolist()
            omega = float(actions.omega[a])
            duration = float(actions.duration[a])
            if single_scan:
                ex, ey, eth = actions.end_poses(x, y, th, speed)
                sx, sy, sth = ex[a : a + 1], ey[a : a + 1], eth[a : a + 1]
            else:
                sx, sy, sth = coordinated_turn(x, y, th, speed, omega, actions.scan_times(duration))
            n_reports = 0
            for j in range(sx.shape[0]):
                px, py = float(sx[j]), float(sy[j])
                scan = simulator.scan(rngs[i], px, py, targets)
                detected |= scan.detected
                n_reports += scan.report_cells.size
                flipped, now = belief.update_reports(
                    scan.fov_cells, scan.fov_ranges, scan.report_cells
                )
                tracker.apply(flipped, now)
                if own is not None:
                    own[i].update_reports(scan.fov_cells, scan.fov_ranges, scan.report_cells)
                paths[i].append((px, py))
            end_x, end_y, end_th = float(sx[-1]), float(sy[-1]), float(sth[-1])
            poses[i] = (end_x, end_y, end_th)
            clock[i] += duration
            heading = (end_th + math.pi) % (2.0 * math.pi) - math.pi
            drone_rows.append(
                (
                    k,
                    i,
                    clock[i],
                    end_x,
                    end_y,
                    heading,
                    omega,
                    duration,
                    n_reports,
                    plan.evaluations,
                )
            )
        n_est = len(tracker.cells)
        fleet_row = (
            n_est,
            tracker.tp,
            n_est - tracker.tp,
            int(np.count_nonzero(detected)),
            belief.information,
            tracker.ospa,
            belief.impossible,
            max(clock),
        )
        records.extend(row + fleet_row for row in drone_rows)
        if on_step is not None:
            on_step(k, belief, poses.copy())
        if eps > 0 and info_before - belief.information < eps:
            break
    by_column = list(zip(*records, strict=True)) if records else [()] * len(STEP_COLUMNS)
    columns = {
        c: np.asarray(v, dtype=np.int64 if c in INT_COLUMNS else np.float64)
        for c, v in zip(STEP_COLUMNS, by_column, strict=True)
    }
    return MissionResult(
        m.name, columns, targets, start_copy, belief, grid, [np.asarray(p) for p in paths]
    )


def fly(
    scenario: Scenario, method: str, seed: int, run: int = 0, steps: int | None = None, **kw
) -> MissionResult:
    """One mission of ``method`` on run ``run`` of seed ``seed``, with its own streams."""
    name = parse_method(method).name
    s = streams(seed, run, name)
    targets = place_targets(s.targets, scenario)
    starts = start_poses(scenario, s.jitter)
    sensing = [s.sensing] + [drone_sensing(seed, run, name, d) for d in range(1, len(starts))]
    return run_mission(
        scenario, name, targets, sensing, starts=starts, steps=steps, planner_rng=s.planner, **kw
    )
