"""One-step-ahead greedy planner (the paper): fly the action with the largest reward."""

from __future__ import annotations

import numpy as np

from possearch.planning.base import (
    Plan,
    PlanView,
    end_poses,
    pick,
    scan_rewards,
    scan_times,
    separated,
    sequence_reward,
    transit,
)


class GreedyPlanner:
    """Score every admissible action by the belief's reward of its scans (SPEC §5)."""

    def plan(self, view: PlanView, rng: np.random.Generator) -> Plan:
        ex, ey, _, admissible = end_poses(view)
        n_ok = int(np.count_nonzero(admissible))
        actions = view.actions
        if n_ok == 0:
            rewards = np.zeros(len(actions))
        elif actions.scan_interval_s <= 0.0:
            # one scan per action: all sensing areas and rewards in one compiled call
            rewards = _single_scan_rewards(view, ex, ey, admissible)
        else:
            # every scan pose inside S as well as the end pose's rules (reachable, zones)
            rewards, every_scan = _multi_scan_rewards(view)
            admissible = admissible & every_scan
            n_ok = int(np.count_nonzero(admissible))
        if n_ok and view.belief.capabilities().moving:  # a map of static targets: no transit
            goal = view.belief.transit_goal(np.where(admissible, rewards, 0.0), scan_times(view))
            if goal is not None:  # nothing worth a scan in reach: fly towards the mass
                return Plan(transit(view, goal, ex, ey, admissible), n_ok)
        return Plan(pick(view, rewards, ex, ey, admissible), n_ok)


def _single_scan_rewards(view: PlanView, ex, ey, admissible) -> np.ndarray:
    """The rewards the choice needs: a belief that declares ``contending`` scores only the
    actions the tie rule may choose (the same choice, for less); any other scores all."""
    b = view.belief
    caps = b.capabilities()
    if caps.contending and not caps.moving:
        return b.contending_rewards(ex, ey, admissible, view.tie_tolerance)
    return scan_rewards(view, ex, ey, admissible)


def _multi_scan_rewards(view: PlanView) -> tuple[np.ndarray, np.ndarray]:
    """Rewards of actions with several scans each (every scan pose must be admissible)."""
    g, b = view.grid, view.belief
    poses = view.actions.scan_poses(view.x, view.y, view.theta, view.speed)
    admissible = np.array(
        [bool(np.all(g.contains(px, py) & separated(view, px, py))) for px, py, _ in poses]
    )
    rewards = np.zeros(len(poses))
    for i, (px, py, _) in enumerate(poses):
        if admissible[i]:
            scans = [
                g.disk(float(sx), float(sy), b.max_range_m, b.altitude_m)
                for sx, sy in zip(px, py, strict=True)
            ]
            duration = float(view.actions.duration[i])
            times = [view.clock + float(t) for t in view.actions.scan_times(duration)]
            where = [(float(sx), float(sy)) for sx, sy in zip(px, py, strict=True)]
            rewards[i] = sequence_reward(b, scans, times, where)
    return rewards, admissible
