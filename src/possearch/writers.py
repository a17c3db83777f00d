"""The registry of output writers: one function per format, registered by name and kind
(``possearch.outputs.registry`` is its 0.3 name).

A writer takes the context of what was produced (a :class:`~possearch.outputs.mission.
MissionOutput` for ``kind = "mission"``; the experiment's or sweep's directory data for
``"experiment"`` and ``"sweep"``) and returns the names of the files it wrote (an empty list
when the format does not apply, for example geographic exports on a rectangle). Adding a
format is one function and one call::

    from possearch.outputs import register_writer

    def write_kml(ctx):
        ...
        return ["mission.kml"]

    register_writer("mission", "kml", write_kml, "the path as KML")

A package adds writers without touching possearch through the entry-point group
``possearch.writers``: ``name = "module:object"``, the object a :class:`Writer` or a tuple
``(kind, description, function)``; they are loaded the first time the writers of a kind are
asked for, after the built-in ones, and a name already registered is kept.

Writers run in registration order. The mission's files are built-in writers
(:mod:`possearch.outputs.mission`); an experiment's and a sweep's built-in tables, report and
figures are written by :func:`possearch.report.tables.write_outputs` and
:func:`possearch.report.sweep.write_sweep_outputs` (the figures are drawn in a child process
beside the tables), which then run every writer registered for ``"experiment"`` or
``"sweep"`` with a :class:`StudyOutput`.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

KINDS = ("mission", "experiment", "sweep")


@dataclass(frozen=True)
class StudyOutput:
    """What an experiment's or a sweep's extra writers read: the directory and its data
    (:class:`~possearch.report.tables.ExperimentData` or
    :class:`~possearch.report.sweep.SweepData`, the store open for reading)."""

    out: Path
    data: Any
    #: figures were asked for (``--no-figures``: False; a writer draws none then)
    figures: bool = True


def write_extra(kind: str, out: Path, data: Any, figures: bool = True) -> list[str]:
    """Every writer registered for ``kind``, after the built-in files of that kind."""
    written: list[str] = []
    ctx = StudyOutput(out, data, figures)
    for w in writers(kind):
        written += w.write(ctx)
    return written


@dataclass(frozen=True)
class Writer:
    """One output format: ``write(context) -> [file names]``."""

    kind: str
    name: str
    write: Callable[[Any], list[str]]
    description: str = ""


_WRITERS: dict[str, dict[str, Writer]] = {k: {} for k in KINDS}


def register_writer(
    kind: str, name: str, write: Callable[[Any], list[str]], description: str = ""
) -> None:
    """Add (or replace) the writer ``name`` of outputs of ``kind``."""
    if kind not in KINDS:
        raise ValueError(f"writer kind {kind!r}: one of {', '.join(KINDS)}")
    if not name or not name.isprintable():
        raise ValueError(f"writer name {name!r}: must be non-empty and printable")
    _WRITERS[kind][name] = Writer(kind, name, write, description)


def unregister_writer(kind: str, name: str) -> None:
    _WRITERS[kind].pop(name, None)


_ENTRY_POINTS_LOADED = False


def _load_entry_points() -> None:
    """The writers installed packages declare (group ``possearch.writers``), once."""
    global _ENTRY_POINTS_LOADED
    if _ENTRY_POINTS_LOADED:
        return
    _ENTRY_POINTS_LOADED = True
    from importlib.metadata import entry_points

    for ep in entry_points(group="possearch.writers"):
        obj = ep.load()
        w = obj if isinstance(obj, Writer) else None
        if w is None:
            try:
                kind, description, write = obj
            except (TypeError, ValueError):
                raise ValueError(f"entry point possearch.writers {ep.name} = {ep.value}: a "
                                 "Writer or (kind, description, function)") from None  # fmt: skip
            w = Writer(kind, ep.name, write, description)
        if w.kind not in KINDS:
            raise ValueError(f"entry point possearch.writers {ep.name}: kind {w.kind!r}, "
                             f"one of {', '.join(KINDS)}")  # fmt: skip
        _WRITERS[w.kind].setdefault(ep.name, w)


def writers(kind: str) -> list[Writer]:
    """The writers of ``kind``, in registration order (the installed packages' after)."""
    _load_entry_points()
    return list(_WRITERS[kind].values())
