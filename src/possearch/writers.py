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

Every file possearch writes is a writer: the mission's (:mod:`possearch.outputs.mission`),
an experiment's tables, steps, report, maps and figures (:mod:`possearch.report.tables`), a
sweep's (:mod:`possearch.report.sweep`) and the viewer's page (:mod:`possearch.report.viewer`,
kind ``"viewer"``). Writers run by **stage**, then in registration order: stage 0 the built-in
tables and report, 1 (the default) the writers others add, 2 the built-in figures, so a
package's files come after the tables it may read and its name in the list of files before the
figures. :func:`possearch.report.tables.write_outputs` runs the writers marked ``beside``
(an experiment's ``steps.csv`` and figures) in a forked child while the others run, where it
can.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

KINDS = ("mission", "experiment", "sweep", "viewer")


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
    """Every writer of ``kind`` other than the built-in ones (stage 1: what packages add)."""
    written: list[str] = []
    ctx = StudyOutput(out, data, figures)
    for w in writers(kind):
        if w.stage == 1:
            written += w.write(ctx)
    return written


@dataclass(frozen=True)
class Writer:
    """One output format: ``write(context) -> [file names]``; ``stage`` its place (see the
    module's docstring); ``beside``: the experiment's report may run it in a child process."""

    kind: str
    name: str
    write: Callable[[Any], list[str]]
    description: str = ""
    stage: int = 1
    beside: bool = False


_WRITERS: dict[str, dict[str, Writer]] = {k: {} for k in KINDS}


def register_writer(
    kind: str,
    name: str,
    write: Callable[[Any], list[str]],
    description: str = "",
    stage: int = 1,
    beside: bool = False,
) -> None:
    """Add (or replace) the writer ``name`` of outputs of ``kind``."""
    if kind not in KINDS:
        raise ValueError(f"writer kind {kind!r}: one of {', '.join(KINDS)}")
    if not name or not name.isprintable():
        raise ValueError(f"writer name {name!r}: must be non-empty and printable")
    if stage not in (0, 1, 2):
        raise ValueError(f"writer stage {stage!r}: 0, 1 or 2")
    _WRITERS[kind][name] = Writer(kind, name, write, description, stage, beside)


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

    from possearch.errors import ConfigError, load_entry_point

    for ep in entry_points(group="possearch.writers"):
        obj = load_entry_point(ep)
        w = obj if isinstance(obj, Writer) else None
        if w is None:
            try:
                kind, description, write = obj  # type: ignore[misc]
            except (TypeError, ValueError):
                what = "is not a Writer or (kind, description, function)"
                raise ConfigError("entry point", f"possearch.writers {ep.name} = {ep.value} "
                                  + what) from None  # fmt: skip
            w = Writer(kind, ep.name, write, description)
        if w.kind not in KINDS:
            raise ConfigError("entry point", f"possearch.writers {ep.name}: kind {w.kind!r}",
                              w.kind, "one of " + ", ".join(KINDS))  # fmt: skip
        _WRITERS[w.kind].setdefault(ep.name, w)


def writers(kind: str) -> list[Writer]:
    """The writers of ``kind`` by stage, then in registration order (an installed package's
    after those registered before it was loaded)."""
    _load_entry_points()
    return sorted(_WRITERS[kind].values(), key=lambda w: w.stage)
