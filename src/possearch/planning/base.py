"""What every planner shares: the view it plans on, its answer, admissibility, the tie rule.

A planner is anything with ``plan(view, rng) -> Plan`` (SPEC §10.2). The view is frozen
and holds everything a planner may look at: the area, every drone's pose, which drone is
planning, the action set and the belief (a planner that looks ahead works on
``view.belief.copy()``, never on the belief itself). ``rng`` is the planner's own seeded
stream; budgets are counts, never seconds.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol

import numpy as np
from numpy.typing import NDArray

from possearch.belief.base import GridBelief
from possearch.planning._kernels import choose, inside
from possearch.world.grid import Grid
from possearch.world.motion import ActionSet


@dataclass(frozen=True)
class PlanView:
    """What a planner may look at.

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


def end_poses(
    view: PlanView,
) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64], NDArray[np.bool_]]:
    """End pose of every action from the planning drone's pose, and its admissibility
    (the end pose inside S; SPEC §5)."""
    ex, ey, eth = view.actions.end_poses(view.x, view.y, view.theta, view.speed)
    return ex, ey, eth, inside(ex, ey, view.grid.width_m, view.grid.height_m)


def pick(view: PlanView, rewards: NDArray[np.float64], ex, ey, admissible) -> int:
    """The tie rule and the fallback of SPEC §5, compiled."""
    cx, cy = view.grid.centre
    return int(choose(rewards, admissible, ex, ey, cx, cy, view.tie_tolerance))
