"""The experiment database: one SQLite file, one transaction per finished run.

Schema (``runs.sqlite``):

- ``meta(key, value)``: provenance and the experiment's identity (resolved config TOML,
  package version, git commit, seed, runs, steps, methods; ``kind`` is ``experiment`` or
  ``sweep``, and a sweep adds its ``axes``);
- ``points(point, label, config_toml)``: the scenarios of the store, each resolved in
  full; an experiment has one, point 0; a sweep one per point of its grid;
- ``runs(point, method, run, ...)``: one row per finished (point, method, run), with its
  start poses (JSON, one ``[x, y, heading]`` per drone), true targets (JSON) and each
  target's first detection step (JSON, 0 for never);
- ``steps(point, method, run, k, drone, <per-step columns>)``: one row per drone per step
  (:data:`possearch.records.STEP_COLUMNS`; the fleet columns repeat in each drone's row).
  The accounting columns (SPEC §11.2) may be NULL, SQLite's form of NaN (a curve not known,
  no Bayes curve, no effort yet); they read back as NaN.

``meta.schema`` is the layout version: 4 since possearch 0.3 (the accounting columns and
detection steps; 3 was 0.2's fleets and sweeps); a database of another layout (possearch
0.1's schema 1, say) is refused with a one-line message, never half-read.

A run's ``runs`` row and all its ``steps`` rows are written in one transaction, so a run
is either wholly in the database or absent, whatever kills the process (WAL journal).
The database holds no timestamps or timings, so the same experiment gives the same
contents however many workers ran it and in whatever order runs finished.
"""

from __future__ import annotations

import contextlib
import json
import os
import sqlite3
import tomllib
from collections.abc import Iterable
from pathlib import Path
from typing import Any

import numpy as np

from possearch.accounting import ACCOUNT_COLUMNS
from possearch.errors import ExperimentError
from possearch.records import INT_COLUMNS, STEP_COLUMNS, RunRecord

DB_NAME = "runs.sqlite"
SCHEMA_VERSION = "4"
#: step columns that may hold NULL (NaN)
NULLABLE = frozenset(ACCOUNT_COLUMNS)
#: geographic areas add this table to a schema 3 database (final map layers of each run)
MAPS_TABLE = (
    "CREATE TABLE IF NOT EXISTS maps (point INTEGER NOT NULL, method TEXT NOT NULL, "
    "run INTEGER NOT NULL, layers BLOB NOT NULL, PRIMARY KEY (point, method, run))"
)
#: the final estimates of each run (SPEC §6), a row per estimate cell: what a user loads in
#: pandas (``pd.read_sql("SELECT * FROM estimates", sqlite3.connect("runs.sqlite"))``)
ESTIMATES_TABLE = (
    "CREATE TABLE IF NOT EXISTS estimates (point INTEGER NOT NULL, method TEXT NOT NULL, "
    "run INTEGER NOT NULL, cell INTEGER NOT NULL, x_m REAL NOT NULL, y_m REAL NOT NULL, "
    "presence REAL NOT NULL, PRIMARY KEY (point, method, run, cell)) WITHOUT ROWID"
)
#: earlier layouts, named in the refusal
LAYOUTS = {
    "1": ("possearch 0.1", "one drone, no drone column"),
    "2": ("a possearch 0.2 development version", "no point column"),
    "3": ("possearch 0.2", "no search-theory accounting columns"),
}
#: meta keys that must match for ``--resume`` (and for a report to read the database)
IDENTITY_KEYS = (
    "schema",
    "kind",
    "points_sha256",  # before config_toml: its refusal names the point and the key
    "config_toml",
    "axes",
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
        f"{c} {'INTEGER' if c in INT_COLUMNS else 'REAL'}{'' if c in NULLABLE else ' NOT NULL'}"
        for c in STEP_COLUMNS[2:]
    )


class Store:
    """Read and write an experiment database."""

    def __init__(self, path: Path, conn: sqlite3.Connection) -> None:
        self.path = path
        self.conn = conn

    # -- opening -----------------------------------------------------------------------
    @classmethod
    def open_readonly(cls, path: Path, check: bool = True) -> Store:
        """Open for reading; ``check``: refuse a damaged database (:meth:`check_integrity`,
        a scan of every row). Skipped only by a caller that has just written or checked
        every run itself (the report at the end of ``possearch experiment``)."""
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
        if check:
            store.check_integrity()
        return store

    # -- integrity -----------------------------------------------------------------------
    def damaged_runs(self) -> tuple[list[tuple[int, str, int]], list[str]]:
        """Runs whose rows are not whole, and problems of the database itself.

        A run is whole when its ``runs`` row parses (seed, JSON starts and targets) and it
        has exactly ``n_steps x n_drones`` step rows, every one of them of the right type
        (REAL or INTEGER, no NULL, no text), as are its estimate rows. Returns (damaged runs,
        database problems).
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
            points = {p for (p,) in self.conn.execute("SELECT point FROM points")}
            rows = self.conn.execute(
                "SELECT point, method, run, seed, starts, targets, detected, n_steps, n_drones "
                "FROM runs"
            ).fetchall()
            counts = dict(
                ((p, m, r), n)
                for p, m, r, n in self.conn.execute(
                    "SELECT point, method, run, count(*) FROM steps GROUP BY point, method, run"
                )
            )
            null = {c: ", 'null'" if c in NULLABLE else "" for c in STEP_COLUMNS}
            typed = " OR ".join(
                f"typeof({c}) NOT IN ('integer', 'real'{null[c]})" for c in STEP_COLUMNS[1:]
            )
            bad_typed = {
                (p, m, r)
                for p, m, r in self.conn.execute(
                    f"SELECT DISTINCT point, method, run FROM steps WHERE {typed}"
                )
            }
            # every step row's k in 1..n_steps and drone in 0..n_drones - 1 of its run (with
            # the primary key and the count, the rows are then exactly the runs' steps), and
            # no step row without its run
            bad_typed |= set(
                self.conn.execute(
                    "SELECT DISTINCT s.point, s.method, s.run FROM steps AS s LEFT JOIN runs "
                    "AS r ON r.point = s.point AND r.method = s.method AND r.run = s.run "
                    "WHERE r.run IS NULL OR typeof(s.k) != 'integer' OR s.k < 1 OR "
                    "s.k > r.n_steps OR s.drone < 0 OR s.drone >= r.n_drones"
                )
            )
            if self._has_table("estimates"):
                bad_typed |= set(
                    self.conn.execute(
                        "SELECT DISTINCT point, method, run FROM estimates WHERE "
                        "typeof(cell) != 'integer' OR typeof(x_m) != 'real' OR "
                        "typeof(y_m) != 'real' OR typeof(presence) != 'real'"
                    )
                )
        except sqlite3.Error as exc:
            return [], [*problems, f"unreadable ({exc})"]
        damaged: list[tuple[int, str, int]] = []
        listed = {(p, m, r) for p, m, r, *_ in rows}
        damaged += sorted(k for k in bad_typed if k not in listed)  # steps without their run
        for p, m, r, seed, starts, targets, detected, n_steps, n_drones in rows:
            ok = isinstance(seed, int) and isinstance(n_steps, int) and isinstance(n_drones, int)
            try:
                ok = ok and len(json.loads(starts)) == n_drones and p in points
                ok = ok and len(json.loads(detected)) == len(json.loads(targets))
            except (TypeError, ValueError):
                ok = False
            run_key = (p, m, r)
            if not ok or counts.get(run_key, 0) != n_steps * n_drones or run_key in bad_typed:
                damaged.append(run_key)
        return damaged, problems

    def check_integrity(self) -> None:
        """Refuse a damaged database in one line, saying whether ``repair`` can help."""
        damaged, problems = self.damaged_runs()
        if not damaged and not problems:
            return
        self.conn.close()
        what = "; ".join(problems)
        if damaged:
            runs = ", ".join(_run_name(*key) for key in damaged[:3])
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
            made, layout = LAYOUTS.get(have or "", (f"schema {have!r}", "another layout"))
            raise ExperimentError(
                f"{self.path}: made by {made}, whose layout ({layout}) this version does not "
                f"read (schema {SCHEMA_VERSION}); start the experiment again in a new directory"
            )

    @classmethod
    def create(cls, path: Path, meta: dict[str, str], points: list[tuple[str, str]]) -> Store:
        """Create the database atomically: built aside, then renamed into place.

        A process killed while creating leaves no half-made ``runs.sqlite`` behind, only a
        stale ``runs.sqlite.creating`` that the next attempt replaces. ``points`` holds
        each point's (label, resolved config TOML), in point order.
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
                    "CREATE TABLE points (point INTEGER PRIMARY KEY, label TEXT NOT NULL, "
                    "config_toml TEXT NOT NULL)"
                )
                conn.execute(
                    "CREATE TABLE runs (point INTEGER NOT NULL, method TEXT NOT NULL, "
                    "run INTEGER NOT NULL, seed INTEGER NOT NULL, starts TEXT NOT NULL, "
                    "targets TEXT NOT NULL, detected TEXT NOT NULL, n_steps INTEGER NOT NULL, "
                    "n_drones INTEGER NOT NULL, "
                    "PRIMARY KEY (point, method, run))"
                )
                conn.execute(
                    "CREATE TABLE steps (point INTEGER NOT NULL, method TEXT NOT NULL, "
                    "run INTEGER NOT NULL, k INTEGER NOT NULL, drone INTEGER NOT NULL, "
                    f"{_column_sql()}, PRIMARY KEY (point, method, run, k, drone)) WITHOUT ROWID"
                )
                conn.execute(ESTIMATES_TABLE)
                conn.executemany("INSERT INTO meta VALUES (?, ?)", sorted(meta.items()))
                conn.executemany(
                    "INSERT INTO points VALUES (?, ?, ?)",
                    [(i, label, toml) for i, (label, toml) in enumerate(points)],
                )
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
    def open_for_resume(
        cls, path: Path, meta: dict[str, str], points: list[tuple[str, str]]
    ) -> Store:
        if path.is_symlink():
            raise ExperimentError(f"{path}: is a symbolic link; an experiment owns its database")
        conn = _connect(path)
        store = cls(path, conn)
        store.check_schema()
        store.check_integrity()
        have = store.meta()
        for key in IDENTITY_KEYS:
            if have.get(key) != meta.get(key):
                old: str | None = have.get(key)
                new: str | None = meta.get(key)
                what = key
                if key == "config_toml":
                    what, old, new = _first_difference(old, new)
                if key == "points_sha256":
                    what, old, new = store._point_difference(points)
                conn.close()
                raise ExperimentError(
                    f"{path}: cannot resume: the {what} differs from the one this experiment "
                    f"was started with (stored {_short(old)}, now {_short(new)})"
                )
        return store

    def _point_difference(self, points: list[tuple[str, str]]) -> tuple[str, str, str]:
        """The first point (and config key) that differs from ``points``."""
        have = self.points()
        if len(have) != len(points):
            return "number of points", str(len(have)), str(len(points))
        for i, ((la, ta), (lb, tb)) in enumerate(zip(have, points, strict=True)):
            if (la, ta) != (lb, tb):
                what, old, new = _first_difference(ta, tb)
                return (what if len(have) == 1 else f"{what} at point {i} ({la})"), old, new
        return "points", "", ""

    # -- writing -----------------------------------------------------------------------
    def commit_run(self, rec: RunRecord) -> None:
        """Write one run and its steps in one transaction (all or nothing)."""
        rows = list(zip(*(rec.columns[c] for c in STEP_COLUMNS), strict=True))
        with self.conn:
            self.conn.execute(
                "INSERT INTO runs VALUES (?, ?, ?, ?, ?, ?, ?, ?, ?)",
                (
                    rec.point,
                    rec.method,
                    rec.run,
                    rec.seed,
                    json.dumps(rec.starts),
                    json.dumps(rec.targets),
                    json.dumps(rec.detected),
                    rec.n_steps,
                    len(rec.starts),
                ),
            )
            marks = ", ".join("?" * (len(STEP_COLUMNS) + 3))  # point, method, run, columns
            self.conn.executemany(
                f"INSERT INTO steps VALUES ({marks})",
                [(rec.point, rec.method, rec.run, *row) for row in rows],
            )
            if rec.estimates:
                self.conn.execute(ESTIMATES_TABLE)  # a database of an earlier 0.3 build
                self.conn.executemany(
                    "INSERT INTO estimates VALUES (?, ?, ?, ?, ?, ?, ?)",
                    [(rec.point, rec.method, rec.run, *e) for e in rec.estimates],
                )
            if rec.maps is not None:
                self.conn.execute(MAPS_TABLE)
                self.conn.execute(
                    "INSERT INTO maps VALUES (?, ?, ?, ?)",
                    (rec.point, rec.method, rec.run, sqlite3.Binary(rec.maps)),
                )

    def final_maps(self, point: int, method: str, runs: list[int]) -> list[bytes]:
        """The stored final maps of ``runs`` (geographic areas; empty if none stored)."""
        have = self.conn.execute(
            "SELECT name FROM sqlite_master WHERE type = 'table' AND name = 'maps'"
        ).fetchone()
        if have is None or not runs:
            return []
        rows = self.conn.execute(
            "SELECT run, layers FROM maps WHERE point = ? AND method = ? ORDER BY run",
            (point, method),
        ).fetchall()
        want = set(runs)
        return [bytes(blob) for run, blob in rows if run in want]

    def estimates(
        self, method: str, run: int, point: int = 0
    ) -> list[tuple[int, float, float, float]]:
        """The final estimates ``(cell, x_m, y_m, presence)`` of one run, by cell (none for
        a database made before the table existed)."""
        if not self._has_table("estimates"):
            return []
        return self.conn.execute(
            "SELECT cell, x_m, y_m, presence FROM estimates "
            "WHERE point = ? AND method = ? AND run = ? ORDER BY cell",
            (point, method, run),
        ).fetchall()

    def _has_table(self, name: str) -> bool:
        return (
            self.conn.execute(
                "SELECT 1 FROM sqlite_master WHERE type = 'table' AND name = ?", (name,)
            ).fetchone()
            is not None
        )

    # -- reading -----------------------------------------------------------------------
    def meta(self) -> dict[str, str]:
        return dict(self.conn.execute("SELECT key, value FROM meta").fetchall())

    def points(self) -> list[tuple[str, str]]:
        """Each point's (label, resolved config TOML), in point order."""
        return [
            (label, toml)
            for _, label, toml in self.conn.execute(
                "SELECT point, label, config_toml FROM points ORDER BY point"
            )
        ]

    def done(self) -> set[tuple[int, str, int]]:
        """Every finished (point, method, run)."""
        rows = self.conn.execute("SELECT point, method, run FROM runs")
        return {(int(p), m, int(r)) for p, m, r in rows}

    def runs(self, point: int = 0) -> list[dict[str, Any]]:
        cur = self.conn.execute(
            "SELECT method, run, seed, starts, targets, detected, n_steps, n_drones "
            "FROM runs WHERE point = ? ORDER BY method, run",
            (point,),
        )
        keys = [d[0] for d in cur.description]
        out = [dict(zip(keys, row, strict=True)) for row in cur]
        for r in out:
            r["targets"] = np.asarray(json.loads(r["targets"]), dtype=np.float64).reshape(-1, 2)
            r["starts"] = np.asarray(json.loads(r["starts"]), dtype=np.float64).reshape(-1, 3)
            r["detected"] = np.asarray(json.loads(r["detected"]), dtype=np.int64)
        return out

    def steps(self, method: str | None = None, point: int = 0) -> Iterable[tuple]:
        """The step rows ``(method, run, *STEP_COLUMNS)`` of one point (NULL read as NaN)."""
        nan = float("nan")
        return (
            tuple(nan if v == "nan" else v for v in row) for row in self.step_text(method, point)
        )

    def step_text(self, method: str | None = None, point: int = 0) -> sqlite3.Cursor:
        """:meth:`steps` with NULL as the text ``'nan'`` (what ``str(nan)`` writes): rows a
        CSV writer takes as they come, without a pass over every value in Python."""
        cols = ", ".join(f"IFNULL({c}, 'nan')" if c in NULLABLE else c for c in STEP_COLUMNS)
        sql = f"SELECT method, run, {cols} FROM steps WHERE point = ?"
        if method is not None:
            return self.conn.execute(
                sql + " AND method = ? ORDER BY run, k, drone", (point, method)
            )
        return self.conn.execute(sql + " ORDER BY method, run, k, drone", (point,))

    def positions(self, method: str, run: int, point: int = 0) -> dict[int, np.ndarray]:
        """Each drone's end-of-step positions ``(steps, 2)`` in one run."""
        rows = self.conn.execute(
            "SELECT drone, x_m, y_m FROM steps WHERE point = ? AND method = ? AND run = ? "
            "ORDER BY drone, k",
            (point, method, run),
        ).fetchall()
        out: dict[int, list] = {}
        for d, x, y in rows:
            out.setdefault(int(d), []).append((x, y))
        return {d: np.asarray(v, dtype=np.float64) for d, v in out.items()}

    def leg_durations(self, method: str, point: int = 0) -> dict[int, np.ndarray]:
        """Each run's action durations (s), every drone's, in step order."""
        rows = self.conn.execute(
            "SELECT run, duration_s FROM steps WHERE point = ? AND method = ? "
            "ORDER BY run, k, drone",
            (point, method),
        ).fetchall()
        out: dict[int, list[float]] = {}
        for r, d in rows:
            out.setdefault(int(r), []).append(float(d))
        return {r: np.asarray(v, dtype=np.float64) for r, v in out.items()}

    def metrics(
        self,
        method: str,
        runs: list[int],
        steps: int,
        columns: Iterable[str] | None = None,
        point: int = 0,
    ) -> dict[str, np.ndarray]:
        """Every per-step column of one method as ``(len(runs), steps)`` arrays, from drone
        0's rows (the fleet columns are the same in every drone's row of a step).

        Missing (run, k) cells are NaN.
        """
        wanted = set(columns) if columns is not None else set(STEP_COLUMNS)
        cols = [c for c in STEP_COLUMNS if c not in ("k", "drone") and c in wanted]
        rows = self.conn.execute(
            f"SELECT run, k, {', '.join(cols)} FROM steps "
            "WHERE point = ? AND method = ? AND drone = 0 ORDER BY run, k",
            (point, method),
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


def _run_name(point: int, method: str, run: int) -> str:
    return f"{method} run {run}" + (f" at point {point}" if point else "")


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


def repair(path: Path) -> tuple[int, int, str]:
    """Rebuild the database at ``path`` from its whole runs; returns (kept, dropped, the
    name the damaged file was kept under).

    The whole runs (see :meth:`Store.damaged_runs`) are copied with the meta table into a
    new database built aside, checked as ``--resume`` checks it, and renamed into place;
    the damaged file is kept beside it as ``runs.sqlite.damaged`` (or ``.damaged.1``, ...:
    an earlier one is never replaced). ``--resume`` then recomputes the dropped runs. A
    database whose damage is not in its runs (its meta or points) cannot be repaired: one
    line, and nothing is left behind.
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
    damaged, problems = store.damaged_runs()
    if problems:
        src.close()
        raise ExperimentError(
            f"{path}: cannot repair: {'; '.join(problems)}; run it again in a new directory"
        )
    bad = set(damaged)
    kept = 0
    try:
        points = store.points()
    except sqlite3.Error as exc:
        src.close()
        raise ExperimentError(
            f"{path}: its points table is unreadable ({exc}); cannot repair"
        ) from None
    aside = path.with_name(path.name + ".repaired")
    rebuilt = Store.create(aside, meta, points)
    try:
        for p, m, r, seed, starts, targets, detected in src.execute(
            "SELECT point, method, run, seed, starts, targets, detected FROM runs"
        ):
            if (p, m, r) in bad:
                continue
            try:
                steps = src.execute(
                    f"SELECT {', '.join(STEP_COLUMNS)} FROM steps "
                    "WHERE point = ? AND method = ? AND run = ? ORDER BY k, drone",
                    (p, m, r),
                ).fetchall()
            except sqlite3.Error:
                bad.add((p, m, r))
                continue
            columns = {c: [row[i] for row in steps] for i, c in enumerate(STEP_COLUMNS)}
            maps = store.final_maps(p, m, [r])
            rec = RunRecord(m, r, seed, json.loads(starts), json.loads(targets), columns, p,
                            json.loads(detected), maps[0] if maps else None,
                            store.estimates(m, r, p))  # fmt: skip
            rebuilt.commit_run(rec)
            kept += 1
        left, still = rebuilt.damaged_runs()
        if left or still:
            raise ExperimentError(
                f"{path}: cannot repair: the rebuilt database is still damaged "
                f"({'; '.join(still) or _run_name(*left[0])}); run it again in a new directory"
            )
    except BaseException as exc:
        rebuilt.close()
        _remove_db(aside)
        if isinstance(exc, sqlite3.Error):
            raise ExperimentError(f"{path}: cannot read it to repair ({exc})") from None
        raise
    finally:
        src.close()
    rebuilt.close()
    kept_as = _fresh(path.with_name(f"{path.name}.damaged"))
    for suffix in ("", "-wal", "-shm"):  # the damaged file's journal goes with it
        old = Path(f"{path}{suffix}")
        if old.exists():
            os.replace(old, Path(f"{kept_as}{suffix}"))
    os.replace(rebuilt.path, path)
    return kept, len(bad), kept_as.name


def _fresh(path: Path) -> Path:
    """``path``, or ``path.1``, ``path.2``, ...: the first name no file (or journal) has."""
    i = 0
    while True:
        p = path if i == 0 else path.with_name(f"{path.name}.{i}")
        if not any(Path(f"{p}{s}").exists() or Path(f"{p}{s}").is_symlink()
                   for s in ("", "-wal", "-shm")):  # fmt: skip
            return p
        i += 1


def _remove_db(path: Path) -> None:
    for suffix in ("", "-wal", "-shm", "-journal"):
        with contextlib.suppress(OSError):
            Path(f"{path}{suffix}").unlink()
