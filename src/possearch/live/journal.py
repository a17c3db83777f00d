"""The live mission's journal, ``DIR/journal.sqlite`` (SPEC §11.4): every accepted input in
order with its reply, committed before the reply is written.

A resumed mission replays the inputs through the same code; the state after the replay is
the state before the crash, bit for bit (the planner's stream included: each ``plan`` is an
input). An input whose ``id`` is already journaled is answered with the journaled reply and
not applied again, so a client that resends what it is not sure was received (after a
crash, a dropped connection) cannot apply a scan twice.
"""

from __future__ import annotations

import json
import sqlite3
from collections.abc import Iterator
from pathlib import Path
from typing import Any

from possearch.errors import ExperimentError

NAME = "journal.sqlite"
FORMAT = "possearch-live-journal 1"

SCHEMA = """
CREATE TABLE IF NOT EXISTS meta (key TEXT PRIMARY KEY, value TEXT NOT NULL);
CREATE TABLE IF NOT EXISTS inputs (
    seq INTEGER PRIMARY KEY,
    source TEXT NOT NULL,
    id TEXT,
    line TEXT NOT NULL,
    reply TEXT NOT NULL
);
CREATE INDEX IF NOT EXISTS inputs_id ON inputs (id);
"""


def id_key(mid: Any) -> str | None:
    """The journal's key of a message id (``1`` and ``"1"`` differ)."""
    return None if mid is None else json.dumps(mid)


class Journal:
    """``DIR/journal.sqlite``: ``meta`` (what mission this is) and ``inputs``."""

    def __init__(self, path: Path) -> None:
        self.path = path
        try:
            self.db = sqlite3.connect(path, isolation_level=None, check_same_thread=False)
            self.db.execute("PRAGMA journal_mode=WAL")
            self.db.execute("PRAGMA synchronous=FULL")  # durable across a power cut too
            self.db.executescript(SCHEMA)
        except sqlite3.DatabaseError as exc:
            raise ExperimentError(f"{path}: not a possearch live journal ({exc})") from None

    @classmethod
    def create(cls, directory: Path, meta: dict[str, str]) -> Journal:
        """A new journal, made under a temporary name and renamed into place: a crash
        leaves either no journal or one that knows its mission."""
        tmp = directory / (NAME + ".new")
        for leftover in (tmp, tmp.with_name(tmp.name + "-wal"), tmp.with_name(tmp.name + "-shm")):
            leftover.unlink(missing_ok=True)
        db = sqlite3.connect(tmp, isolation_level=None)
        try:
            db.executescript(SCHEMA)
            db.execute("BEGIN")
            db.executemany(
                "INSERT INTO meta (key, value) VALUES (?, ?)",
                [("format", FORMAT), *sorted(meta.items())],
            )
            db.execute("COMMIT")
        finally:
            db.close()
        tmp.replace(directory / NAME)
        return cls(directory / NAME)

    @classmethod
    def open(cls, directory: Path) -> Journal:
        path = directory / NAME
        if not path.is_file():
            raise ExperimentError(
                f"{directory}: holds no {NAME} to resume (start without --resume)"
            )
        j = cls(path)
        if j.meta().get("format") != FORMAT:
            raise ExperimentError(
                f"{path}: not a possearch live journal (format {j.meta().get('format')!r})"
            )
        return j

    def meta(self) -> dict[str, str]:
        return dict(self.db.execute("SELECT key, value FROM meta").fetchall())

    def reply_of(self, mid: Any) -> str | None:
        """The journaled reply of the input with this id, or None."""
        key = id_key(mid)
        if key is None:
            return None
        row = self.db.execute("SELECT reply FROM inputs WHERE id = ?", (key,)).fetchone()
        return None if row is None else str(row[0])

    def append(self, source: str, mid: Any, line: str, reply: str) -> None:
        """Commit one input and its reply (before the reply is sent)."""
        with self.db:
            self.db.execute("BEGIN IMMEDIATE")
            self.db.execute(
                "INSERT INTO inputs (source, id, line, reply) VALUES (?, ?, ?, ?)",
                (source, id_key(mid), line, reply),
            )

    def inputs(self) -> Iterator[tuple[int, str, str, str]]:
        """``(seq, source, line, reply)`` of every input, in order."""
        yield from self.db.execute("SELECT seq, source, line, reply FROM inputs ORDER BY seq")

    def count(self) -> int:
        return int(self.db.execute("SELECT COUNT(*) FROM inputs").fetchone()[0])

    def close(self) -> None:
        self.db.close()
