"""The experiment database: one SQLite file, one transaction per finished run.

Schema (``runs.sqlite``):

- ``meta(key, value)``: provenance and the experiment's identity (resolved config TOML,
  package version, git commit, seed, runs, steps, methods);
- ``runs(method, run, ...)``: one row per finished (method, run), with its start poses
  (JSON, one ``[x, y, heading]`` per drone) and true targets (JSON);
- ``steps(method, run, k, drone, <per-step columns>)``: one row per drone per step
  (:data:`possearch.records.STEP_COLUMNS`; the fleet columns repeat in each drone's row).

``meta.schema`` is the layout version: 2 since possearch 0.2 (fleets); a schema-1
database (possearch 0.1) is refused with a one-line message, never half-read.

A run's ``runs`` row and all its ``steps`` rows are written in one transaction, so a run
is either wholly in the database or absent, whatever kills the process (WAL journal).
The database holds no timestamps or timings, so the same experiment gives the same
contents however many workers ran it and in whatever order runs finished.
"""

from __future__ import annotations

import json
import os
import sqlite3
import tomllib
from collections.abc import Iterable
from pathlib import Path
from typing import Any

import numpy as np

from possearch.errors import ExperimentError
from possearch.records import INT_COLUMNS, STEP_COLUMNS, RunRecord

DB_NAME = "runs.sqlite"
SCHEMA_VERSION = "2"
#: meta keys that must match for ``--resume`` (and for a report to read the database)
IDENTITY_KEYS = (
    "schema",
    "config_toml",
    "inputs_sha256",
    "version",
    "git_commit",
    "seed",
    "runs",
    "steps",
    "methods",
)


def _column_sql() -> str:
    return ", ".join(
        f"{c} {'INTEGER' if c in INT_COLUMNS else 'REAL'} NOT NULL" for c in STEP_COLUMNS[2:]
    )


class Store:
    """Read and write an experiment database."""

    def __init__(self, path: Path, conn: sqlite3.Connection) -> None:
        self.path = path
        self.conn = conn

    # -- opening -----------------------------------------------------------------------
    @classmethod
    def open_readonly(cls, path: Path) -> Store:
        if path.is_symlink():
            raise ExperimentError(f"{path}: is a symbolic link; an experiment owns its database")
        if not path.is_file():
            raise ExperimentError(f"{path}: no experiment database here")
        try:
            conn = sqlite3.connect(f"file:{path}?mode=ro", uri=True)
            conn.execute("SELECT count(*) FROM meta").fetchone()
        except sqlite3.Error as exc:
            raise ExperimentError(f"{path}: not a possearch database ({exc})") from None
        store = cls(path, conn)
        store.check_schema()
        store.check_integrity()
        return store

    # -- integrity -----------------------------------------------------------------------
    def damaged_runs(self) -> tuple[list[tuple[str, int]], list[str]]:
        """Runs whose rows are not whole, and problems of the database itself.

        A run is whole when its ``runs`` row parses (seed, JSON starts and targets) and it
        has exactly ``n_steps x n_drones`` step rows, every one of them of the right type
        (REAL or INTEGER, no NULL, no text). Returns (damaged runs, database problems).
        """
        problems: list[str] = []
        try:
            check = self.conn.execute("PRAGMA quick_check").fetchall()
            if [r[0] for r in check] != ["ok"]:
                problems.append("SQLite integrity check failed: " + str(check[0][0])[:80])
            meta = self.meta()
            for key in ("seed", "runs", "steps"):
                if not str(meta.get(key, "")).isdigit():
                    problems.append(f"meta.{key} is not a whole number ({meta.get(key)!r})")
            rows = self.conn.execute(
                "SELECT method, run, seed, starts, targets, n_steps, n_drones FROM runs"
            ).fetchall()
            counts = dict(
                ((m, r), n)
                for m, r, n in self.conn.execute(
                    "SELECT method, run, count(*) FROM steps GROUP BY method, run"
                )
            )
            typed = " OR ".join(f"typeof({c}) NOT IN ('integer', 'real')" for c in STEP_COLUMNS[1:])
            bad_typed = {
                (m, r)
                for m, r in self.conn.execute(
                    f"SELECT DISTINCT method, run FROM steps WHERE {typed}"
                )
            }
        except sqlite3.Error as exc:
            return [], [*problems, f"unreadable ({exc})"]
        damaged = []
        for m, r, seed, starts, targets, n_steps, n_drones in rows:
            ok = isinstance(seed, int) and isinstance(n_steps, int) and isinstance(n_drones, int)
            try:
                ok = ok and len(json.loads(starts)) == n_drones
                json.loads(targets)
            except (TypeError, ValueError):
                ok = False
            if not ok or counts.get((m, r), 0) != n_steps * n_drones or (m, r) in bad_typed:
                damaged.append((m, r))
        return damaged, problems

    def check_integrity(self) -> None:
        """Refuse a damaged database in one line, saying whether ``repair`` can help."""
        damaged, problems = self.damaged_runs()
        if not damaged and not problems:
            return
        self.conn.close()
        what = "; ".join(problems)
        if damaged:
            runs = ", ".join(f"{m} run {r}" for m, r in damaged[:3])
            more = f" and {len(damaged) - 3} more" if len(damaged) > 3 else ""
            what = (what + "; " if what else "") + f"incomplete or damaged: {runs}{more}"
        fix = (
            f"; 'possearch repair {self.path.parent}' keeps the whole runs (then --resume "
            "recomputes the rest)"
            if damaged and not problems
            else "; it cannot be repaired: run the experiment again in a new directory"
        )
        raise ExperimentError(f"{self.path}: damaged database: {what}{fix}")

    def check_schema(self) -> None:
        """Refuse a database of another layout (a 0.1 one, say) in one line."""
        try:
            have = self.meta().get("schema")
        except sqlite3.Error as exc:
            self.conn.close()
            raise ExperimentError(f"{self.path}: not a possearch database ({exc})") from None
        if have != SCHEMA_VERSION:
            self.conn.close()
            made = "possearch 0.1" if have == "1" else f"schema {have!r}"
            raise ExperimentError(
                f"{self.path}: made by {made}, whose layout (one drone, no drone column) this "
                f"version does not read (schema {SCHEMA_VERSION}); start the experiment again "
                "in a new directory"
            )

    @classmethod
    def create(cls, path: Path, meta: dict[str, str]) -> Store:
        """Create the database atomically: built aside, then renamed into place.

        A process killed while creating leaves no half-made ``runs.sqlite`` behind, only a
        stale ``runs.sqlite.creating`` that the next attempt replaces.
        """
        tmp = creating_path(path)
        for stale in (tmp, Path(f"{tmp}-journal")):
            stale.unlink(missing_ok=True)
        try:
            conn = sqlite3.connect(str(tmp))
        except sqlite3.Error as exc:
            raise ExperimentError(f"{path}: cannot create the database ({exc})") from None
        try:
            with conn:
                conn.execute("CREATE TABLE meta (key TEXT PRIMARY KEY, value TEXT NOT NULL)")
                conn.execute(
                    "CREATE TABLE runs (method TEXT NOT NULL, run INTEGER NOT NULL, "
                    "seed INTEGER NOT NULL, starts TEXT NOT NULL, targets TEXT NOT NULL, "
                    "n_steps INTEGER NOT NULL, n_drones INTEGER NOT NULL, "
                    "PRIMARY KEY (method, run))"
                )
                conn.execute(
                    "CREATE TABLE steps (method TEXT NOT NULL, run INTEGER NOT NULL, "
                    f"k INTEGER NOT NULL, drone INTEGER NOT NULL, {_column_sql()}, "
                    "PRIMARY KEY (method, run, k, drone)) "
                    "WITHOUT ROWID"
                )
                conn.executemany("INSERT INTO meta VALUES (?, ?)", sorted(meta.items()))
            conn.close()
            with open(tmp, "rb+") as fh:
                os.fsync(fh.fileno())
            os.replace(tmp, path)
        except (sqlite3.Error, OSError) as exc:
            conn.close()
            tmp.unlink(missing_ok=True)
            raise ExperimentError(f"{path}: cannot create the database ({exc})") from None
        return cls(path, _connect(path))

    @classmethod
    def open_for_resume(cls, path: Path, meta: dict[str, str]) -> Store:
        if path.is_symlink():
            raise ExperimentError(f"{path}: is a symbolic link; an experiment owns its database")
        conn = _connect(path)
        store = cls(path, conn)
        store.check_schema()
        store.check_integrity()
        have = store.meta()
        for key in IDENTITY_KEYS:
            if have.get(key) != meta.get(key):
                conn.close()
                old: str | None = have.get(key)
                new: str | None = meta.get(key)
                what = key
                if key == "config_toml":
                    what, old, new = _first_difference(old, new)
                raise ExperimentError(
                    f"{path}: cannot resume: the {what} differs from the one this experiment "
                    f"was started with (stored {_short(old)}, now {_short(new)})"
                )
        return store

    # -- writing -----------------------------------------------------------------------
    def commit_run(self, rec: RunRecord) -> None:
        """Write one run and its steps in one transaction (all or nothing)."""
        rows = list(zip(*(rec.columns[c] for c in STEP_COLUMNS), strict=True))
        with self.conn:
            self.conn.execute(
                "INSERT INTO runs VALUES (?, ?, ?, ?, ?, ?, ?)",
                (
                    rec.method,
                    rec.run,
                    rec.seed,
                    json.dumps(rec.starts),
                    json.dumps(rec.targets),
                    rec.n_steps,
                    len(rec.starts),
                ),
            )
            marks = ", ".join("?" * (len(STEP_COLUMNS) + 2))  # method, run, columns
            self.conn.executemany(
                f"INSERT INTO steps VALUES ({marks})",
                [(rec.method, rec.run, *row) for row in rows],
            )

    # -- reading -----------------------------------------------------------------------
    def meta(self) -> dict[str, str]:
        return dict(self.conn.execute("SELECT key, value FROM meta").fetchall())

    def done(self) -> set[tuple[str, int]]:
        return {(m, int(r)) for m, r in self.conn.execute("SELECT method, run FROM runs")}

    def runs(self) -> list[dict[str, Any]]:
        cur = self.conn.execute(
            "SELECT method, run, seed, starts, targets, n_steps, n_drones "
            "FROM runs ORDER BY method, run"
        )
        keys = [d[0] for d in cur.description]
        out = [dict(zip(keys, row, strict=True)) for row in cur]
        for r in out:
            r["targets"] = np.asarray(json.loads(r["targets"]), dtype=np.float64).reshape(-1, 2)
            r["starts"] = np.asarray(json.loads(r["starts"]), dtype=np.float64).reshape(-1, 3)
        return out

    def steps(self, method: str | None = None) -> Iterable[tuple]:
        sql = f"SELECT method, run, {', '.join(STEP_COLUMNS)} FROM steps"
        if method is not None:
            return self.conn.execute(sql + " WHERE method = ? ORDER BY run, k, drone", (method,))
        return self.conn.execute(sql + " ORDER BY method, run, k, drone")

    def positions(self, method: str, run: int) -> dict[int, np.ndarray]:
        """Each drone's end-of-step positions ``(steps, 2)`` in one run."""
        rows = self.conn.execute(
            "SELECT drone, x_m, y_m FROM steps WHERE method = ? AND run = ? ORDER BY drone, k",
            (method, run),
        ).fetchall()
        out: dict[int, list] = {}
        for d, x, y in rows:
            out.setdefault(int(d), []).append((x, y))
        return {d: np.asarray(v, dtype=np.float64) for d, v in out.items()}

    def metrics(
        self, method: str, runs: list[int], steps: int, columns: Iterable[str] | None = None
    ) -> dict[str, np.ndarray]:
        """Every per-step column of one method as ``(len(runs), steps)`` arrays, from drone
        0's rows (the fleet columns are the same in every drone's row of a step).

        Missing (run, k) cells are NaN.
        """
        wanted = set(columns) if columns is not None else set(STEP_COLUMNS)
        cols = [c for c in STEP_COLUMNS if c not in ("k", "drone") and c in wanted]
        rows = self.conn.execute(
            f"SELECT run, k, {', '.join(cols)} FROM steps WHERE method = ? AND drone = 0 "
            "ORDER BY run, k",
            (method,),
        ).fetchall()
        out = {c: np.full((len(runs), steps), np.nan) for c in cols}
        if not rows:
            return out
        data = np.asarray(rows, dtype=np.float64)
        index = {r: i for i, r in enumerate(runs)}
        run_idx = np.array([index.get(int(r), -1) for r in data[:, 0]], dtype=np.int64)
        k = data[:, 1].astype(np.int64)
        keep = (run_idx >= 0) & (k >= 1) & (k <= steps)
        for j, c in enumerate(cols):
            out[c][run_idx[keep], k[keep] - 1] = data[keep, j + 2]
        return out

    def close(self) -> None:
        """Close; a writer first folds the WAL journal into the database file and drops it."""
        try:
            if not self.conn.execute("PRAGMA query_only").fetchone()[0]:
                self.conn.execute("PRAGMA journal_mode=DELETE")  # folds in and removes the WAL
        except sqlite3.Error:
            pass  # read-only or busy: the journal stays and is replayed on next open
        self.conn.close()


def creating_path(path: Path) -> Path:
    return path.with_name(path.name + ".creating")


def _connect(path: Path) -> sqlite3.Connection:
    try:
        conn = sqlite3.connect(str(path), timeout=30.0, isolation_level="DEFERRED")
        conn.execute("PRAGMA journal_mode=WAL")
        # NORMAL in WAL mode: a commit survives any crash of the process; only an OS crash
        # or power loss can lose the last commits, and never corrupts the file.
        conn.execute("PRAGMA synchronous=NORMAL")
    except sqlite3.Error as exc:
        raise ExperimentError(f"{path}: cannot open the database ({exc})") from None
    return conn


def _short(v: str | None) -> str:
    if v is None:
        return "nothing"
    v = v.replace("\n", " ")
    return repr(v if len(v) <= 40 else v[:37] + "...")


def _first_difference(old: str | None, new: str | None) -> tuple[str, str, str]:
    """The first config key (dotted) whose value differs between two TOML texts."""

    def flat(text: str | None) -> dict[str, object]:
        out: dict[str, object] = {}

        def walk(d: dict, prefix: str) -> None:
            for k, v in d.items():
                if isinstance(v, dict):
                    walk(v, f"{prefix}{k}.")
                else:
                    out[f"{prefix}{k}"] = v

        try:
            walk(tomllib.loads(text or ""), "")
        except tomllib.TOMLDecodeError:
            out["config"] = text
        return out

    a, b = flat(old), flat(new)
    for key in sorted(set(a) | set(b)):
        if a.get(key) != b.get(key):
            return f"config key {key}", str(a.get(key, "nothing")), str(b.get(key, "nothing"))
    return "config", str(old), str(new)


def repair(path: Path) -> tuple[int, int]:
    """Rebuild the database at ``path`` from its whole runs; returns (kept, dropped).

    The whole runs (see :meth:`Store.damaged_runs`) are copied with the meta table into a
    new database built aside and renamed into place; the damaged file is kept beside it as
    ``runs.sqlite.damaged``. ``--resume`` then recomputes the dropped runs.
    """
    if not path.is_file() or path.is_symlink():
        raise ExperimentError(f"{path}: no experiment database here")
    try:
        src = sqlite3.connect(f"file:{path}?mode=ro", uri=True)
        store = Store(path, src)
        meta = store.meta()
    except sqlite3.Error as exc:
        raise ExperimentError(
            f"{path}: not a possearch database ({exc}); nothing to keep"
        ) from None
    if meta.get("schema") != SCHEMA_VERSION:
        src.close()
        raise ExperimentError(f"{path}: not a schema {SCHEMA_VERSION} database; cannot repair")
    damaged, _ = store.damaged_runs()
    bad = set(damaged)
    kept = 0
    rebuilt = Store.create(path.with_name(path.name + ".repaired"), meta)
    try:
        for m, r, seed, starts, targets in src.execute(
            "SELECT method, run, seed, starts, targets FROM runs"
        ):
            if (m, r) in bad:
                continue
            try:
                steps = src.execute(
                    f"SELECT {', '.join(STEP_COLUMNS)} FROM steps WHERE method = ? AND run = ? "
                    "ORDER BY k, drone",
                    (m, r),
                ).fetchall()
            except sqlite3.Error:
                bad.add((m, r))
                continue
            columns = {c: [row[i] for row in steps] for i, c in enumerate(STEP_COLUMNS)}
            rec = RunRecord(m, r, seed, json.loads(starts), json.loads(targets), columns)
            rebuilt.commit_run(rec)
            kept += 1
    except sqlite3.Error as exc:
        rebuilt.close()
        raise ExperimentError(f"{path}: cannot read it to repair ({exc})") from None
    finally:
        src.close()
    rebuilt.close()
    for suffix in ("", "-wal", "-shm"):  # the damaged file's journal goes with it
        old = Path(f"{path}{suffix}")
        if old.exists():
            os.replace(old, path.with_name(f"{path.name}.damaged{suffix}"))
    os.replace(rebuilt.path, path)
    return kept, len(bad)
