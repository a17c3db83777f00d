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
import time
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

from possearch.errors import ExperimentError

NAME = "journal.sqlite"
FORMAT = "possearch-live-journal 1"
#: seconds a write (or a resume) waits for another process that holds the journal locked;
#: then the mission stops in one line (its last input unjournaled and unanswered: a client
#: sends it again after ``--resume``)
LOCK_WAIT_S = 30.0
#: what SQLite itself waits on a lock in one try (s)
BUSY_STEP_S = 0.2
COLUMNS = {
    "meta": [("key", "TEXT"), ("value", "TEXT")],
    "inputs": [("seq", "INTEGER"), ("source", "TEXT"), ("id", "TEXT"), ("line", "TEXT"),
               ("reply", "TEXT")],
}  # fmt: skip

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

    def __init__(self, path: Path, wait_s: float | None = None) -> None:
        self.path = path
        self.wait_s = LOCK_WAIT_S if wait_s is None else wait_s
        try:
            self.db = sqlite3.connect(path, isolation_level=None, check_same_thread=False,
                                      timeout=BUSY_STEP_S)  # fmt: skip
        except sqlite3.DatabaseError as exc:
            raise self._error(exc) from None
        try:
            self._retry(lambda: self.db.execute("PRAGMA journal_mode=WAL"))
            self._retry(lambda: self.db.execute("PRAGMA synchronous=FULL"))  # a power cut too
        except BaseException:
            self.db.close()
            raise

    def _retry(self, step: Callable[[], object]) -> None:
        """Run ``step``; while another process holds the journal locked, again, for up to
        ``wait_s`` in all. SQLite waits :data:`BUSY_STEP_S` a try inside C; between tries a
        signal ends the command (Python runs its handler), so a wait never outlasts it."""
        deadline = time.monotonic() + self.wait_s
        while True:
            try:
                step()
                return
            except sqlite3.OperationalError as exc:
                busy = "locked" in str(exc) or "busy" in str(exc)
                if not busy or time.monotonic() >= deadline:
                    raise self._error(exc) from None
            except sqlite3.Error as exc:
                raise self._error(exc) from None

    def _error(self, exc: sqlite3.Error) -> ExperimentError:
        """One line for a failure of the journal's database."""
        if isinstance(exc, sqlite3.OperationalError) and "locked" in str(exc):
            return ExperimentError(
                f"{self.path}: locked by another process for {self.wait_s:g} s; the mission "
                "stopped (its last input unanswered: resume with --resume once it is free)"
            )
        return ExperimentError(f"{self.path}: not a possearch live journal ({exc})")

    def _refuse(self, what: str) -> ExperimentError:
        return ExperimentError(f"{self.path}: {what}: the journal was edited or damaged; "
                               "refused (no input is replayed from it)")  # fmt: skip

    @classmethod
    def create(cls, directory: Path, meta: dict[str, str], wait_s: float | None = None) -> Journal:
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
        return cls(directory / NAME, wait_s)

    def check(self) -> None:
        """Refuse, in one line, a journal whose tables, or whose rows against each other, are
        not what :meth:`append` writes: the columns; every ``seq`` from 1 with no gap; text
        in every column; each line and reply a JSON object; the ``id`` column the line's id,
        the reply's id the same, no id twice."""
        for table, want in COLUMNS.items():
            have = [(r[1], r[2]) for r in self.db.execute(f"PRAGMA table_info({table})")]
            if have != want:
                raise self._refuse(f"table {table!r} has columns {have or 'none'}")
        seen: set[str] = set()
        expected = 1
        rows = self.db.execute("SELECT seq, source, id, line, reply FROM inputs ORDER BY seq")
        for seq, source, mid, line, reply in rows:
            if seq != expected:
                raise self._refuse(f"input {expected} is missing (the next is {seq})")
            expected += 1
            texts = (source, line, reply) + (() if mid is None else (mid,))
            if not all(isinstance(v, str) for v in texts):
                raise self._refuse(f"input {seq} holds a value that is not text")
            try:
                msg, rep = json.loads(line), json.loads(reply)
            except ValueError:
                raise self._refuse(f"input {seq} is not JSON") from None
            if not isinstance(msg, dict) or not isinstance(rep, dict):
                raise self._refuse(f"input {seq} is not a JSON object")
            if mid != id_key(msg.get("id")) or rep.get("id") != msg.get("id"):
                raise self._refuse(f"input {seq}'s id does not match its line and reply")
            if mid is not None:
                if mid in seen:
                    raise self._refuse(f"input {seq}'s id {mid} is journaled twice")
                seen.add(mid)

    @classmethod
    def open(cls, directory: Path, wait_s: float | None = None) -> Journal:
        path = directory / NAME
        if not path.is_file():
            raise ExperimentError(
                f"{directory}: holds no {NAME} to resume (start without --resume)"
            )
        j = cls(path, wait_s)
        try:
            j._check_open()
        except BaseException:
            j.close()
            raise
        return j

    def _check_open(self) -> None:
        """:meth:`open`'s checks, in one read transaction."""
        j, path = self, self.path
        try:
            j.db.execute("BEGIN")  # one read of the whole journal, consistent
            try:
                have = {r[0] for r in j.db.execute("SELECT name FROM sqlite_master")}
                if "meta" not in have:
                    raise ExperimentError(f"{path}: not a possearch live journal (no meta)")
                if j.meta().get("format") != FORMAT:
                    raise ExperimentError(
                        f"{path}: not a possearch live journal (format {j.meta().get('format')!r})"
                    )
                j.check()
            finally:
                j.db.execute("COMMIT")
        except sqlite3.Error as exc:
            raise j._error(exc) from None

    def meta(self) -> dict[str, str]:
        return {str(k): str(v) for k, v in self.db.execute("SELECT key, value FROM meta")}

    def reply_of(self, mid: Any) -> str | None:
        """The journaled reply of the input with this id, or None."""
        key = id_key(mid)
        if key is None:
            return None
        try:
            row = self.db.execute("SELECT reply FROM inputs WHERE id = ?", (key,)).fetchone()
        except sqlite3.Error as exc:
            raise self._error(exc) from None
        return None if row is None else str(row[0])

    def append(self, source: str, mid: Any, line: str, reply: str) -> None:
        """Commit one input and its reply (before the reply is sent)."""

        def write() -> None:
            with self.db:
                self.db.execute("BEGIN IMMEDIATE")
                self.db.execute(
                    "INSERT INTO inputs (source, id, line, reply) VALUES (?, ?, ?, ?)",
                    (source, id_key(mid), line, reply),
                )

        self._retry(write)

    def inputs(self) -> Iterator[tuple[int, str, str, str]]:
        """``(seq, source, line, reply)`` of every input, in order."""
        yield from self.db.execute("SELECT seq, source, line, reply FROM inputs ORDER BY seq")

    def count(self) -> int:
        return int(self.db.execute("SELECT COUNT(*) FROM inputs").fetchone()[0])

    def close(self) -> None:
        self.db.close()
