"""Missions: the stepper that owns a mission's state, and the simulated batch loop over it.

:class:`Mission` (:mod:`possearch.mission.stepper`) is the one owner of a mission's state;
:func:`run_mission` and :func:`fly` (:mod:`possearch.mission.batch`) fly it against the
simulator; the live service and the learning environment drive the same object.
"""

from __future__ import annotations

from possearch.mission.batch import fly, place_targets, run_mission, start_pose, start_poses
from possearch.mission.stepper import Mission, Observation, OnStep
from possearch.mission.tracker import EstimateTracker

__all__ = [
    "EstimateTracker",
    "Mission",
    "Observation",
    "OnStep",
    "fly",
    "place_targets",
    "run_mission",
    "start_pose",
    "start_poses",
]
