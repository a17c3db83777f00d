"""Outputs as a library: the files of a mission, an experiment and a sweep, and their registry.

- :func:`fly_and_write` / :func:`write_mission` with :class:`MissionRecorder`: what
  ``possearch run`` writes (:mod:`possearch.outputs.mission`);
- :func:`possearch.report.tables.write_outputs` and
  :func:`possearch.report.sweep.write_sweep_outputs`: an experiment's and a sweep's tables,
  report and figures, then any extra writers registered for them;
- :func:`register_writer`: one more format (:mod:`possearch.outputs.registry`).
"""

from __future__ import annotations

from possearch._lazy import lazy_getattr

# loaded on first use (PEP 562): the registry alone does not import the mission machinery
_EXPORTS = {
    "MissionOutput": "possearch.outputs.mission",
    "MissionRecorder": "possearch.outputs.mission",
    "fly_and_write": "possearch.outputs.mission",
    "summary": "possearch.outputs.mission",
    "write_csv": "possearch.outputs.mission",
    "write_mission": "possearch.outputs.mission",
    "StudyOutput": "possearch.outputs.registry",
    "Writer": "possearch.outputs.registry",
    "register_writer": "possearch.outputs.registry",
    "unregister_writer": "possearch.outputs.registry",
    "write_extra": "possearch.outputs.registry",
    "writers": "possearch.outputs.registry",
}

__all__ = sorted(_EXPORTS)


__getattr__ = lazy_getattr("possearch.outputs", _EXPORTS, globals())
