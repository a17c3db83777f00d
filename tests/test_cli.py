import csv
import json
import subprocess
import sys

import pytest

from possearch.records import STEP_COLUMNS
from tests.helpers import cli, write_small


def test_run_writes_every_file_with_its_columns(tmp_path):
    cfg = write_small(tmp_path / "small.toml")
    out = tmp_path / "run"
    r = cli(
        "run",
        "--config",
        str(cfg),
        "--method",
        "bayes-mid",
        "--seed",
        "3",
        "--steps",
        "12",
        "--out",
        str(out),
        "--animate",
    )
    assert r.returncode == 0, r.stderr
    for name in (
        "steps.csv",
        "targets.csv",
        "summary.json",
        "scenario.png",
        "pd.png",
        "maps.png",
        "mission.gif",
    ):
        assert (out / name).stat().st_size > 0, name
    rows = list(csv.DictReader((out / "steps.csv").read_text().splitlines()))
    assert list(rows[0]) == list(STEP_COLUMNS)
    assert [int(r["k"]) for r in rows] == list(range(1, 13))
    assert all(float(r["ospa_m"]) <= 50_000.0 for r in rows)
    targets = list(csv.DictReader((out / "targets.csv").read_text().splitlines()))
    assert len(targets) == 8 and list(targets[0]) == ["x_m", "y_m", "detected_k", "detected_s"]
    s = json.loads((out / "summary.json").read_text())
    assert s["seed"] == 3 and s["method"] == "bayes-mid" and s["possearch_version"]
    assert s["echo"]["tau"] == 0.8 and s["echo"]["zeta"] == 0.8
    assert s["echo"]["detection_model"] == "combined"
    assert s["final"]["k"] == 12 and s["config"]["area"]["width_m"] == 20_000.0
    assert "tau 0.8" in r.stdout


def test_same_seed_gives_byte_identical_steps_csv(tmp_path):
    cfg = write_small(tmp_path / "small.toml")
    outs = []
    for i in range(2):
        out = tmp_path / f"r{i}"
        r = cli(
            "run",
            "--config",
            str(cfg),
            "--seed",
            "4",
            "--steps",
            "25",
            "--out",
            str(out),
            "--no-figures",
            "--quiet",
        )
        assert r.returncode == 0, r.stderr
        assert r.stdout == ""
        outs.append((out / "steps.csv").read_bytes())
    assert outs[0] == outs[1]


def test_config_round_trips_through_the_cli(tmp_path):
    r = cli("config", "--preset", "paper")
    assert r.returncode == 0
    (tmp_path / "p.toml").write_text(r.stdout)
    again = cli("config", "--config", str(tmp_path / "p.toml"))
    assert again.stdout == r.stdout


def test_presets_and_methods_listed():
    r = cli("presets")
    assert r.returncode == 0
    names = [line.split()[0] for line in r.stdout.splitlines() if line.startswith("  ")]
    assert names == ["paper", "paper-lowfa", "drift-piw", "robustness"]
    assert r.stdout.splitlines()[0].startswith("scenarios") and "sweeps" in r.stdout
    m = cli("methods")
    assert {line.split()[0] for line in m.stdout.splitlines()} >= {
        "possibilistic",
        "bayes-true",
        "bayes-mid",
        "bayes-lo",
        "bayes-hi",
        "possibilistic-profile",
        "possibilistic-shared",
        "greedy",
        "lawnmower",
    }


@pytest.mark.parametrize("cmd", ["run", "experiment", "report", "presets", "config", "methods"])
def test_help_explains_options(cmd):
    r = cli(cmd, "--help")
    assert r.returncode == 0 and "usage" in r.stdout


def _one_error_line(r, *needles):
    assert r.returncode == 2, (r.returncode, r.stdout, r.stderr)
    lines = [x for x in r.stderr.splitlines() if x.strip()]
    assert len(lines) == 1, r.stderr
    assert lines[0].startswith("error: ")
    assert "Traceback" not in r.stderr
    for n in needles:
        assert n in lines[0], lines[0]


def test_bad_inputs_exit_2_with_one_line(tmp_path):
    out = str(tmp_path / "o")
    _one_error_line(
        cli("run", "--method", "bayes-tru", "--out", out), "--method", "did you mean 'bayes-true'"
    )
    _one_error_line(cli("run", "--preset", "nope", "--out", out), "preset", "'nope'")
    _one_error_line(
        cli("run", "--config", str(tmp_path / "missing.toml"), "--out", out), "file not found"
    )
    bad = write_small(tmp_path / "bad.toml", sensor={"false_alarm": 1.5})
    _one_error_line(cli("run", "--config", str(bad), "--out", out), "sensor.false_alarm", "got 1.5")
    bad = write_small(tmp_path / "bad2.toml", area={"width_m": 0.0})
    _one_error_line(cli("run", "--config", str(bad), "--out", out), "area.width_m")
    _one_error_line(cli("run", "--steps", "0", "--out", out), "--steps")
    _one_error_line(cli("run", "--seed", "x", "--out", out), "--seed")
    _one_error_line(cli("run", "--bogus", "--out", out), "unrecognized arguments")
    _one_error_line(
        cli("experiment", "--methods", "possibilistic,foo", "--out", out), "--methods", "'foo'"
    )
    _one_error_line(cli("experiment", "--scheduler", "udp://x", "--out", out), "--scheduler")
    _one_error_line(cli("report", str(tmp_path)), "no experiment database")


def test_run_refuses_a_non_empty_directory(tmp_path):
    (tmp_path / "keep.txt").write_text("precious")
    _one_error_line(cli("run", "--out", str(tmp_path)), "not empty")
    assert (tmp_path / "keep.txt").read_text() == "precious"


def test_progress_bar_on_a_terminal_and_one_line_otherwise(tmp_path):
    import os
    import pty
    import subprocess
    import sys

    from tests.helpers import ROOT

    cfg = write_small(tmp_path / "s.toml")
    argv = [
        sys.executable,
        "-m",
        "possearch",
        "experiment",
        "--config",
        str(cfg),
        "--runs",
        "3",
        "--steps",
        "5",
        "--workers",
        "1",
        "--no-figures",
    ]
    # stderr a terminal: a tqdm bar with the count, the rate and the ETA
    import fcntl
    import struct
    import termios

    leader, follower = pty.openpty()
    fcntl.ioctl(follower, termios.TIOCSWINSZ, struct.pack("HHHH", 40, 120, 0, 0))
    p = subprocess.Popen(
        [*argv, "--out", str(tmp_path / "tty")],
        cwd=ROOT,
        stdout=subprocess.DEVNULL,
        stderr=follower,
        stdin=subprocess.DEVNULL,
    )
    os.close(follower)
    chunks = []
    while True:
        try:
            data = os.read(leader, 4096)
        except OSError:
            break
        if not data:
            break
        chunks.append(data)
    p.wait(timeout=300)
    os.close(leader)
    bar = b"".join(chunks).decode(errors="replace")
    assert p.returncode == 0
    assert "missions" in bar and "9/9" in bar and "run/s" in bar
    # not a terminal: no bar, one summary line on stdout
    r = cli(*argv[3:], "--out", str(tmp_path / "pipe"))
    assert r.returncode == 0 and r.stderr == ""
    assert len(r.stdout.strip().splitlines()) == 1 and "9 runs computed" in r.stdout


def test_greedy_suffix_runs_the_same_mission_from_the_cli(tmp_path):
    cfg = write_small(tmp_path / "s.toml")
    outs = []
    for i, method in enumerate(("possibilistic", "possibilistic:greedy")):
        out = tmp_path / f"r{i}"
        r = cli("run", "--config", str(cfg), "--method", method, "--steps", "8", "--out",
                str(out), "--no-figures", "--quiet")  # fmt: skip
        assert r.returncode == 0, r.stderr
        outs.append((out / "steps.csv").read_bytes())
    assert outs[0] == outs[1]


def test_set_runs_fleets_masks_and_priors_end_to_end(tmp_path):
    import numpy as np

    mask = np.ones((18, 20), dtype=bool)
    mask[9:, 10:] = False
    np.save(tmp_path / "m.npy", mask)
    cfg = write_small(tmp_path / "s.toml")
    for i, sets in enumerate(
        (["drone.count=2"], [f"area.mask_file={tmp_path / 'm.npy'}"], ["prior.hi=0.3"])
    ):
        out = tmp_path / f"o{i}"
        args = [a for s in sets for a in ("--set", s)]
        r = cli("run", "--config", str(cfg), *args, "--steps", "6", "--out", str(out))
        assert r.returncode == 0, r.stderr
        for name in ("steps.csv", "targets.csv", "summary.json", "scenario.png", "pd.png",
                     "maps.png"):  # fmt: skip
            assert (out / name).stat().st_size > 0, name
        header = (out / "steps.csv").read_text().splitlines()[0].split(",")
        assert header == list(STEP_COLUMNS)
    rows = (tmp_path / "o0" / "steps.csv").read_text().splitlines()[1:]
    assert [r.split(",")[1] for r in rows[:4]] == ["0", "1", "0", "1"]  # drone column


def test_methods_lists_beliefs_and_planners():
    r = cli("methods")
    assert r.returncode == 0
    assert "belief models" in r.stdout and "planners" in r.stdout
    assert "bayes-true" in r.stdout and "greedy" in r.stdout


def _entry_point(code: str) -> subprocess.CompletedProcess:
    # the console entry point (possearch.cli.run) in a fresh interpreter, output piped
    return subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                          timeout=120)  # fmt: skip


def test_the_entry_point_keeps_exit_codes_output_and_atexit_handlers():
    # the entry point ends without the interpreter's teardown: the exit code, everything
    # printed (piped, so block-buffered) and every atexit handler a package registered
    # (after the command's own output) are kept
    ok = _entry_point(
        "import atexit, sys\n"
        "atexit.register(lambda: print('handler ran'))\n"
        "sys.argv = ['possearch', 'presets']\n"
        "from possearch.cli import run\n"
        "run()\n"
    )
    assert ok.returncode == 0, ok.stderr
    assert "paper" in ok.stdout and ok.stdout.rstrip().endswith("handler ran")
    bad = _entry_point(
        "import atexit, sys\n"
        "atexit.register(lambda: sys.stderr.write('handler ran\\n'))\n"
        "sys.argv = ['possearch', 'run', '--preset', 'no-such-preset', '--out', 'x']\n"
        "from possearch.cli import run\n"
        "run()\n"
    )
    assert bad.returncode == 2
    lines = bad.stderr.strip().splitlines()
    assert lines[0].startswith("error: ") and "no-such-preset" in lines[0]
    assert lines[-1] == "handler ran"


def test_the_entry_point_waits_for_a_live_thread_as_the_normal_exit_does():
    # with another (non-daemon) thread alive the normal exit runs, which waits for it
    got = _entry_point(
        "import sys, threading, time\n"
        "def late():\n"
        "    time.sleep(0.5)\n"
        "    print('thread finished', flush=True)\n"
        "threading.Thread(target=late).start()\n"
        "sys.argv = ['possearch', 'presets']\n"
        "from possearch.cli import run\n"
        "run()\n"
    )
    assert got.returncode == 0, got.stderr
    assert got.stdout.rstrip().endswith("thread finished")
