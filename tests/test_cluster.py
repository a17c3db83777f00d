"""Dask distributed execution: a real scheduler and workers on 127.0.0.1 (issue 5)."""

import os
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import pytest

from possearch.config.scenario import from_dict
from possearch.experiment.runner import run_experiment
from possearch.methods import _BELIEFS, register_method
from tests.conftest import small_dict
from tests.helpers import ROOT, cli, committed, start_experiment, write_small
from tests.test_experiment import dump

BIN = Path(sys.executable).parent


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


class Cluster:
    """A scheduler and worker processes, torn down (killed) at the end."""

    def __init__(self, tmp: Path, n_workers: int) -> None:
        self.port = _free_port()
        self.address = f"tcp://127.0.0.1:{self.port}"
        self.procs: list[subprocess.Popen] = []
        self.logs = tmp
        self.scheduler = self._spawn(
            "scheduler",
            [
                str(BIN / "dask"),
                "scheduler",
                "--host",
                "127.0.0.1",
                "--port",
                str(self.port),
                "--no-dashboard",
            ],
        )
        self.workers = [
            self._spawn(
                f"worker{i}",
                [
                    str(BIN / "dask"),
                    "worker",
                    self.address,
                    "--nthreads",
                    "1",
                    "--no-nanny",
                    "--no-dashboard",
                    "--host",
                    "127.0.0.1",
                ],
            )
            for i in range(n_workers)
        ]
        self._wait_for_workers(n_workers)

    def _spawn(self, name, argv):
        log = open(self.logs / f"{name}.log", "w")
        p = subprocess.Popen(
            argv, stdout=log, stderr=subprocess.STDOUT, cwd=ROOT, start_new_session=True
        )
        log.close()
        self.procs.append(p)
        return p

    def _wait_for_workers(self, n, timeout=120):
        from distributed import Client

        deadline = time.time() + timeout
        with Client(self.address, timeout=timeout) as c:
            while len(c.scheduler_info()["workers"]) < n:
                if time.time() > deadline:
                    raise TimeoutError("workers did not register")
                time.sleep(0.2)

    def close(self):
        for p in self.procs:
            if p.poll() is None:
                os.killpg(p.pid, signal.SIGKILL)
            p.wait(timeout=30)


@pytest.fixture
def cluster(tmp_path):
    c = Cluster(tmp_path, 2)
    yield c
    c.close()


@pytest.mark.slow
def test_dask_cluster_gives_the_local_result(tmp_path, cluster):
    cfg = write_small(tmp_path / "s.toml")
    common = [
        "experiment",
        "--config",
        str(cfg),
        "--runs",
        "4",
        "--steps",
        "15",
        "--seed",
        "3",
        "--no-figures",
        "--quiet",
    ]
    r = cli(*common, "--workers", "2", "--out", str(tmp_path / "local"))
    assert r.returncode == 0, r.stderr
    r = cli(*common, "--scheduler", cluster.address, "--out", str(tmp_path / "dask"))
    assert r.returncode == 0, r.stderr
    assert dump(tmp_path / "dask" / "runs.sqlite") == dump(tmp_path / "local" / "runs.sqlite")
    # --resume over Dask: nothing to do, nothing duplicated
    r = cli(*common, "--scheduler", cluster.address, "--out", str(tmp_path / "dask"), "--resume")
    assert r.returncode == 0, r.stderr
    assert dump(tmp_path / "dask" / "runs.sqlite") == dump(tmp_path / "local" / "runs.sqlite")


@pytest.mark.slow
def test_killed_worker_is_survived(tmp_path, cluster):
    cfg = write_small(tmp_path / "s.toml")
    out = tmp_path / "dask"
    runs = 30
    p = start_experiment(
        cfg, out, "--runs", str(runs), "--steps", "40", "--scheduler", cluster.address
    )
    db = out / "runs.sqlite"
    deadline = time.time() + 300
    while committed(db) < 5 and p.poll() is None and time.time() < deadline:
        time.sleep(0.01)
    assert p.poll() is None, "experiment ended before a worker could be killed"
    victim = cluster.workers[0]
    os.killpg(victim.pid, signal.SIGKILL)
    _, err = p.communicate(timeout=600)
    assert p.returncode == 0, err
    assert victim.poll() is not None
    d = dump(db)
    keys = [(row[1], row[2]) for row in d["runs"]]  # (point, method, run, ...)
    assert len(keys) == len(set(keys)) == 3 * runs
    assert len(d["steps"]) == 3 * runs * 40


def test_local_cluster_and_deterministic_failures(tmp_path):
    """local:N starts a LocalCluster; a failing task is reported, the rest carry on."""
    sc = from_dict(small_dict())
    res = run_experiment(
        sc,
        tmp_path / "lc",
        ["possibilistic", "bayes-true"],
        runs=2,
        steps=5,
        seed=1,
        scheduler="local:2",
    )
    assert res.computed == 4 and not res.failures
    ref = run_experiment(
        sc, tmp_path / "ref", ["possibilistic", "bayes-true"], runs=2, steps=5, seed=1, workers=1
    )
    assert ref.computed == 4
    assert dump(tmp_path / "lc" / "runs.sqlite") == dump(tmp_path / "ref" / "runs.sqlite")


def test_failing_run_is_reported_and_others_continue(tmp_path):
    def boom(scenario, name):
        raise RuntimeError("kaboom")

    register_method("boom", boom, "always fails (test)")
    try:
        sc = from_dict(small_dict())
        res = run_experiment(
            sc, tmp_path / "f", ["bayes-true", "boom"], runs=3, steps=5, seed=4, workers=2
        )
    finally:
        del _BELIEFS["boom"]
    assert res.computed == 3
    assert sorted((f.method, f.run, f.seed) for f in res.failures) == [
        ("boom", 0, 4),
        ("boom", 1, 4),
        ("boom", 2, 4),
    ]
    assert all("kaboom" in f.message for f in res.failures)


def test_cli_reports_failures_and_exits_non_zero(tmp_path, monkeypatch, capsys):
    from possearch import cli as cli_mod

    def boom(scenario, name):
        raise RuntimeError("kaboom")

    register_method("boom", boom, "always fails (test)")
    try:
        code = cli_mod.main(
            [
                "experiment",
                "--config",
                str(write_small(tmp_path / "s.toml")),
                "--methods",
                "bayes-true,boom",
                "--runs",
                "2",
                "--steps",
                "4",
                "--workers",
                "1",
                "--out",
                str(tmp_path / "e"),
                "--quiet",
                "--no-figures",
            ]
        )
    finally:
        del _BELIEFS["boom"]
    err = capsys.readouterr().err
    assert code == 1
    assert "error: run failed: method boom, run 0, seed 0: RuntimeError: kaboom" in err


def test_missing_extra_gives_one_line(monkeypatch, tmp_path):
    import builtins

    real = builtins.__import__

    def no_distributed(name, *a, **k):
        if name == "distributed" or name.startswith("distributed."):
            raise ImportError("no distributed")
        return real(name, *a, **k)

    monkeypatch.setattr(builtins, "__import__", no_distributed)
    from possearch.errors import PossearchError
    from possearch.experiment.executors import check_scheduler

    with pytest.raises(PossearchError, match=r"pip install 'possearch\[cluster\]'"):
        check_scheduler("tcp://127.0.0.1:1")


@pytest.mark.slow
def test_a_lost_scheduler_is_one_line_and_resume_continues(tmp_path, cluster):
    cfg = write_small(tmp_path / "s.toml")
    out = tmp_path / "dask"
    p = start_experiment(cfg, out, "--runs", "300", "--steps", "40", "--scheduler",
                         cluster.address)  # fmt: skip
    db = out / "runs.sqlite"
    deadline = time.time() + 300
    while committed(db) < 5 and p.poll() is None and time.time() < deadline:
        time.sleep(0.01)
    assert p.poll() is None
    os.killpg(cluster.scheduler.pid, signal.SIGKILL)
    _, err = p.communicate(timeout=300)
    assert p.returncode == 2, err
    lines = err.strip().splitlines()
    assert len(lines) == 1 and "lost the Dask scheduler" in lines[0], err
    assert "--resume" in lines[0]
    n = committed(db)
    assert n >= 5
    r = cli("experiment", "--config", str(cfg), "--runs", "300", "--steps", "40", "--out",
            str(out), "--resume", "--quiet", "--no-figures", "--runs", "2")  # fmt: skip
    assert r.returncode == 2 and "cannot resume: the runs differs" in r.stderr


@pytest.mark.slow
def test_ctrl_c_on_a_local_dask_cluster_is_one_line(tmp_path):
    cfg = write_small(tmp_path / "s.toml")
    out = tmp_path / "local"
    p = start_experiment(cfg, out, "--runs", "300", "--steps", "40", "--scheduler", "local:2")
    db = out / "runs.sqlite"
    deadline = time.time() + 300
    while committed(db) < 3 and p.poll() is None and time.time() < deadline:
        time.sleep(0.01)
    assert p.poll() is None
    os.killpg(p.pid, signal.SIGINT)
    _, err = p.communicate(timeout=120)
    assert p.returncode == 130, err
    assert err.strip().splitlines() == [
        "error: interrupted; every finished run is saved (continue with --resume)"
    ]


@pytest.mark.parametrize("address", ["tcp://", "tls://", "tcp://127.0.0.1:0", "tls://127.0.0.1:1"])
def test_bad_scheduler_addresses_are_one_line(tmp_path, address):
    cfg = write_small(tmp_path / "s.toml")
    r = cli("experiment", "--config", str(cfg), "--runs", "1", "--steps", "2", "--scheduler",
            address, "--out", str(tmp_path / "e"), "--quiet", timeout=120)  # fmt: skip
    assert r.returncode == 2, r.stderr
    assert r.stderr.count("\n") == 1 and r.stderr.startswith("error: --scheduler"), r.stderr
