"""Choosing the next action (SPEC §5): admissibility, the tie rule, one-step greedy.

A planner is anything with ``plan(view) -> int`` (an action index). The one-step greedy
planner scores every action by the belief's reward; an N-step planner would score
sequences with the same belief API (``rewards`` / ``reward_of_scans`` on copies).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol

import numpy as np
from numpy.typing import NDArray

from possearch.belief.base import GridBelief
from possearch.grid import Grid
from possearch.motion import ActionSet


def choose_action(
    rewards: NDArray[np.float64],
    admissible: NDArray[np.bool_],
    fallback_distance: NDArray[np.float64],
    tie_tolerance: float = 1e-9,
) -> int:
    """Index of the action to fly (SPEC §5).

    Among admissible actions, rewards within ``tie_tolerance * max(1, |best|)`` of the
    best count as equal and the first of them (in action order) wins. If no action is
    admissible, the one whose end pose is nearest the centre of S (first on ties).
    """
    if not admissible.any():
        return int(np.argmin(fallback_distance))
    r = np.where(admissible, rewards, -np.inf)
    best = float(np.max(r))
    tol = tie_tolerance * max(1.0, abs(best))
    return int(np.argmax(r >= best - tol))


@dataclass
class PlanView:
    """What a planner may look at: the grid, the pose, the actions, the belief."""

    grid: Grid
    x: float
    y: float
    theta: float
    speed: float
    actions: ActionSet
    belief: GridBelief
    max_range_m: float
    altitude_m: float
    tie_tolerance: float


class Planner(Protocol):
    def plan(self, view: PlanView) -> int: ...


def candidate_scans(view: PlanView) -> tuple[list, NDArray[np.bool_], NDArray[np.float64]]:
    """Scan poses per action, admissibility, and each end pose's distance to the centre."""
    poses = view.actions.scan_poses(view.x, view.y, view.theta, view.speed)
    admissible = np.array(
        [bool(np.all(view.grid.contains(px, py))) for px, py, _ in poses], dtype=bool
    )
    cx, cy = view.grid.centre
    dist = np.array([np.hypot(px[-1] - cx, py[-1] - cy) for px, py, _ in poses])
    return poses, admissible, dist


def _plan_compiled(view: PlanView, ex: NDArray[np.float64], ey: NDArray[np.float64]) -> int:
    """The single-scan greedy choice with compiled admissibility and tie rule."""
    from possearch import kernels

    g = view.grid
    admissible = kernels.inside(ex, ey, g.width_m, g.height_m)
    if admissible.any():
        rewards = view.belief.pose_rewards(g, ex, ey, admissible, view.max_range_m, view.altitude_m)
    else:
        rewards = np.zeros(ex.shape[0])
    cx, cy = g.centre
    return int(kernels.choose(rewards, admissible, ex, ey, cx, cy, view.tie_tolerance))


class GreedyPlanner:
    """One-step-ahead planner (paper): fly the action with the largest reward."""

    def plan(self, view: PlanView) -> int:
        a = len(view.actions)
        if view.actions.scan_interval_s <= 0.0:
            # one scan per action: all sensing areas and rewards in one batch
            ex, ey, _ = view.actions.end_poses(view.x, view.y, view.theta, view.speed)
            if view.belief.engine == "numba":
                return _plan_compiled(view, ex, ey)
            admissible = view.grid.contains(ex, ey)
            cx, cy = view.grid.centre
            dist = np.hypot(ex - cx, ey - cy)
            if not admissible.any():
                return choose_action(np.zeros(a), admissible, dist, view.tie_tolerance)
            rewards = view.belief.pose_rewards(
                view.grid, ex, ey, admissible, view.max_range_m, view.altitude_m
            )
            return choose_action(rewards, admissible, dist, view.tie_tolerance)
        poses, admissible, dist = candidate_scans(view)
        rewards = np.zeros(a)
        for i, (px, py, _) in enumerate(poses):
            if admissible[i]:
                scans = [
                    view.grid.disk(float(sx), float(sy), view.max_range_m, view.altitude_m)
                    for sx, sy in zip(px, py, strict=True)
                ]
                rewards[i] = view.belief.reward_of_scans(scans)
        return choose_action(rewards, admissible, dist, view.tie_tolerance)
