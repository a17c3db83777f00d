"""What every planner shares: the view it plans on, its answer, admissibility, the tie rule.

A planner is anything with ``plan(view, rng) -> Plan`` (SPEC §10.2). The view is frozen
and holds everything a planner may look at: the area, every drone's pose, which drone is
planning, the action set and the belief (a planner that looks ahead works on
``view.belief.copy()``, never on the belief itself). ``rng`` is the planner's own seeded
stream; budgets are counts, never seconds.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import NamedTuple, Protocol

import numpy as np
from numpy.typing import NDArray

from possearch.belief.base import GridBelief
from possearch.planning._kernels import choose, inside, reachable_mask
from possearch.world.airspace import Airspace, kernel_args
from possearch.world.grid import Grid
from possearch.world.motion import ActionSet


class PlanView(NamedTuple):
    """What a planner may look at (immutable; a NamedTuple, cheap to make every step).

    ``poses``: read-only ``(n_drones, 3)`` array of ``(x, y, heading)`` as they are when
    drone ``drone`` plans (lower-indexed drones have already moved this step).
    """

    grid: Grid
    poses: NDArray[np.float64]
    drone: int
    speed: float
    actions: ActionSet
    belief: GridBelief
    tie_tolerance: float
    min_separation_m: float = 0.0
    #: ``planner.admissibility = "reachable"``: an action is admissible only if this many
    #: further actions can keep the drone inside S (SPEC §10.7); 0 = the rule of SPEC §5
    reach_steps: int = 0
    #: the no-fly zones (SPEC §11.3): an action whose flyable polyline meets one is not
    #: admissible; None without zones
    airspace: Airspace | None = None
    #: endurance (SPEC §11.3): the planning drone's flight time left (s) and the bound on its
    #: time home from a point; an action fits if its duration plus the bound from its end
    #: pose is within the time left. None without endurance
    return_bound: (
        Callable[[NDArray[np.float64], NDArray[np.float64]], NDArray[np.float64]] | None
    ) = None
    time_left_s: float = math.inf
    #: the planning drone's clock (s since the start): a scan of action a is made at
    #: ``clock + duration[a]`` (a belief of moving targets reads itself then, SPEC §12.5)
    clock: float = 0.0

    @property
    def x(self) -> float:
        return float(self.poses[self.drone, 0])

    @property
    def y(self) -> float:
        return float(self.poses[self.drone, 1])

    @property
    def theta(self) -> float:
        return float(self.poses[self.drone, 2])


@dataclass(frozen=True)
class Plan:
    """A planner's answer: the action to fly, and how many candidates it scored."""

    action: int
    evaluations: int


class Planner(Protocol):
    def plan(self, view: PlanView, rng: np.random.Generator) -> Plan: ...


def choose_action(
    rewards: NDArray[np.float64],
    admissible: NDArray[np.bool_],
    fallback_distance: NDArray[np.float64],
    tie_tolerance: float = 1e-9,
) -> int:
    """Index of the action to fly (SPEC §5); the NumPy reference of the compiled rule.

    Among admissible actions, rewards within ``tie_tolerance * |best|`` of the best count
    as equal and the first of them (in action order) wins. If no action is admissible,
    the one whose end pose is nearest the centre of S (first on ties).
    """
    if not admissible.any():
        return int(np.argmin(fallback_distance))
    r = np.where(admissible, rewards, -np.inf)
    best = float(np.max(r))
    return int(np.argmax(r >= best - tie_tolerance * abs(best)))


def separated(view: PlanView, xs: NDArray[np.float64], ys: NDArray[np.float64]) -> NDArray:
    """True where a scan pose keeps ``min_separation_m`` from every other drone's current
    pose (SPEC §10.5); all True without the option or another drone."""
    if view.min_separation_m <= 0.0 or view.poses.shape[0] == 1:
        return np.ones(np.shape(xs), dtype=bool)
    others = np.delete(view.poses[:, :2], view.drone, axis=0)
    d = np.hypot(xs[..., None] - others[:, 0], ys[..., None] - others[:, 1])
    return np.all(d >= view.min_separation_m, axis=-1)


def end_poses(
    view: PlanView,
) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64], NDArray[np.bool_]]:
    """End pose of every action from the planning drone's pose, and its admissibility
    (the end pose inside S and, in a fleet, separated from the other drones; SPEC §5,
    §10.5; with ``reach_steps``, also able to stay inside S that many actions more, §10.7;
    with no-fly zones, its flyable polyline clear of them, §11.3)."""
    ex, ey, eth = view.actions.end_poses(view.x, view.y, view.theta, view.speed)
    g = view.grid
    admissible = inside(ex, ey, g.width_m, g.height_m)
    if view.airspace is not None:
        admissible &= view.airspace.clear(view.x, view.y, view.theta)
    if view.return_bound is not None:
        admissible &= view.actions.duration + view.return_bound(ex, ey) <= view.time_left_s
    if view.min_separation_m > 0.0:
        admissible &= separated(view, ex, ey)
    if view.reach_steps > 0:
        half, chord = view.actions.turn_constants(view.speed)
        r_left, r_right = view.actions.orbit_radii(view.speed)
        admissible = reachable_mask(ex, ey, eth, admissible, half, chord, view.reach_steps,
                                    g.width_m, g.height_m, r_left, r_right,
                                    *zone_args(view))  # fmt: skip
    return ex, ey, eth, admissible


def zone_args(view: PlanView) -> tuple[NDArray[np.float64], NDArray[np.float64],
                                        NDArray[np.int64], NDArray[np.float64]]:  # fmt: skip
    """The view's no-fly zones as the compiled kernels take them
    (:func:`possearch.world.airspace.kernel_args`)."""
    return kernel_args(view.airspace)


def scan_times(view: PlanView) -> NDArray[np.float64]:
    """The time of each action's (last) scan from the planning drone's clock."""
    return view.clock + np.asarray(view.actions.duration, dtype=np.float64)


def scan_rewards(view: PlanView, ex, ey, admissible) -> NDArray[np.float64]:
    """The belief's reward of one scan at each end pose; a belief of moving targets is told
    the scans' times (a belief from outside that models none keeps its 0.3 signature)."""
    b = view.belief
    if b.capabilities().moving:
        return b.rewards_at(ex, ey, admissible, scan_times(view))
    return b.rewards_at(ex, ey, admissible)


def sequence_reward(belief, scans, times, poses) -> float:
    """``reward_of_scans`` of a sequence, told the scans' times and poses when the belief
    models moving targets (one from outside that models none keeps its 0.3 signature)."""
    if belief.capabilities().moving:
        return float(belief.reward_of_scans(scans, times, poses))
    return float(belief.reward_of_scans(scans))


def transit_plan(view: PlanView, ex, ey, admissible) -> Plan | None:
    """SPEC §12.5's transit rule for planners that look further than one step: with a
    belief of moving targets whose best single scan is not worth it, the action towards the
    mass (as the greedy planner does); None otherwise (maps of static targets: at no cost)."""
    b = view.belief
    if not b.capabilities().moving or not np.any(admissible):
        return None
    times = scan_times(view)
    single = b.rewards_at(ex, ey, admissible, times)
    goal = b.transit_goal(np.where(admissible, single, 0.0), times)
    if goal is None:
        return None
    return Plan(transit(view, goal, ex, ey, admissible), int(np.count_nonzero(admissible)))


def transit(view: PlanView, goal: NDArray[np.float64], ex, ey, admissible) -> int:
    """The admissible action whose end pose is nearest its goal point (SPEC §12.5's
    transit; first on ties); nothing admissible: SPEC §5's fallback."""
    if not np.any(admissible):
        return pick(view, np.zeros(len(ex)), ex, ey, admissible)
    d = np.hypot(np.asarray(ex) - goal[:, 0], np.asarray(ey) - goal[:, 1])
    return int(np.argmin(np.where(admissible, d, np.inf)))


def pick(view: PlanView, rewards: NDArray[np.float64], ex, ey, admissible) -> int:
    """The tie rule and the fallback of SPEC §5, compiled. With no-fly zones the fallback
    (nothing admissible: the end pose nearest the centre of S) takes only actions clear of
    the zones, while there are any."""
    cx, cy = view.grid.centre
    if view.airspace is not None and not admissible.any():
        clear = view.airspace.clear(view.x, view.y, view.theta)
        if clear.any():
            ex = np.where(clear, ex, np.inf)
            ey = np.where(clear, ey, np.inf)
    return int(choose(rewards, admissible, ex, ey, cx, cy, view.tie_tolerance))
