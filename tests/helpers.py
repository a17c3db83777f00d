"""Helpers for tests that drive the CLI in a subprocess."""

from __future__ import annotations

import os
import signal
import sqlite3
import subprocess
import sys
from pathlib import Path

import numpy as np
import tomli_w

from possearch.reference import beliefs as reference
from tests.conftest import small_dict

ROOT = Path(__file__).resolve().parent.parent


def cli(*args: str, timeout: float = 300, **kw) -> subprocess.CompletedProcess:
    env = dict(os.environ)
    env.pop("COLUMNS", None)
    return subprocess.run(
        [sys.executable, "-m", "possearch", *args],
        capture_output=True,
        text=True,
        timeout=timeout,
        env=env,
        cwd=kw.get("cwd", ROOT),
    )


def write_small(path: Path, **over) -> Path:
    d = small_dict()
    for section, values in over.items():
        d[section].update(values)
    path.write_text(tomli_w.dumps(d), encoding="utf-8")
    return path


def as_foreground() -> None:
    """``preexec_fn`` of a child the tests interrupt: Ctrl-C's default disposition, as in a
    terminal's foreground job. A background job of a non-interactive shell (``cmd &``, as
    when a test run is started that way) inherits SIGINT ignored, and Python then installs no
    KeyboardInterrupt handler: the child would ignore the test's SIGINT. Likewise SIGHUP's
    default: under ``nohup`` it is inherited ignored, and possearch (rightly) keeps it so."""
    signal.signal(signal.SIGINT, signal.SIG_DFL)
    signal.signal(signal.SIGHUP, signal.SIG_DFL)


def start_experiment(cfg: Path, out: Path, *args: str) -> subprocess.Popen:
    """``possearch experiment --config cfg --out out ARGS`` in the background, own session.

    stdout is dropped; stderr is kept for the caller's ``communicate()``.
    """
    return subprocess.Popen(
        [
            sys.executable,
            "-m",
            "possearch",
            "experiment",
            "--config",
            str(cfg),
            "--out",
            str(out),
            "--quiet",
            "--no-figures",
            *args,
        ],
        cwd=ROOT,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.PIPE,
        text=True,
        start_new_session=True,
        preexec_fn=as_foreground,
    )


def oracle(belief):
    """``belief`` with its production (compiled) methods replaced by the NumPy reference."""
    belief.rewards_at = belief.numpy_rewards
    belief.contending_rewards = lambda ex, ey, adm, tie: belief.numpy_rewards(ex, ey, adm)

    def update_reports(cells, ranges, report_cells):
        before = belief.estimate_mask.copy()
        reference.update(belief, cells, ranges, np.isin(cells, report_cells))
        changed = np.nonzero(before != belief.estimate_mask)[0].astype(np.int64)
        return changed, belief.estimate_mask[changed]

    belief.update_reports = update_reports
    return belief


def register_oracles(names):
    """Register ``NAME-oracle`` for each belief: the same model on the NumPy reference."""
    from possearch.methods import make_belief, register_belief

    for name in names:
        register_belief(
            f"{name}-oracle",
            lambda sc, method, _n=name: oracle(make_belief(sc, _n)),
            f"{name} on the NumPy reference (tests)",
        )


def committed(db: Path) -> int:
    """Runs committed so far to an experiment database (0 while there is none)."""
    if not db.exists():
        return 0
    try:
        con = sqlite3.connect(f"file:{db}?mode=ro", uri=True, timeout=1)
        try:
            return con.execute("SELECT count(*) FROM runs").fetchone()[0]
        finally:
            con.close()
    except sqlite3.Error:
        return 0


def log_scans(monkeypatch) -> list:
    """Record every simulated scan of the missions flown from now on in this test."""
    from possearch.world.sensor import Simulator

    log: list = []
    original = Simulator.scan

    def scan(self, rng, x, y, targets):
        s = original(self, rng, x, y, targets)
        log.append(s)
        return s

    monkeypatch.setattr(Simulator, "scan", scan)
    return log
