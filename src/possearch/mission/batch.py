"""Simulated missions: the truth simulator drives the stepper (SPEC §1, §7.1, §10.5).

:func:`run_mission` is a short loop over :class:`~possearch.mission.stepper.Mission`; it
holds no equation and no mission state of its own. A fleet of N drones shares one belief:
in each decision step the drones, in index order, plan on the shared state as it is then,
fly one action and scan, and each scan updates the state before the next drone plans
(sequential greedy, SPEC §10.5). Estimates and OSPA are computed once per step, after all
drones. With one drone this is the 0.1 mission. :func:`fly` adds the seeded streams of
run ``run`` (SPEC §7.1).
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np
from numpy.typing import NDArray

from possearch.config.schema import Scenario
from possearch.methods import parse_method
from possearch.mission.stepper import Mission, OnStep
from possearch.planning.base import Planner
from possearch.records import MissionResult, Pose
from possearch.seeding import drone_sensing, streams
from possearch.world import targets as world_targets
from possearch.world.build import world
from possearch.world.drift import Ensemble
from possearch.world.sensor import Scan, Simulator


def place_targets(rng: np.random.Generator, scenario: Scenario) -> NDArray[np.float64]:
    """True target positions of a scenario, shape ``(count, 2)`` (SPEC §7, §10.3)."""
    t = scenario.targets
    return world_targets.place(rng, world(scenario).grid, t.count, t.placement, t.corner_m)


def draw_truth(
    rng: np.random.Generator, scenario: Scenario, steps: int | None = None
) -> tuple[NDArray[np.float64] | Ensemble, NDArray[np.int64]]:
    """The truth of a run: target positions, or for a drift scenario the objects' sample
    paths (SPEC §12.2) with the ensemble-file trajectories they were taken from."""
    w = world(scenario)
    if w.drift is None:
        return place_targets(rng, scenario), np.zeros(0, dtype=np.int64)
    n = steps if steps is not None else scenario.search.max_steps
    horizon = n * float(np.max(w.actions.duration))
    return w.drift.truth(rng, scenario.targets.count, horizon)


def start_poses(
    scenario: Scenario, jitter_rng: np.random.Generator | None = None
) -> NDArray[np.float64]:
    """Every drone's start ``(x, y, heading)``, jittered when ``start_jitter_*`` are set."""
    d = scenario.drone
    return world_targets.jitter(
        world(scenario).start_poses(),
        world(scenario).grid,
        d.start_jitter_m,
        math.radians(d.start_jitter_deg),
        jitter_rng,
    )


def start_pose(scenario: Scenario, jitter_rng: np.random.Generator | None = None) -> Pose:
    """The first drone's start pose (the 0.1 single-drone API)."""
    x, y, th = start_poses(scenario, jitter_rng)[0]
    return Pose(float(x), float(y), float(th))


def run_mission(
    scenario: Scenario,
    method: str,
    targets: NDArray[np.float64] | Ensemble,
    rng: np.random.Generator | Sequence[np.random.Generator],
    starts: NDArray[np.float64] | Pose | None = None,
    steps: int | None = None,
    planner: Planner | None = None,
    planner_rng: np.random.Generator | None = None,
    stop_epsilon: float | None = None,
    on_step: OnStep | None = None,
    belief_rng: np.random.Generator | None = None,
    exclude: NDArray[np.int64] | None = None,
) -> MissionResult:
    """Fly one mission of ``method`` (``BELIEF[:PLANNER]``) against the given ``targets``:
    the simulator (SPEC §2) drives a :class:`~possearch.mission.stepper.Mission`.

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
    if isinstance(starts, Pose):
        starts = np.array([[starts.x, starts.y, starts.theta]])
    mission = Mission(scenario, method, targets, starts, steps, planner, planner_rng,
                      stop_epsilon, on_step, belief_rng, exclude)  # fmt: skip
    n_drones = mission.n_drones
    if isinstance(rng, np.random.Generator):
        rngs = [rng, *rng.spawn(n_drones - 1)] if n_drones > 1 else [rng]
    else:
        rngs = list(rng)
    if len(rngs) != n_drones:
        raise ValueError(f"{len(rngs)} sensing streams for {n_drones} drones")
    simulator = Simulator(mission.grid, world(scenario).truth)
    while not mission.done:
        mission.begin_step()
        for i in range(n_drones):
            if mission.at_home(i):
                mission.hold(i)
                continue
            plan = mission.plan(i)
            poses = mission.scan_poses(i, plan)
            if mission.truth is None:  # targets that stand still
                scans = [simulator.scan(rngs[i], x, y, mission.targets) for x, y, _ in poses]
            else:  # a drifting truth, sensed where it is at each scan's time (SPEC §12.2)
                scans = [simulator.scan(rngs[i], x, y, mission.truth_at(t))
                         for (x, y, _), t in zip(poses, mission.scan_times(i, plan),
                                                 strict=True)]  # fmt: skip
            mission.apply(i, plan, scans)
        mission.end_step()
    return mission.result()


def fly(
    scenario: Scenario, method: str, seed: int, run: int = 0, steps: int | None = None, **kw
) -> MissionResult:
    """One mission of ``method`` on run ``run`` of seed ``seed``, with its own streams."""
    name = parse_method(method).name
    s = streams(seed, run, name)
    targets, exclude = draw_truth(s.targets, scenario, steps)
    starts = start_poses(scenario, s.jitter)
    sensing = [s.sensing] + [drone_sensing(seed, run, name, d) for d in range(1, len(starts))]
    return run_mission(
        scenario,
        name,
        targets,
        sensing,
        starts=starts,
        steps=steps,
        planner_rng=s.planner,
        belief_rng=s.belief,
        exclude=exclude,
        **kw,
    )


def fly_open_loop(
    scenario: Scenario, method: str, seed: int = 0, steps: int | None = None,
    on_step: OnStep | None = None,
) -> MissionResult:  # fmt: skip
    """The path ``method`` flies when nothing is reported (SPEC §11.3, ``possearch plan``):
    its mission from the configured starts (no jitter) with no target and no false alarm;
    every scan is report-free, and the belief still models F (its maps and rewards are
    those of a mission that saw nothing). The planner's stream is run 0's of ``seed``
    (only ``mcts`` draws from it); no target or sensing stream is used."""
    name = parse_method(method).name
    mission = Mission(scenario, name, np.zeros((0, 2)), None, steps,
                      planner_rng=streams(seed, 0, name).planner, stop_epsilon=0.0,
                      on_step=on_step)  # fmt: skip
    simulator = Simulator(mission.grid, world(scenario).truth)
    nothing = np.zeros(0, dtype=np.int64)
    none_detected = np.zeros(0, dtype=bool)
    while not mission.done:
        mission.begin_step()
        for i in range(mission.n_drones):
            if mission.at_home(i):
                mission.hold(i)
                continue
            plan = mission.plan(i)
            scans = []
            for x, y, _ in mission.scan_poses(i, plan):
                cells, ranges = simulator.sensing_area(x, y)
                scans.append(Scan(cells, ranges, nothing, none_detected))
            mission.apply(i, plan, scans)
        mission.end_step()
    return mission.result()
