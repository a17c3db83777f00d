"""Processes, signals, one owner per directory, atomic outputs (issue 10)."""

from __future__ import annotations

import os
import signal
import sqlite3
import time
from pathlib import Path

import pytest

from tests.helpers import cli, committed, start_experiment, write_small


def _children(pid: int) -> list[int]:
    """Pids whose parent is ``pid`` (from /proc)."""
    out = []
    for entry in os.listdir("/proc"):
        if not entry.isdigit():
            continue
        try:
            with open(f"/proc/{entry}/stat", encoding="ascii") as fh:
                fields = fh.read().rsplit(")", 1)[1].split()
        except OSError:
            continue
        if int(fields[1]) == pid:
            out.append(int(entry))
    return out


def _alive(pid: int) -> bool:
    try:
        with open(f"/proc/{pid}/stat", encoding="ascii") as fh:
            return fh.read().rsplit(")", 1)[1].split()[0] != "Z"
    except OSError:
        return False


def _start(tmp_path: Path, out: Path, runs: int = 40):
    cfg = write_small(tmp_path / "s.toml")
    p = start_experiment(cfg, out, "--methods", "possibilistic,bayes-true", "--runs",
                         str(runs), "--steps", "40", "--workers", "2")  # fmt: skip
    deadline = time.time() + 120
    while committed(out / "runs.sqlite") < 2 and p.poll() is None and time.time() < deadline:
        time.sleep(0.01)
    workers = _children(p.pid)
    assert p.poll() is None and len(workers) >= 2, "the experiment should be running"
    return p, workers


def _gone_within(pids: list[int], seconds: float) -> bool:
    deadline = time.time() + seconds
    while time.time() < deadline:
        if not any(_alive(q) for q in pids):
            return True
        time.sleep(0.05)
    return False


@pytest.mark.slow
@pytest.mark.parametrize(("sig", "code"), [(signal.SIGTERM, 143), (signal.SIGHUP, 129)])
def test_sigterm_and_sighup_end_like_ctrl_c_without_orphans(tmp_path, sig, code):
    out = tmp_path / "e"
    p, workers = _start(tmp_path, out)
    os.kill(p.pid, sig)  # the parent alone, as `kill PID` does
    _, err = p.communicate(timeout=120)
    assert p.returncode == code, err
    name = signal.Signals(sig).name
    assert err.strip().splitlines() == [
        f"error: stopped by {name}; every finished run is saved (continue with --resume)"
    ]
    assert _gone_within(workers, 5.0)
    assert committed(out / "runs.sqlite") >= 2


@pytest.mark.slow
def test_kill_9_of_the_parent_leaves_no_worker_behind(tmp_path):
    p, workers = _start(tmp_path, tmp_path / "e")
    os.kill(p.pid, signal.SIGKILL)
    p.communicate(timeout=60)
    assert _gone_within(workers, 5.0), [q for q in workers if _alive(q)]


@pytest.mark.slow
def test_a_second_command_on_a_held_directory_is_refused_untouched(tmp_path):
    out = tmp_path / "e"
    p, _ = _start(tmp_path, out, runs=5000)  # far longer than the checks below
    try:
        before = sorted(x.name for x in out.iterdir())
        for args in (("report", str(out)),):
            r = cli(*args)
            assert r.returncode == 2
            assert r.stderr.strip().splitlines() == [
                f"error: {out}: in use by another possearch process (pid {p.pid}); "
                "wait for it or stop it"
            ]
        cfg = write_small(tmp_path / "s2.toml")
        r = cli("experiment", "--config", str(cfg), "--out", str(out), "--resume", "--runs", "1")
        assert p.poll() is None  # still running: the refusal was the lock
        assert r.returncode == 2 and "in use by another possearch process" in r.stderr
        after = sorted(x.name for x in out.iterdir() if not x.name.endswith("-wal"))
        assert [x for x in after if not x.endswith("-shm")] == [
            x for x in before if not x.endswith(("-wal", "-shm"))
        ]
    finally:
        p.kill()
        p.communicate(timeout=60)


def test_outputs_replace_a_planted_symlink_and_leave_no_temporary(tmp_path):
    cfg = write_small(tmp_path / "s.toml")
    out = tmp_path / "e"
    r = cli("experiment", "--config", str(cfg), "--methods", "bayes-true", "--runs", "2",
            "--steps", "4", "--out", str(out), "--quiet", "--workers", "1")  # fmt: skip
    assert r.returncode == 0, r.stderr
    victim = tmp_path / "victim.txt"
    victim.write_text("keep me")
    (out / "steps.csv").unlink()
    (out / "steps.csv").symlink_to(victim)
    r = cli("report", str(out))
    assert r.returncode == 0, r.stderr
    assert victim.read_text() == "keep me"
    assert not (out / "steps.csv").is_symlink()
    assert (out / "steps.csv").read_text().startswith("method,run,k,drone,")
    assert not [x for x in out.iterdir() if x.name.startswith(".")]


def test_more_workers_than_tasks_is_capped_and_said(tmp_path):
    cfg = write_small(tmp_path / "s.toml")
    r = cli("experiment", "--config", str(cfg), "--methods", "bayes-true", "--runs", "2",
            "--steps", "3", "--workers", "1000", "--out", str(tmp_path / "e"), "--quiet",
            "--no-figures")  # fmt: skip
    assert r.returncode == 0, r.stderr
    assert "note: --workers 1000: 2 tasks to run, so 2 worker processes" in r.stderr


def test_configs_out_of_proportion_are_refused_before_work():
    from possearch.config.scenario import load_config
    from possearch.errors import ConfigError

    with pytest.raises(ConfigError, match=r"drone\.scan_interval_s: 1\.2e\+05 scans in the "):
        load_config("paper", sets=["drone.scan_interval_s=1e-3"])
    with pytest.raises(ConfigError, match=r"sensor\.max_range_m: a sensing area of .* cells"):
        load_config("paper", sets=["sensor.max_range_m=5e6"])
    with pytest.raises(ConfigError, match=r"area\.cell_size_m: too many cells"):
        load_config("paper", sets=["area.cell_size_m=1e-300"])


@pytest.mark.parametrize(
    "args",
    [
        ("--runs", "1e29"),
        ("--runs", "100001"),
        ("--runs", "99999999999999999999999999999"),
    ],
)
def test_absurd_run_counts_are_one_line(args, tmp_path):
    r = cli("experiment", *args, "--out", str(tmp_path / "e"))
    assert r.returncode == 2 and r.stderr.count("\n") == 1 and "--runs" in r.stderr
    assert not (tmp_path / "e").exists()


def test_out_paths_that_cannot_be_directories_are_one_line(tmp_path):
    f = tmp_path / "file"
    f.write_text("x")
    link = tmp_path / "link"
    link.symlink_to(f)
    for out in (f, Path("/dev/null"), link, tmp_path / ("x" * 300), f / "sub"):
        for cmd in (["run", "--steps", "1"], ["experiment", "--runs", "1", "--steps", "1"]):
            r = cli(*cmd, "--out", str(out), "--no-figures")
            assert r.returncode == 2, (out, r.stderr)
            assert r.stderr.count("\n") == 1 and r.stderr.startswith("error: "), r.stderr
            assert "Traceback" not in r.stderr


def test_refused_resume_names_the_first_differing_key(tmp_path):
    cfg = write_small(tmp_path / "s.toml")
    out = tmp_path / "e"
    base = ["experiment", "--config", str(cfg), "--methods", "bayes-true", "--runs", "1",
            "--steps", "2", "--out", str(out)]  # fmt: skip
    r = cli(*base, "--quiet", "--no-figures", "--workers", "1")
    assert r.returncode == 0, r.stderr
    r = cli(*base, "--resume", "--set", "sensor.false_alarm=0.001")
    assert r.returncode == 2
    assert "the config key sensor.false_alarm differs" in r.stderr
    assert "(stored '0.005', now '0.001')" in r.stderr


def test_big_maps_are_drawn_at_screen_resolution():
    import numpy as np

    from possearch.report.plotting import SCREEN, label, screen

    v = np.arange(5000 * 3000, dtype=np.float64)
    small = screen(v, 3000, 5000)
    assert max(small.shape) <= SCREEN
    # block means: the first block of 5 x 5 cells, rows of 5000
    assert small[0, 0] == pytest.approx(np.mean([r * 5000 + c for r in range(5) for c in range(5)]))
    assert len(label("x" * 200_000)) == 80


def _small_experiment(tmp_path: Path, runs: int = 3) -> tuple[Path, list[str]]:
    cfg = write_small(tmp_path / "s.toml")
    out = tmp_path / "e"
    base = ["experiment", "--config", str(cfg), "--methods", "bayes-true,possibilistic",
            "--runs", str(runs), "--steps", "4", "--out", str(out), "--workers", "1",
            "--no-figures", "--quiet"]  # fmt: skip
    r = cli(*base)
    assert r.returncode == 0, r.stderr
    return out, base


DAMAGE = {
    "deleted steps of one run": "DELETE FROM steps WHERE method = 'bayes-true' AND run = 1 "
    "AND k = 2",
    "text in a number": "UPDATE steps SET ospa_m = 'abc' WHERE method = 'bayes-true' AND run = 0 "
    "AND k = 3",
    "garbage targets": "UPDATE runs SET targets = '[[1, 2' WHERE method = 'bayes-true' AND run = 2",
    "text seed": "UPDATE runs SET seed = 'x' WHERE method = 'possibilistic' AND run = 0",
}


@pytest.mark.parametrize("kind", sorted(DAMAGE))
def test_damaged_runs_are_refused_then_repaired_and_resumed(tmp_path, kind):
    out, base = _small_experiment(tmp_path)
    ref = {p.name: p.read_bytes() for p in out.iterdir() if p.suffix == ".csv"}
    con = sqlite3.connect(out / "runs.sqlite")
    con.execute(DAMAGE[kind])
    con.commit()
    con.close()
    for args in (("report", str(out)), (*base, "--resume")):
        r = cli(*args)
        assert r.returncode == 2, r.stderr
        assert r.stderr.count("\n") == 1 and "damaged database" in r.stderr, r.stderr
        assert f"possearch repair {out}" in r.stderr
    r = cli("repair", str(out))
    assert r.returncode == 0, r.stderr
    assert "dropped 1" in r.stdout
    assert (out / "runs.sqlite.damaged").exists()
    r = cli(*base, "--resume")
    assert r.returncode == 0, r.stderr
    # the recomputed run is the same as the lost one: the outputs are as before
    for name, data in ref.items():
        assert (out / name).read_bytes() == data, name


def test_garbage_and_truncated_files_are_one_line(tmp_path):
    out, base = _small_experiment(tmp_path)
    db = out / "runs.sqlite"
    raw = bytearray(db.read_bytes())
    db.write_bytes(bytes(raw[: len(raw) // 3]))  # truncated
    for args in (("report", str(out)), (*base, "--resume"), ("repair", str(out))):
        r = cli(*args)
        assert r.returncode == 2 and r.stderr.count("\n") == 1, (args, r.stderr)
        assert "Traceback" not in r.stderr
    db.write_bytes(b"random bytes, not a database" * 100)
    r = cli("report", str(out))
    assert r.returncode == 2 and r.stderr.count("\n") == 1 and "Traceback" not in r.stderr


def test_a_database_symlinked_from_elsewhere_is_refused(tmp_path):
    out, base = _small_experiment(tmp_path)
    other = tmp_path / "other"
    other.mkdir()
    (other / "runs.sqlite").symlink_to(out / "runs.sqlite")
    r = cli("report", str(other))
    assert r.returncode == 2 and "is a symbolic link" in r.stderr


@pytest.mark.parametrize("after", [0.15, 0.4])
def test_ctrl_c_while_the_imports_load_is_one_line(tmp_path, after):
    cfg = write_small(tmp_path / "s.toml")
    p = start_experiment(cfg, tmp_path / "e", "--runs", "50", "--workers", "1")
    time.sleep(after)
    os.killpg(p.pid, signal.SIGINT)
    _, err = p.communicate(timeout=60)
    assert p.returncode == 130, err
    assert err.strip().splitlines() == [
        "error: interrupted; every finished run is saved (continue with --resume)"
    ]


def _mount(path: Path, size: str) -> None:
    import subprocess

    path.mkdir(parents=True, exist_ok=True)
    res = subprocess.run(["mount", "-t", "tmpfs", "-o", f"size={size}", "tmpfs", str(path)],
                         capture_output=True, text=True)  # fmt: skip
    assert res.returncode == 0, f"these tests need tmpfs mounts (root): {res.stderr}"


def _umount(path: Path) -> None:
    import subprocess

    subprocess.run(["umount", str(path)], check=True)


def _fill(mnt: Path, leave: int) -> None:
    """Fill the file system at ``mnt`` until about ``leave`` bytes are free."""
    st = os.statvfs(mnt)
    free = st.f_bavail * st.f_frsize
    with open(mnt / "filler", "wb") as fh:
        fh.write(b"\0" * max(0, free - leave))
        fh.flush()
        os.fsync(fh.fileno())


def test_outputs_on_a_filling_or_read_only_disk_are_one_line_and_keep_the_old_file(tmp_path):
    import subprocess

    mnt = tmp_path / "disk"
    _mount(mnt, "3m")
    try:
        cfg = write_small(tmp_path / "s.toml")
        out = mnt / "e"
        r = cli("experiment", "--config", str(cfg), "--methods", "bayes-true", "--runs", "4",
                "--steps", "30", "--out", str(out), "--quiet", "--workers", "1")  # fmt: skip
        assert r.returncode == 0, r.stderr
        before = {p.name: p.read_bytes() for p in out.iterdir() if p.is_file()}
        _fill(mnt, 4096)
        r = cli("report", str(out))
        assert r.returncode == 2, r.stderr
        assert r.stderr.count("\n") == 1 and "cannot write" in r.stderr, r.stderr
        after = {p.name: p.read_bytes() for p in out.iterdir() if p.is_file()}
        assert after == before  # every earlier file whole, no temporary left
        # the writability probe is never left behind, even with 32 KiB free
        (mnt / "filler").unlink()
        _fill(mnt, 32 * 1024)
        r = cli("experiment", "--config", str(cfg), "--runs", "1", "--out", str(mnt / "new"))
        assert r.returncode == 2 and "cannot write results here" in r.stderr, r.stderr
        assert not list(mnt.rglob(".possearch-write-test*"))
        (mnt / "filler").unlink()
        subprocess.run(["mount", "-o", "remount,ro", str(mnt)], check=True)
        r = cli("report", str(out))
        assert r.returncode == 2 and r.stderr.count("\n") == 1, r.stderr
        assert "Read-only file system" in r.stderr
    finally:
        _umount(mnt)


@pytest.mark.parametrize(
    ("sql", "says"),
    [
        ("DROP TABLE steps", "unreadable (no such table: steps)"),
        ("UPDATE meta SET value = 'many' WHERE key = 'runs'", "meta.runs is not a whole number"),
    ],
)
def test_a_database_damaged_beyond_its_runs_is_one_line(tmp_path, sql, says):
    out, base = _small_experiment(tmp_path)
    con = sqlite3.connect(out / "runs.sqlite")
    con.execute(sql)
    con.commit()
    con.close()
    for args in (("report", str(out)), (*base, "--resume")):
        r = cli(*args)
        assert r.returncode == 2 and r.stderr.count("\n") == 1, r.stderr
        assert "damaged database" in r.stderr and says in r.stderr, r.stderr


@pytest.mark.parametrize("sig, code", [("SIGTERM", 143), ("SIGHUP", 129), ("SIGINT", 130)])
def test_a_signal_raised_inside_a_c_callback_still_ends_in_one_line(monkeypatch, capsys, sig,
                                                                    code):  # fmt: skip
    """The handler's exception raised inside a C callback (numba unpickling a cached kernel
    when SIGTERM came, seen in a fresh-clone run) reaches the command as a SystemError; the
    signal is pending, so it ends as the signal does: one line, 128 + the signal."""
    import signal

    import possearch.cli as c

    signum = getattr(signal, sig)

    def command(args):
        c._PENDING.append(signum)  # what the handler records before raising
        cause = KeyboardInterrupt() if sig == "SIGINT" else c.Terminated(signum)
        raise SystemError(
            "<function _numba_unpickle> returned a result with an exception set"
        ) from cause

    monkeypatch.setitem(c.COMMANDS, "presets", command)
    saved = {s: signal.getsignal(s) for s in (signal.SIGINT, signal.SIGTERM, signal.SIGHUP)}
    try:
        assert c.main(["presets"]) == code
    finally:
        for s, handler in saved.items():
            signal.signal(s, handler)
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and err.startswith("error: ") and "Traceback" not in err
    assert ("interrupted" if sig == "SIGINT" else f"stopped by {sig}") in err


def test_a_system_error_without_a_signal_is_not_taken_for_one(monkeypatch):
    import possearch.cli as c

    def command(args):
        raise SystemError("a real bug")

    monkeypatch.setitem(c.COMMANDS, "presets", command)
    with pytest.raises(SystemError, match="a real bug"):
        c.main(["presets"])
