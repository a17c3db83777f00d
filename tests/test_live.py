"""The live mission (SPEC §11.4, issue 23): the protocol, the journal, simulate against run,
crashes and resumes, bad input, TCP and its token."""

from __future__ import annotations

import json
import os
import random
import signal
import socket
import subprocess
import sys
import threading
from pathlib import Path

import numpy as np
import pytest
import tomli_w

from possearch.config.scenario import from_dict
from possearch.live.journal import Journal
from possearch.live.protocol import ProtocolError, parse
from possearch.live.server import LiveServer
from possearch.live.simulate import Link, LinkError, simulate, spawn
from possearch.mission import fly
from possearch.records import STEP_COLUMNS
from possearch.world.build import world
from tests.conftest import small_dict
from tests.helpers import ROOT, cli


class ServerLink(Link):
    """A link to a LiveServer in this process (no transport): each message is one line."""

    def __init__(self, server: LiveServer) -> None:
        self.server = server
        self.sent = 0

    def ask(self, message):
        self.sent += 1
        line = (json.dumps(message) + "\n").encode()
        return json.loads(self.server.handle_line(line))

    def close(self) -> None:
        pass


def _scenario(**over):
    d = small_dict()
    for section, values in over.items():
        d.setdefault(section, {}).update(values)
    return from_dict(d)


_OPEN: list[LiveServer] = []


@pytest.fixture(autouse=True)
def _close_servers():
    """Every in-process server's journal is closed after its test (Python 3.13 warns of an
    sqlite3 connection left to the garbage collector, and the suite makes warnings errors)."""
    yield
    while _OPEN:
        _OPEN.pop().journal.close()


def _live(tmp_path: Path, sc, method: str, seed: int = 0, name: str = "live") -> LiveServer:
    out = tmp_path / name
    out.mkdir()
    server = LiveServer(sc, method, out, seed, figures=False, log=lambda _: None)
    _OPEN.append(server)
    return server


CASES = {
    "possibilistic": ({}, "possibilistic"),
    "bayes-mid": ({}, "bayes-mid"),
    "shared:lookahead-2": ({"search": {"max_steps": 12}}, "possibilistic-shared:lookahead-2"),
    "fleet-scan-interval": (
        {"drone": {"count": 2, "scan_interval_s": 30.0}},
        "bayes-true",
    ),
    "endurance": ({"drone": {"endurance_s": 1800.0}}, "possibilistic"),
    "mcts": ({"search": {"max_steps": 8}, "planner": {"iterations": 60}}, "bayes-mid:mcts"),
}


@pytest.mark.parametrize("case", sorted(CASES))
def test_simulated_live_mission_equals_the_batch_run(tmp_path, case):
    over, method = CASES[case]
    sc = _scenario(**over)
    server = _live(tmp_path, sc, method, seed=5)
    simulate(sc, method, 5, ServerLink(server))
    live = server.live.mission.result()
    batch = fly(sc, method, 5)
    assert live.n_steps == batch.n_steps == sc.search.max_steps
    for c in STEP_COLUMNS:  # every column, exactly (NaN where both are NaN)
        np.testing.assert_array_equal(live.columns[c], batch.columns[c], err_msg=c)
    np.testing.assert_array_equal(live.phase, batch.phase)
    np.testing.assert_array_equal(live.belief.presence_map(), batch.belief.presence_map())
    np.testing.assert_array_equal(live.detected_k, batch.detected_k)


def _config(tmp_path: Path, **over) -> Path:
    d = small_dict()
    for section, values in over.items():
        d.setdefault(section, {}).update(values)
    path = tmp_path / "small.toml"
    path.write_text(tomli_w.dumps(d), encoding="utf-8")
    return path


@pytest.mark.slow
def test_simulate_over_a_pipe_and_over_tcp_writes_the_runs_steps_csv(tmp_path):
    cfg = _config(tmp_path, search={"max_steps": 25})
    r = cli("run", "--config", str(cfg), "--seed", "7", "--out", str(tmp_path / "run"),
            "--no-figures", "--quiet")  # fmt: skip
    assert r.returncode == 0, r.stderr
    r = cli("simulate", "--config", str(cfg), "--seed", "7", "--out", str(tmp_path / "pipe"),
            "--no-figures")  # fmt: skip
    assert r.returncode == 0, r.stderr
    assert "25 steps over the protocol" in r.stdout
    run_csv = (tmp_path / "run" / "steps.csv").read_bytes()
    assert (tmp_path / "pipe" / "steps.csv").read_bytes() == run_csv
    for f in ("targets.csv", "estimates.csv"):
        assert (tmp_path / "pipe" / f).read_bytes() == (tmp_path / "run" / f).read_bytes(), f
    # over TCP: possearch live --listen on a free port, possearch simulate --connect
    live = _start_live(cfg, tmp_path / "tcp", "--seed", "7", "--listen", "127.0.0.1:0",
                       stderr=subprocess.PIPE)  # fmt: skip
    port = _port_of(live)
    r = cli("simulate", "--config", str(cfg), "--seed", "7", "--connect", f"127.0.0.1:{port}")
    assert r.returncode == 0, r.stderr
    assert live.wait(timeout=60) == 0
    live.stderr.close()  # type: ignore[union-attr]
    assert (tmp_path / "tcp" / "steps.csv").read_bytes() == run_csv


def _start_live(cfg: Path, out: Path, *args: str, **kw) -> subprocess.Popen:
    """``possearch live --config cfg --out out --no-figures ARGS`` (text pipes as ``kw``)."""
    cmd = [sys.executable, "-m", "possearch", "live", "--config", str(cfg), "--out", str(out),
           "--no-figures", *args]  # fmt: skip
    return subprocess.Popen(cmd, text=True, cwd=ROOT, **kw)


def _port_of(proc: subprocess.Popen) -> int:
    for line in proc.stderr:  # type: ignore[union-attr]
        if "listening on" in line:
            return int(line.rsplit(":", 1)[1])
    raise AssertionError("possearch live did not listen")


def _kill_at(proc: subprocess.Popen, delay: float) -> threading.Timer:
    t = threading.Timer(delay, lambda: proc.poll() is None and os.kill(proc.pid, signal.SIGKILL))
    t.start()
    return t


@pytest.mark.slow
def test_kill_minus_nine_at_twenty_moments_then_resume_is_byte_identical(tmp_path):
    """kill -9 of the live process at 20 random moments (during start-up and replay, between
    and inside messages, while the files are written); each time ``--resume`` and the
    simulator starts again from its first message (journaled ids are answered from the
    journal). Every acknowledged input is in the journal once, and the files and the final
    state equal an uninterrupted mission's."""
    sc = _scenario(search={"max_steps": 30}, drone={"count": 2})
    base = ["--method", "bayes-mid", "--seed", "3", "--no-figures", "--quiet"]
    clean = tmp_path / "clean"
    with spawn(sc, [*base, "--out", str(clean)]) as link:
        want = simulate(sc, "bayes-mid", 3, link)["state"]
    out = tmp_path / "killed"
    rng = random.Random(20261217)
    acked: set[int] = set()
    kills, starts = 0, 0
    while True:
        link = spawn(sc, [*base, "--out", str(out)] + (["--resume"] if starts else []))
        starts += 1
        proc = link.process
        assert proc is not None
        timers: list[threading.Timer] = []
        after = rng.randrange(0, 60) if kills < 20 else -1
        delay = rng.uniform(0.0, 0.02) if rng.random() < 0.7 else rng.uniform(0.0, 2.0)
        replies = [0]

        def on_reply(
            msg, reply, after=after, delay=delay, proc=proc, timers=timers, replies=replies
        ):
            if reply.get("type") != "error" and msg["type"] in ("truth", "pose", "scan", "plan"):
                acked.add(msg["id"])
            replies[0] += 1
            if replies[0] == after and not timers:
                timers.append(_kill_at(proc, delay))

        if after == 0:  # during start-up or the replay
            timers.append(_kill_at(proc, delay))
        try:
            got = simulate(sc, "bayes-mid", 3, link, on_reply=on_reply)["state"]
            link.close()
            finished = True
        except LinkError:
            finished = False
            _close_quietly(link)
        for t in timers:
            t.cancel()
            t.join()
        proc.wait()
        if proc.returncode == -signal.SIGKILL:
            kills += 1
            continue
        assert finished and proc.returncode == 0
        if kills >= 20:
            break
    assert kills == 20
    assert got == want
    for f in ("steps.csv", "estimates.csv", "targets.csv", "history.npz"):
        assert (out / f).read_bytes() == (clean / f).read_bytes(), f
    j = Journal.open(out)
    journaled = [json.loads(line)["id"] for _, _, line, _ in j.inputs()]
    j.close()
    assert acked <= set(journaled)  # every acknowledged input survived
    assert len(journaled) == len(set(journaled)) == len(acked)  # ... each once


def _close_quietly(link: Link) -> None:
    try:
        link.close()
    except LinkError:
        pass


# -- bad input ----------------------------------------------------------------------------------
POSE = b'"x_m": 1000, "y_m": 1000, "heading_deg": 0'
BAD = {
    "over the size limit": b'{"type": "state", "pad": "' + b"x" * 5000 + b'"}\n',
    "not JSON": b'{"type": "pose", "t": \n',
    "not an object": b"[1, 2, 3]\n",
    "unknown type": b'{"type": "teleport"}\n',
    "unknown field": b'{"type": "plan", "drone": 0, "urgent": true}\n',
    "non-finite number": b'{"type": "pose", "t": NaN, "x_m": 1, "y_m": 1, "heading_deg": 0}\n',
    "overflowing number": b'{"type": "pose", "t": 1e999, "x_m": 1, "y_m": 1, "heading_deg": 0}\n',
    "time going backwards": b'{"type": "pose", "t": 5, ' + POSE + b"}\n",
    "pose outside the area": b'{"type": "pose", "t": 200, "x_m": -5, "y_m": 1, "heading_deg": 0}\n',
    "report beyond the sensor": (
        b'{"type": "scan", "t": 200, "x_m": 1000, "y_m": 1000, "heading_deg": 0, '
        b'"reports": [[19000, 17000]]}\n'
    ),
    "missing field": b'{"type": "scan", "t": 200, ' + POSE + b"}\n",
    "bad drone": b'{"type": "plan", "drone": 7}\n',
    "two frames": b'{"type": "pose", "t": 200, "lon": 3, "lat": 4, ' + POSE + b"}\n",
    "bool as number": b'{"type": "pose", "t": true, "x_m": 1, "y_m": 1, "heading_deg": 0}\n',
    "deep nesting": b'{"type": "state", "id": ' + b"[" * 100_000 + b"]" * 100_000 + b"}\n",
    "not UTF-8": b'{"type": "\xff\xfe"}\n',
    "truth after the start": b'{"type": "truth", "targets": []}\n',
    "lon/lat on a rectangle": b'{"type": "pose", "t": 200, "lon": 3, "lat": 4, "heading_deg": 0}\n',
}


@pytest.mark.parametrize("case", sorted(BAD))
def test_bad_input_gets_one_error_and_changes_nothing(tmp_path, case):
    sc = _scenario()
    server = _live(tmp_path, sc, "possibilistic")
    server.max_line_bytes = 4096
    ok = [b'{"type": "plan", "id": "p1"}\n',
          b'{"type": "scan", "id": "s1", "t": 120, "x_m": 10000, "y_m": 2400, '
          b'"heading_deg": 90, "reports": [[10500, 3500]]}\n']  # fmt: skip
    for line in ok:
        assert json.loads(server.handle_line(line))["type"] in ("action", "ok")
    before = server.handle_line(b'{"type": "state"}\n')
    n = server.journal.count()
    line = BAD[case]
    raw = None if len(line) > server.max_line_bytes else line
    reply = json.loads(server.handle_line(raw))
    assert reply["type"] == "error" and reply["message"], reply
    assert "\n" not in reply["message"]
    assert server.handle_line(b'{"type": "state"}\n') == before  # nothing changed
    assert server.journal.count() == n  # nothing journaled
    # and it keeps serving
    assert json.loads(server.handle_line(b'{"type": "plan", "id": "p2"}\n'))["type"] == "action"


def test_after_the_last_step_a_plan_is_done_and_a_scan_refused(tmp_path):
    sc = _scenario(search={"max_steps": 3})
    server = _live(tmp_path, sc, "possibilistic")
    simulate(sc, "possibilistic", 0, ServerLink(server))
    assert server.live.done
    reply = json.loads(server.handle_line(b'{"type": "plan", "id": 9}\n'))
    assert reply["type"] == "done" and reply["id"] == 9
    scan = (b'{"type": "scan", "t": 9999, "x_m": 10000, "y_m": 9000, "heading_deg": 0, '
            b'"reports": []}\n')  # fmt: skip
    reply = json.loads(server.handle_line(scan))
    assert reply["type"] == "error" and "mission is over" in reply["message"]
    assert server.live.mission.result().n_steps == 3


def test_a_resent_id_is_answered_from_the_journal_not_applied_twice(tmp_path):
    sc = _scenario()
    server = _live(tmp_path, sc, "possibilistic")
    server.handle_line(b'{"type": "plan", "id": 1}\n')
    scan = (b'{"type": "scan", "id": 2, "t": 120, "x_m": 10000, "y_m": 2400, '
            b'"heading_deg": 90, "reports": [[10500, 3500]]}\n')  # fmt: skip
    first = server.handle_line(scan)
    state = server.handle_line(b'{"type": "state"}\n')
    assert server.handle_line(scan) == first
    assert server.handle_line(b'{"type": "state"}\n') == state
    assert json.loads(state)["scans"] == 1


def test_reports_outside_the_area_and_the_sensing_area_are_counted(tmp_path):
    """SPEC §2.3: a report outside S is dropped; one in S beyond the sensing area is kept as
    the simulator keeps it (the update ignores it); both are counted in the reply."""
    sc = _scenario()  # max_range 4 km
    server = _live(tmp_path, sc, "possibilistic")
    line = {
        "type": "scan",
        "t": 10.0,
        "x_m": 500.0,
        "y_m": 500.0,
        "heading_deg": 0.0,
        "reports": [[-300.0, 500.0], [5_200.0, 500.0], [600.0, 600.0], [650.0, 650.0]],
    }
    reply = json.loads(server.handle_line((json.dumps(line) + "\n").encode()))
    assert reply["type"] == "ok"
    assert reply["dropped"] == 1  # (-300, 500): outside S
    assert reply["report_cells"] == 2  # the two near ones share cell 0
    assert reply["outside_sensing_area"] == 1  # cell centre 5 km away > 4 km


def test_the_journal_replays_to_the_same_state_and_refuses_another_scenario(tmp_path):
    sc = _scenario()
    server = _live(tmp_path, sc, "bayes-mid", seed=2)
    simulate(sc, "bayes-mid", 2, ServerLink(server), steps=10)
    state = server.handle_line(b'{"type": "state"}\n')
    server.finish()
    again = LiveServer(sc, "bayes-mid", tmp_path / "live", 2, resume=True, figures=False,
                       log=lambda _: None)  # fmt: skip
    assert again.replayed == 22  # the truth, the start, 10 plans and 10 scans
    assert again.handle_line(b'{"type": "state"}\n') == state
    again.finish()
    other = _scenario(sensor={"false_alarm": 0.002})
    with pytest.raises(Exception, match="another scenario"):
        LiveServer(other, "bayes-mid", tmp_path / "live", 2, resume=True, log=lambda _: None)
    with pytest.raises(Exception, match="another seed"):
        LiveServer(sc, "bayes-mid", tmp_path / "live", 9, resume=True, log=lambda _: None)


def test_parse_names_the_field():
    with pytest.raises(ProtocolError, match="heading_deg"):
        parse(b'{"type": "pose", "t": 1, "x_m": 1, "y_m": 1, "heading_deg": "north"}')
    with pytest.raises(ProtocolError, match="given twice"):
        parse(b'{"type": "state", "type": "state"}')
    m = parse(b'{"type": "pose", "t": 1, "x_m": 1, "y_m": 2, "heading_deg": 90, "id": "a"}')
    assert (m.x, m.y, m.heading, m.id) == (1.0, 2.0, np.pi / 2, "a")


# -- the command line and TCP -------------------------------------------------------------------
def test_live_over_stdin_answers_three_lines_and_view_works_while_live(tmp_path):
    cfg = _config(tmp_path)
    out = tmp_path / "m"
    p = _start_live(cfg, out, "--quiet", stdin=subprocess.PIPE, stdout=subprocess.PIPE)
    assert p.stdin and p.stdout

    def ask(line: str) -> dict:
        p.stdin.write(line + "\n")  # type: ignore[union-attr]
        p.stdin.flush()  # type: ignore[union-attr]
        return json.loads(p.stdout.readline())  # type: ignore[union-attr]

    a = ask('{"type": "plan", "id": 1}')
    assert a["type"] == "action" and a["id"] == 1 and a["waypoints"]
    end = a["end"]
    ok = ask(json.dumps({"type": "scan", "id": 2, "t": end["t"], "x_m": end["x_m"],
                         "y_m": end["y_m"], "heading_deg": end["heading_deg"],
                         "reports": [[end["x_m"], end["y_m"] + 900.0]]}))  # fmt: skip
    assert ok["type"] == "ok" and ok["report_cells"] == 1
    st = ask('{"type": "state", "id": 3}')
    assert st["steps_done"] == 1 and st["scans"] == 1
    r = cli("view", str(out))  # while the mission is live
    assert r.returncode == 0, r.stderr
    r = cli("live", "--config", str(cfg), "--out", str(out), "--resume")  # one owner
    assert r.returncode == 2 and "in use" in r.stderr
    p.stdin.close()
    assert p.wait(timeout=60) == 0
    p.stdout.close()
    rows = (out / "steps.csv").read_text().splitlines()
    assert len(rows) == 2 and rows[1].startswith("1,0,")


def test_listen_beyond_loopback_needs_the_flag_and_a_token(tmp_path):
    cfg = _config(tmp_path)
    r = cli("live", "--config", str(cfg), "--out", str(tmp_path / "a"), "--listen", "0.0.0.0:0")
    assert r.returncode == 2 and "--allow-remote" in r.stderr
    r = cli("live", "--config", str(cfg), "--out", str(tmp_path / "b"), "--listen", "0.0.0.0:0",
            "--allow-remote")  # fmt: skip
    assert r.returncode == 2 and "--token-file" in r.stderr
    short = tmp_path / "short"
    short.write_text("abc")
    r = cli("live", "--config", str(cfg), "--out", str(tmp_path / "c"), "--listen",
            "127.0.0.1:0", "--token-file", str(short))  # fmt: skip
    assert r.returncode == 2 and "at least 16" in r.stderr


@pytest.mark.slow
def test_tcp_token_and_a_client_that_disconnects_mid_line(tmp_path):
    cfg = _config(tmp_path)
    token = tmp_path / "token"
    token.write_text("s3cret-s3cret-s3cret\n")
    p = _start_live(cfg, tmp_path / "t", "--listen", "127.0.0.1:0", "--token-file", str(token),
                    stderr=subprocess.PIPE)  # fmt: skip
    port = _port_of(p)
    log: list[str] = []
    reader = threading.Thread(target=lambda: log.extend(p.stderr), daemon=True)  # type: ignore[arg-type]
    reader.start()

    def session(first: bytes, lines: list[bytes], partial: bytes = b"") -> list[dict]:
        with socket.create_connection(("127.0.0.1", port), timeout=30) as s:
            f = s.makefile("rb")
            s.sendall(first + b"\n")
            out = [json.loads(f.readline())]
            for line in lines:
                s.sendall(line)
                out.append(json.loads(f.readline()))
            if partial:
                s.sendall(partial)  # and go away mid-line
            return out

    wrong = session(b"not-the-token-at-all", [])
    assert wrong[0]["type"] == "error"
    good = session(b"s3cret-s3cret-s3cret", [b'{"type": "plan", "id": 1}\n'],
                   partial=b'{"type": "scan", "t": 9')  # fmt: skip
    assert good[0] == {"type": "ok", "auth": True} and good[1]["type"] == "action"
    again = session(b"s3cret-s3cret-s3cret", [b'{"type": "state", "id": 2}\n',
                                             b'{"type": "end"}\n'])  # fmt: skip
    assert again[1]["scans"] == 0 and again[1]["step"] == 1  # the partial scan was lost alone
    assert p.wait(timeout=60) == 0
    reader.join(timeout=10)
    p.stderr.close()  # type: ignore[union-attr]
    assert any("wrong token" in line for line in log)


# -- fuzz ---------------------------------------------------------------------------------------
def _mutations(rng: random.Random, valid: list[bytes], n: int):
    """Random and mutated lines: byte flips, cuts, splices, dropped and replaced fields,
    odd values (huge, negative, NaN-like, nested, wrong types), random bytes."""
    odd = [None, True, -1, 0, 1e308, -1e308, 2**70, "", "x" * 300, [], {}, [[1, 2]] * 3,
           [[1e9, 1e9]], [[None, 1]], {"a": [1]}, -0.0, 1e-320, "NaN", 3.5]  # fmt: skip
    keys = ["type", "t", "drone", "x_m", "y_m", "lon", "lat", "heading_deg", "heading_rad",
            "reports", "detected", "targets", "id", "extra"]  # fmt: skip
    for _ in range(n):
        base = rng.choice(valid)
        r = rng.random()
        if r < 0.25:
            b = bytearray(base)
            for _ in range(rng.randint(1, 4)):
                b[rng.randrange(len(b))] = rng.randrange(256)
            line = bytes(b)
        elif r < 0.35:
            line = base[: rng.randrange(len(base))]
        elif r < 0.45:
            other = rng.choice(valid)
            line = base[: rng.randrange(len(base))] + other[rng.randrange(len(other)) :]
        elif r < 0.85:
            obj = json.loads(base)
            for _ in range(rng.randint(1, 3)):
                k = rng.choice(keys)
                if rng.random() < 0.3 and k in obj:
                    del obj[k]
                else:
                    obj[k] = rng.choice(odd)
            line = json.dumps(obj).encode()
        else:
            line = bytes(rng.randrange(256) for _ in range(rng.randint(0, 80)))
        yield line.replace(b"\n", b" ") + b"\n"


def _valid_lines(sc) -> list[bytes]:
    seen: list[bytes] = []

    class Recorder(Link):
        def __init__(self, inner):
            self.inner, self.sent = inner, 0

        def ask(self, message):
            seen.append((json.dumps(message) + "\n").encode())
            return self.inner.ask(message)

        def close(self):
            pass

    return seen, Recorder


def test_fuzz_the_protocol_1500_lines_no_crash(tmp_path):
    sc = _scenario(search={"max_steps": 6})
    seen, Recorder = _valid_lines(sc)
    simulate(sc, "possibilistic", 1, Recorder(ServerLink(_live(tmp_path, sc, "possibilistic"))))
    valid = [line for line in seen if b'"end"' not in line]
    server = _live(tmp_path, sc, "possibilistic", name="fuzzed")
    server.max_line_bytes = 2000
    rng = random.Random(23)
    kinds: dict[str, int] = {}
    for line in _mutations(rng, valid, 1500):
        raw = None if len(line) > server.max_line_bytes else line
        text = server.handle_line(raw)  # never raises
        assert text.endswith("\n") and text.count("\n") == 1
        reply = json.loads(text)
        kinds[reply["type"]] = kinds.get(reply["type"], 0) + 1
        if reply["type"] == "error":
            assert reply["message"] and reply["message"].isprintable()
            assert "internal error" not in reply["message"], line
    assert kinds["error"] > 1000 and len(kinds) >= 3, kinds  # most refused, some applied
    state = server.handle_line(b'{"type": "state"}\n')
    server.finish()
    again = LiveServer(sc, "possibilistic", tmp_path / "fuzzed", 0, resume=True, figures=False,
                       log=lambda _: None)  # fmt: skip
    assert again.handle_line(b'{"type": "state"}\n') == state  # what it took replays exactly
    again.finish()


@pytest.mark.slow
def test_fuzz_lines_through_the_process_keep_it_serving(tmp_path):
    sc = _scenario(search={"max_steps": 4})
    seen, Recorder = _valid_lines(sc)
    simulate(sc, "possibilistic", 1, Recorder(ServerLink(_live(tmp_path, sc, "possibilistic"))))
    lines = list(_mutations(random.Random(7), [x for x in seen if b'"end"' not in x], 300))
    cfg = _config(tmp_path, search={"max_steps": 4})
    p = subprocess.run(
        [sys.executable, "-m", "possearch", "live", "--config", str(cfg), "--out",
         str(tmp_path / "p"), "--no-figures", "--quiet", "--max-line-bytes", "2000"],
        input=b"".join(lines) + b'{"type": "state", "id": "last"}\n',
        capture_output=True, timeout=300, cwd=ROOT,
    )  # fmt: skip
    assert p.returncode == 0, p.stderr
    replies = [json.loads(x) for x in p.stdout.splitlines()]
    assert len(replies) == len(lines) + 1  # one reply per line, the over-long ones included
    assert replies[-1]["type"] == "state" and replies[-1]["id"] == "last"


# -- frames, zones, the command line's errors ---------------------------------------------------
def test_lon_lat_messages_on_a_placed_area_equal_the_metre_ones(tmp_path):
    d = small_dict()
    d["area"].update(origin_lon=8.5, origin_lat=47.3)
    sc = from_dict(d)
    geo = world(sc).placement
    metres = _live(tmp_path, sc, "bayes-mid", name="m")
    degrees = _live(tmp_path, sc, "bayes-mid", name="d")
    x, y, rx, ry = 6_000.0, 7_000.0, 6_400.0, 8_100.0
    (lon, rlon), (lat, rlat) = geo.to_lonlat([x, rx], [y, ry])
    a = {"type": "scan", "t": 60.0, "x_m": x, "y_m": y, "heading_deg": 30.0, "reports": [[rx, ry]]}
    b = {"type": "scan", "t": 60.0, "lon": float(lon), "lat": float(lat), "heading_deg": 30.0,
         "reports": [[float(rlon), float(rlat)]]}  # fmt: skip
    for server, msg in ((metres, a), (degrees, b)):
        assert json.loads(server.handle_line((json.dumps(msg) + "\n").encode()))["type"] == "ok"
    sa = json.loads(metres.handle_line(b'{"type": "state"}\n'))
    sb = json.loads(degrees.handle_line(b'{"type": "state"}\n'))
    assert sa["estimates"] and [e["cell"] for e in sa["estimates"]] == [
        e["cell"] for e in sb["estimates"]
    ]
    assert sb["drones"][0]["x_m"] == pytest.approx(x, abs=1e-6)
    assert sb["drones"][0]["lon"] == pytest.approx(float(lon), abs=1e-9)
    assert sa["information"] == sb["information"]


def test_a_simulated_mission_with_no_fly_zones_equals_the_batch_run(tmp_path):
    mask = np.zeros((18, 20), dtype=bool)
    mask[6:12, 6:14] = True
    path = tmp_path / "zone.npy"
    np.save(path, mask)
    sc = _scenario(area={"no_fly_file": str(path)}, planner={"admissibility": "reachable"})
    server = _live(tmp_path, sc, "possibilistic", seed=2)
    simulate(sc, "possibilistic", 2, ServerLink(server))
    live, batch = server.live.mission.result(), fly(sc, "possibilistic", 2)
    for c in STEP_COLUMNS:
        np.testing.assert_array_equal(live.columns[c], batch.columns[c], err_msg=c)


def test_live_command_line_errors_are_one_line(tmp_path):
    cfg = _config(tmp_path)
    cases = [
        (["--listen", "localhost"], "--listen: not HOST:PORT"),
        (["--resume"], "no such directory to resume"),
        (["--mavlink", "udpin:127.0.0.1:14999"], "area.origin_lon"),
    ]
    for extra, words in cases:
        r = cli("live", "--config", str(cfg), "--out", str(tmp_path / "x"), *extra)
        assert r.returncode == 2 and words in r.stderr, (extra, r.stderr)
        assert len(r.stderr.strip().splitlines()) == 1, r.stderr
    (tmp_path / "empty").mkdir()
    r = cli("live", "--config", str(cfg), "--out", str(tmp_path / "empty"), "--resume")
    assert r.returncode == 2 and "holds no journal.sqlite" in r.stderr


@pytest.mark.slow
def test_sigterm_ends_a_live_mission_with_its_files_and_journal(tmp_path):
    from tests.helpers import as_foreground

    cfg = _config(tmp_path)
    out = tmp_path / "s"
    p = _start_live(cfg, out, "--quiet", stdin=subprocess.PIPE, stdout=subprocess.PIPE,
                    stderr=subprocess.PIPE, preexec_fn=as_foreground)  # fmt: skip
    p.stdin.write('{"type": "plan", "id": 1}\n')  # type: ignore[union-attr]
    p.stdin.flush()  # type: ignore[union-attr]
    assert json.loads(p.stdout.readline())["type"] == "action"  # type: ignore[union-attr]
    p.send_signal(signal.SIGTERM)
    _, err = p.communicate(timeout=60)
    assert p.returncode == 143 and "stopped by SIGTERM" in err
    assert (out / "steps.csv").is_file()
    j = Journal.open(out)
    assert j.count() == 1
    j.close()
