"""Outputs as a library: the files of a mission, an experiment and a sweep, and their registry.

- :func:`fly_and_write` / :func:`write_mission` with :class:`MissionRecorder`: what
  ``possearch run`` writes (:mod:`possearch.outputs.mission`);
- :func:`possearch.report.tables.write_outputs` and
  :func:`possearch.report.sweep.write_sweep_outputs`: an experiment's and a sweep's tables,
  report and figures, then any extra writers registered for them;
- :func:`register_writer`: one more format (:mod:`possearch.outputs.registry`).
"""

from __future__ import annotations

from possearch.outputs.mission import (
    MissionOutput,
    MissionRecorder,
    fly_and_write,
    summary,
    write_csv,
    write_mission,
)
from possearch.outputs.registry import (
    StudyOutput,
    Writer,
    register_writer,
    unregister_writer,
    write_extra,
    writers,
)

__all__ = [
    "MissionOutput",
    "MissionRecorder",
    "StudyOutput",
    "Writer",
    "fly_and_write",
    "register_writer",
    "summary",
    "unregister_writer",
    "write_csv",
    "write_extra",
    "write_mission",
    "writers",
]
