import os
import shutil
import signal
import sqlite3
import subprocess
import time

import numpy as np
import pytest
from scipy import stats

from possearch.config.scenario import from_dict, replace
from possearch.errors import ExperimentError
from possearch.experiment.runner import run_experiment
from possearch.report.tables import write_outputs
from possearch.stats import mean_band
from tests.conftest import small_dict
from tests.helpers import cli, committed, start_experiment, write_small

METHODS = ["possibilistic", "bayes-true"]


def dump(db) -> dict:
    """Everything in an experiment database, in a canonical order."""
    con = sqlite3.connect(str(db))
    try:
        return {
            "meta": con.execute("SELECT * FROM meta ORDER BY key").fetchall(),
            "points": con.execute("SELECT * FROM points ORDER BY point").fetchall(),
            "runs": con.execute("SELECT * FROM runs ORDER BY point, method, run").fetchall(),
            "steps": con.execute(
                "SELECT * FROM steps ORDER BY point, method, run, k, drone"
            ).fetchall(),
        }
    finally:
        con.close()


def test_ci_band_hand_computation():
    # runs x steps table; column 0: values 1, 2, 3, 6 -> mean 3, s = sqrt(14/3) = 2.1602,
    # t(0.975, 3) = 3.182446305, half-width = 3.1824 * 2.1602 / 2 = 3.43741
    v = np.array([[1.0, 5.0], [2.0, 5.0], [3.0, 5.0], [6.0, 5.0]])
    mean, lo, hi = mean_band(v)
    half = 3.182446305284263 * np.sqrt(14 / 3) / 2
    np.testing.assert_allclose(mean, [3.0, 5.0])
    np.testing.assert_allclose(lo, [3.0 - half, 5.0], rtol=0, atol=1e-9)
    np.testing.assert_allclose(hi, [3.0 + half, 5.0], rtol=0, atol=1e-9)
    assert stats.t.ppf(0.975, 3) == pytest.approx(3.182446305284263)


def test_workers_do_not_change_the_results(tmp_path):
    sc = from_dict(small_dict())
    a = run_experiment(sc, tmp_path / "w1", METHODS, runs=4, steps=20, seed=5, workers=1)
    b = run_experiment(sc, tmp_path / "w2", METHODS, runs=4, steps=20, seed=5, workers=2)
    assert a.computed == b.computed == 8
    assert dump(tmp_path / "w1" / "runs.sqlite") == dump(tmp_path / "w2" / "runs.sqlite")


def test_report_reproduces_tables_byte_for_byte_from_a_copied_database(tmp_path):
    cfg = write_small(tmp_path / "s.toml")
    out = tmp_path / "exp"
    r = cli(
        "experiment",
        "--config",
        str(cfg),
        "--runs",
        "3",
        "--steps",
        "15",
        "--workers",
        "2",
        "--out",
        str(out),
        "--quiet",
    )
    assert r.returncode == 0, r.stderr
    for name in (
        "mean_ospa.csv",
        "diff_ospa.csv",
        "steps.csv",
        "report.md",
        "fig1_scenario.png",
        "fig2_pd.png",
        "fig3_ospa.png",
    ):
        assert (out / name).stat().st_size > 0
    header = (out / "mean_ospa.csv").read_text().splitlines()[0].split(",")
    assert header == [
        "k",
        "possibilistic",
        "possibilistic_lo",
        "possibilistic_hi",
        "bayes-true",
        "bayes-true_lo",
        "bayes-true_hi",
        "bayes-mid",
        "bayes-mid_lo",
        "bayes-mid_hi",
    ]
    copy = tmp_path / "copy"
    copy.mkdir()
    shutil.copy(out / "runs.sqlite", copy / "runs.sqlite")
    r = cli("report", str(copy), "--no-figures")
    assert r.returncode == 0, r.stderr
    for name in ("mean_ospa.csv", "diff_ospa.csv", "steps.csv", "report.md"):
        assert (copy / name).read_bytes() == (out / name).read_bytes(), name
    report = (out / "report.md").read_text()
    assert "| 15 | possibilistic |" in report and "Bayes-matched is best" in report
    assert "*assumption*" in report and "tau = 0.8" in report
    # the cost table against the steps' own counts (greedy: the admissible actions)
    steps = np.genfromtxt(out / "steps.csv", delimiter=",", names=True, dtype=None,
                          encoding="utf-8")  # fmt: skip
    for m in ("possibilistic", "bayes-true"):
        e = steps["planner_evaluations"][steps["method"] == m]
        assert 0 < e.mean() <= 18
        assert f"| {m} | {e.mean():.1f} | {e.max():.0f} | {e.sum():.0f} |" in report


def test_non_empty_directory_is_refused_and_resume_refuses_other_config(tmp_path):
    sc = from_dict(small_dict())
    out = tmp_path / "e"
    run_experiment(sc, out, METHODS, runs=2, steps=5, seed=1, workers=1)
    with pytest.raises(ExperimentError, match="not empty .* pass --resume"):
        run_experiment(sc, out, METHODS, runs=2, steps=5, seed=1, workers=1)
    other = replace(sc, search=sc.search.__class__(**{**sc.search.__dict__, "tau": 0.9}))
    with pytest.raises(
        ExperimentError,
        match=r"cannot resume: the config key search.tau differs .*\(stored .0.8., now .0.9.\)",
    ):
        run_experiment(other, out, METHODS, runs=2, steps=5, seed=1, resume=True)
    with pytest.raises(ExperimentError, match="cannot resume: the seed differs"):
        run_experiment(sc, out, METHODS, runs=2, steps=5, seed=2, resume=True)
    again = run_experiment(sc, out, METHODS, runs=2, steps=5, seed=1, resume=True)
    assert again.computed == 0 and again.skipped == 4
    (tmp_path / "junk").mkdir()
    (tmp_path / "junk" / "x").write_text("x")
    with pytest.raises(ExperimentError, match="holds no experiment database"):
        run_experiment(sc, tmp_path / "junk", METHODS, runs=1, steps=5, seed=1)


def _start(cfg, out, runs, extra=()):
    return start_experiment(
        cfg,
        out,
        "--methods",
        ",".join(METHODS),
        "--runs",
        str(runs),
        "--steps",
        "40",
        "--seed",
        "2",
        "--workers",
        "2",
        *extra,
    )


def _finish(p, timeout=600) -> tuple[int, str]:
    _, err = p.communicate(timeout=timeout)
    return p.returncode, err


@pytest.mark.slow
@pytest.mark.parametrize("kill_after", [0, 3, 17])
def test_sigkill_then_resume_gives_the_uninterrupted_result(tmp_path, kill_after):
    cfg = write_small(tmp_path / "s.toml")
    runs = 15
    ref = tmp_path / "ref"
    rc, err = _finish(_start(cfg, ref, runs))
    assert rc == 0, err
    out = tmp_path / "killed"
    p = _start(cfg, out, runs)
    db = out / "runs.sqlite"
    deadline = time.time() + 300
    while committed(db) < kill_after and p.poll() is None and time.time() < deadline:
        time.sleep(0.005)
    if kill_after == 0:
        while not db.exists() and time.time() < deadline:
            time.sleep(0.005)
    os.killpg(p.pid, signal.SIGKILL)  # the client and its workers, no cleanup
    _finish(p, timeout=60)
    partial = committed(db)
    assert partial < 2 * runs  # really interrupted
    if not db.exists():  # killed while creating: nothing was committed, nothing to check
        assert partial == 0
        rc, err = _finish(_start(cfg, out, runs, ("--resume",)))
        assert rc == 0, err
        assert dump(db) == dump(ref / "runs.sqlite")
        return
    con = sqlite3.connect(str(db))
    try:
        assert con.execute("PRAGMA integrity_check").fetchone()[0] == "ok"
        # a run is all in or absent: every stored run has all its steps
        bad = con.execute(
            "SELECT r.method, r.run FROM runs r LEFT JOIN steps s ON r.method = s.method "
            "AND r.run = s.run GROUP BY r.method, r.run HAVING count(s.k) != 40"
        ).fetchall()
        orphans = con.execute(
            "SELECT count(*) FROM steps s WHERE NOT EXISTS (SELECT 1 FROM runs r WHERE "
            "r.method = s.method AND r.run = s.run)"
        ).fetchone()[0]
    finally:
        con.close()
    assert bad == [] and orphans == 0
    rc, err = _finish(_start(cfg, out, runs, ("--resume",)))
    assert rc == 0, err
    assert dump(db) == dump(ref / "runs.sqlite")


def test_unwritable_location_is_reported_before_any_work(tmp_path):
    blocker = tmp_path / "file"
    blocker.write_text("x")
    r = cli("experiment", "--runs", "1", "--steps", "2", "--out", str(blocker / "sub"))
    assert r.returncode == 2
    assert r.stderr.startswith("error: ") and "cannot write results here" in r.stderr
    assert "Traceback" not in r.stderr


def _mount_tmpfs(path, size, ro=False) -> bool:
    path.mkdir(parents=True, exist_ok=True)
    opts = f"size={size}" + (",ro" if ro else "")
    res = subprocess.run(
        ["mount", "-t", "tmpfs", "-o", opts, "tmpfs", str(path)], capture_output=True
    )
    return res.returncode == 0


def test_read_only_filesystem_is_reported_before_any_work(tmp_path, monkeypatch):
    mnt = tmp_path / "ro"
    if _mount_tmpfs(mnt, "1m", ro=True):
        try:
            r = cli("experiment", "--runs", "1", "--steps", "2", "--out", str(mnt / "exp"))
        finally:
            subprocess.run(["umount", str(mnt)], check=True)
        assert r.returncode == 2 and "cannot write results here" in r.stderr
        assert "Read-only file system" in r.stderr
    else:  # no mount here: the same check with the OS error injected
        import errno

        import possearch.experiment.runner as ex

        def ro_mkdir(*a, **k):
            raise OSError(errno.EROFS, "Read-only file system")

        monkeypatch.setattr(ex.Path, "mkdir", ro_mkdir)
        with pytest.raises(ExperimentError, match="Read-only file system"):
            ex.check_writable(mnt / "exp")


def _full_disk_run(tmp_path):
    cfg = write_small(tmp_path / "s.toml")
    mnt = tmp_path / "tiny"
    if not _mount_tmpfs(mnt, "320k"):
        return None
    try:
        r = cli(
            "experiment",
            "--config",
            str(cfg),
            "--methods",
            ",".join(METHODS),
            "--runs",
            "60",
            "--steps",
            "40",
            "--workers",
            "1",
            "--out",
            str(mnt / "e"),
            "--no-figures",
        )
        shutil.copytree(mnt / "e", tmp_path / "saved")
    finally:
        subprocess.run(["umount", str(mnt)], check=True)
    return r


def test_full_disk_fails_cleanly_and_keeps_finished_runs(tmp_path, monkeypatch):
    r = _full_disk_run(tmp_path)
    if r is not None:
        assert r.returncode == 2, r.stderr
        assert "cannot commit run" in r.stderr and "Traceback" not in r.stderr
        db = tmp_path / "saved" / "runs.sqlite"
    else:  # no mount here: inject the error SQLite raises on a full disk
        import possearch.experiment.store as st

        real = st.Store.commit_run
        calls = {"n": 0}

        def failing(self, rec):
            calls["n"] += 1
            if calls["n"] > 5:
                raise sqlite3.OperationalError("database or disk is full")
            real(self, rec)

        monkeypatch.setattr(st.Store, "commit_run", failing)
        sc = from_dict(small_dict())
        with pytest.raises(ExperimentError, match="cannot commit run .* --resume"):
            run_experiment(sc, tmp_path / "saved", METHODS, runs=10, steps=40, seed=0)
        db = tmp_path / "saved" / "runs.sqlite"
    con = sqlite3.connect(str(db))
    try:
        assert con.execute("PRAGMA integrity_check").fetchone()[0] == "ok"
        n_runs = con.execute("SELECT count(*) FROM runs").fetchone()[0]
        n_steps = con.execute("SELECT count(*) FROM steps").fetchone()[0]
    finally:
        con.close()
    assert n_runs > 0 and n_steps == 40 * n_runs
    # the saved runs report fine
    write_outputs(tmp_path / "saved", figures=False)


@pytest.mark.slow
def test_ctrl_c_stops_cleanly_and_resume_completes(tmp_path):
    cfg = write_small(tmp_path / "s.toml")
    runs = 15
    rc, err = _finish(_start(cfg, tmp_path / "ref", runs))
    assert rc == 0, err
    out = tmp_path / "int"
    p = _start(cfg, out, runs)
    deadline = time.time() + 300
    while committed(out / "runs.sqlite") < 3 and p.poll() is None and time.time() < deadline:
        time.sleep(0.005)
    os.killpg(p.pid, signal.SIGINT)  # what Ctrl-C sends to the foreground group
    rc, err = _finish(p, timeout=120)
    assert rc == 130, err  # 30 runs, interrupted after 3: it cannot have finished
    assert err.strip().splitlines() == [
        "error: interrupted; every finished run is saved (continue with --resume)"
    ]
    assert 3 <= committed(out / "runs.sqlite") < 2 * runs
    rc, err = _finish(_start(cfg, out, runs, ("--resume",)))
    assert rc == 0, err
    assert dump(out / "runs.sqlite") == dump(tmp_path / "ref" / "runs.sqlite")


def test_steps_csv_of_the_forked_writer_equals_the_inline_one(tmp_path, monkeypatch):
    """steps.csv is written by a forked process with its own connection (issue 26) when the
    database is known whole; without fork it is written here, in turn: the same bytes, and
    the other tables too."""
    import possearch.report.tables as tables

    sc = from_dict(small_dict())
    out = tmp_path / "e"
    run_experiment(sc, out, METHODS, runs=3, steps=12, seed=2)
    names = ("mean_ospa.csv", "diff_ospa.csv", "mean_pos.csv", "steps.csv", "report.md")
    write_outputs(out, figures=False, checked=True)
    forked = {n: (out / n).read_bytes() for n in names}
    for n in names:
        (out / n).unlink()
    monkeypatch.setattr(tables, "fork_context", lambda: None)  # as where there is no fork
    assert "steps.csv" in write_outputs(out, figures=False, checked=True)
    for n in names:
        assert (out / n).read_bytes() == forked[n], n
    assert forked["steps.csv"].count(b"\n") == 1 + 3 * len(METHODS) * 12


def test_a_failing_steps_writer_is_one_line_and_leaves_no_temporary_file(tmp_path):
    sc = from_dict(small_dict())
    out = tmp_path / "e"
    run_experiment(sc, out, METHODS, runs=2, steps=5, seed=2)
    (out / "steps.csv").mkdir()  # the rename onto it fails in the writer's process
    with pytest.raises(ExperimentError, match=r"steps.csv: cannot write \(Is a directory\)$"):
        write_outputs(out, figures=False, checked=True)  # the writer's error, in one line
    assert not [p.name for p in out.iterdir() if p.name.startswith(".")]
