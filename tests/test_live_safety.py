"""A live server nobody can jam (issue 34.3): no socket event of another client reaches the
rightful one; a client has AUTH_TIMEOUT_S to send its token; the token is compared exactly
(a token file's final newline aside); several clients at once, one too many refused."""

from __future__ import annotations

import json
import socket
import struct
import subprocess
import sys
import threading
import time

import pytest

from possearch.live.server import MAX_CLIENTS, TOO_LONG, first_line
from tests.conftest import small_dict
from tests.helpers import ROOT

TOKEN = b"s3cret-s3cret-s3cret"


def start(tmp_path, token_text: str):
    import tomli_w

    cfg = tmp_path / "c.toml"
    cfg.write_text(tomli_w.dumps(small_dict()))
    tok = tmp_path / "token"
    tok.write_text(token_text)
    cmd = [sys.executable, "-m", "possearch", "live", "--config", str(cfg), "--out",
           str(tmp_path / "out"), "--no-figures", "--listen", "127.0.0.1:0", "--token-file",
           str(tok)]  # fmt: skip
    p = subprocess.Popen(cmd, text=True, cwd=ROOT, stderr=subprocess.PIPE)
    for line in p.stderr:  # type: ignore[union-attr]
        if "listening on" in line:
            port = int(line.rsplit(":", 1)[1])
            break
    else:
        raise AssertionError("possearch live did not listen")
    log: list[str] = []
    reader = threading.Thread(target=lambda: log.extend(p.stderr), daemon=True)  # type: ignore[arg-type]
    reader.start()
    p.reader = reader  # type: ignore[attr-defined]
    return p, port, log


def stop_server(p) -> None:
    """Kill a server still running, and close its pipe once its log is read."""
    if p.poll() is None:
        p.kill()
        p.wait(timeout=30)
    p.reader.join(timeout=10)
    p.stderr.close()


def session(port: int, first: bytes, lines: list[bytes]) -> list[dict]:
    with socket.create_connection(("127.0.0.1", port), timeout=30) as s, s.makefile("rb") as f:
        s.sendall(first + b"\n")
        out = [json.loads(f.readline())]
        for line in lines:
            s.sendall(line)
            out.append(json.loads(f.readline()))
        return out


def reset(s: socket.socket) -> None:
    """Close with a TCP reset (SO_LINGER 0)."""
    s.setsockopt(socket.SOL_SOCKET, socket.SO_LINGER, struct.pack("ii", 1, 0))
    s.close()


def end(p, port) -> None:
    assert session(port, TOKEN, [b'{"type": "end"}\n'])[1]["type"] == "bye"
    assert p.wait(timeout=60) == 0


def test_resets_silence_and_drips_do_not_keep_the_rightful_client_out(tmp_path):
    p, port, log = start(tmp_path, TOKEN.decode() + "\n")
    try:
        # 0.3: `abc` then a reset killed the accepting thread: every later client refused
        for junk in (b"abc", b"", b"abc\n", TOKEN):
            s = socket.create_connection(("127.0.0.1", port))
            s.sendall(junk)
            reset(s)
        silent = socket.create_connection(("127.0.0.1", port))  # sends nothing
        drip = socket.create_connection(("127.0.0.1", port))
        stop = threading.Event()

        def dribble():  # one byte every 0.3 s, never a newline
            while not stop.is_set():
                try:
                    drip.sendall(b"x")
                except OSError:
                    return
                time.sleep(0.3)

        threading.Thread(target=dribble, daemon=True).start()
        t0 = time.monotonic()
        got = session(port, TOKEN, [b'{"type": "plan", "id": 1}\n'])
        waited = time.monotonic() - t0
        assert got[0] == {"type": "ok", "auth": True} and got[1]["type"] == "action"
        assert waited < 5.0  # served beside the others, not after their timeouts (10 s)
        # the drip and the silence are refused once their 10 s are up, whatever they send
        # the drip is over the token's length after 22 bytes: refused as a wrong token
        for s, why in ((silent, "no token in time"), (drip, "wrong token")):
            s.settimeout(20)
            with s.makefile("rb") as f:
                assert json.loads(f.readline())["message"] == why
        stop.set()
        silent.close()
        drip.close()
        end(p, port)
    finally:
        stop_server(p)
    text = "".join(log)
    assert "Traceback" not in text
    assert text.count("no token in time") >= 1 and "wrong token" in text


def test_the_token_is_compared_exactly(tmp_path):
    """0.3 stripped white space on both sides; only the file's final newline goes now."""
    p, port, log = start(tmp_path, " " + TOKEN.decode() + "\n")
    try:
        for wrong in (TOKEN, TOKEN + b" ", b" " + TOKEN + b" ", b" " + TOKEN + b"\r"):
            assert session(port, wrong, [])[0]["type"] == "error", wrong
        assert session(port, b" " + TOKEN, [])[0] == {"type": "ok", "auth": True}
        assert session(port, b" " + TOKEN, [b'{"type": "end"}\n'])[1]["type"] == "bye"
        assert p.wait(timeout=60) == 0
    finally:
        stop_server(p)


def test_several_clients_at_once_and_one_too_many_refused(tmp_path):
    p, port, _ = start(tmp_path, TOKEN.decode())
    socks = []
    try:
        for _ in range(MAX_CLIENTS):
            s = socket.create_connection(("127.0.0.1", port), timeout=30)
            s.sendall(TOKEN + b"\n")
            f = s.makefile("rb")
            assert json.loads(f.readline())["type"] == "ok"
            socks.append((s, f))
        for i, (s, f) in enumerate(socks):  # each is served while all are connected
            s.sendall(json.dumps({"type": "state", "id": i}).encode() + b"\n")
            assert json.loads(f.readline())["id"] == i
        extra = session(port, TOKEN, [])
        assert extra[-1]["type"] == "error" and "busy" in extra[-1]["message"]
        s, f = socks.pop()
        f.close()
        s.close()
        time.sleep(0.5)
        end(p, port)
    finally:
        for s, f in socks:
            f.close()
            s.close()
        stop_server(p)


def test_first_line_has_one_deadline_in_all():
    a, b = socket.socketpair()
    with a, b:
        stop = threading.Event()

        def dribble():
            while not stop.is_set():
                b.sendall(b"y")
                time.sleep(0.1)

        threading.Thread(target=dribble, daemon=True).start()
        t0 = time.monotonic()
        assert first_line(a, 1000, 1.0) is None
        assert time.monotonic() - t0 < 2.0  # the bytes did not extend it
        stop.set()
    a, b = socket.socketpair()
    with a, b:
        b.sendall(TOKEN + b"\nrest")
        assert first_line(a, len(TOKEN) + 2, 1.0) == TOKEN
        assert a.recv(4) == b"rest"  # nothing after the line is consumed
        b.sendall(b"z" * 100 + b"\n")
        assert first_line(a, 10, 1.0) == TOO_LONG  # too long: never a token


@pytest.mark.parametrize("text", ["short\n", TOKEN.decode() + "\nsecond line\n"])
def test_a_bad_token_file_is_one_line(tmp_path, text):
    from tests.helpers import cli

    tok = tmp_path / "token"
    tok.write_text(text)
    r = cli("live", "--listen", "127.0.0.1:0", "--token-file", str(tok), "--out",
            str(tmp_path / "o"))  # fmt: skip
    assert r.returncode == 2 and r.stderr.count("\n") == 1 and "--token-file" in r.stderr


# -- the journal (issue 34.5) -------------------------------------------------------------------
def live_stdin(tmp_path, *args, out="j"):
    import tomli_w

    cfg = tmp_path / "c.toml"
    d = small_dict()
    d["search"]["max_steps"] = 6
    cfg.write_text(tomli_w.dumps(d))
    cmd = [sys.executable, "-m", "possearch", "live", "--config", str(cfg), "--out",
           str(tmp_path / out), "--no-figures", "--quiet", *args]  # fmt: skip
    return subprocess.Popen(cmd, text=True, cwd=ROOT, stdin=subprocess.PIPE,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE)  # fmt: skip


def close(p) -> None:
    if p.poll() is None:
        p.kill()
        p.wait(timeout=30)
    for f in (p.stdin, p.stdout, p.stderr):
        if f is not None and not f.closed:
            try:
                f.close()
            except BrokenPipeError:
                pass


def ask(p, message: dict) -> dict:
    p.stdin.write(json.dumps(message) + "\n")
    p.stdin.flush()
    return json.loads(p.stdout.readline())


def hold_lock(db_path, seconds: float) -> threading.Thread:
    """Another writer: BEGIN IMMEDIATE on the journal for ``seconds``."""
    import sqlite3

    ready = threading.Event()

    def hold():
        con = sqlite3.connect(db_path, isolation_level=None)
        con.execute("BEGIN IMMEDIATE")
        ready.set()
        time.sleep(seconds)
        con.execute("COMMIT")
        con.close()

    t = threading.Thread(target=hold)
    t.start()
    ready.wait()
    return t


def fly_two(p) -> None:
    for i in range(2):
        act = ask(p, {"type": "plan", "id": f"p{i}"})
        assert act["type"] == "action", act
        end = act["end"]
        got = ask(
            p,
            {
                "type": "scan",
                "id": f"s{i}",
                "t": end["t"],
                "x_m": end["x_m"],
                "y_m": end["y_m"],
                "heading_deg": end["heading_deg"],
                "reports": [],
            },
        )
        assert got["type"] == "ok", got


def test_a_journal_locked_a_while_makes_a_write_wait_not_abort(tmp_path):
    p = live_stdin(tmp_path)
    try:
        fly_two(p)
        holder = hold_lock(tmp_path / "j" / "journal.sqlite", 2.0)
        t0 = time.monotonic()
        act = ask(p, {"type": "plan", "id": "late"})  # its commit waits for the lock
        assert act["type"] == "action" and time.monotonic() - t0 >= 1.5
        holder.join()
        assert ask(p, {"type": "end"})["type"] == "bye"
        p.stdin.close()
        assert p.wait(timeout=60) == 0
        assert "Fatal" not in p.stderr.read()
    finally:
        close(p)


def test_a_journal_locked_too_long_stops_the_mission_in_one_line(tmp_path):
    """0.3: one error line, then 'Fatal Python error: _enter_buffered_busy', exit -6."""
    p = live_stdin(tmp_path, "--journal-wait", "1")
    try:
        fly_two(p)
        holder = hold_lock(tmp_path / "j" / "journal.sqlite", 4.0)
        p.stdin.write(json.dumps({"type": "plan", "id": "late"}) + "\n")
        p.stdin.flush()
        code = p.wait(timeout=60)
        err = p.stderr.read()
        holder.join()
    finally:
        close(p)
    assert code == 2, err
    assert err.count("\n") == 1 and "locked by another process for 1 s" in err, err
    # the unanswered input was not journaled: --resume replays the rest, and it can be sent
    p = live_stdin(tmp_path, "--resume")
    try:
        assert ask(p, {"type": "state"})["steps_done"] == 2
        assert ask(p, {"type": "plan", "id": "late"})["type"] == "action"
        ask(p, {"type": "end"})
        p.stdin.close()
        assert p.wait(timeout=60) == 0
    finally:
        close(p)


def journal_of_two(tmp_path, name):
    p = live_stdin(tmp_path, out=name)
    try:
        fly_two(p)
        ask(p, {"type": "end"})
        p.stdin.close()
        assert p.wait(timeout=60) == 0
    finally:
        close(p)
    return tmp_path / name / "journal.sqlite"


DAMAGE = {
    "a NULL line": ("ALTER TABLE inputs RENAME TO old; CREATE TABLE inputs (seq INTEGER "
                    "PRIMARY KEY, source TEXT, id TEXT, line TEXT, reply TEXT); INSERT INTO "
                    "inputs SELECT * FROM old; DROP TABLE old; UPDATE inputs SET line = NULL "
                    "WHERE seq = 2", "not text"),
    "a blob line": ("UPDATE inputs SET line = CAST(line AS BLOB) WHERE seq = 2", "not text"),
    "ids shifted by one": ("UPDATE inputs SET id = (SELECT i.id FROM inputs i WHERE i.seq = "
                           "inputs.seq + 1) WHERE seq < 4", "id does not match"),
    "a deleted inputs table": ("DROP TABLE inputs", "table 'inputs' has columns none"),
    "a gap": ("DELETE FROM inputs WHERE seq = 2", "input 2 is missing"),
    "not JSON": ("UPDATE inputs SET reply = 'oops' WHERE seq = 3", "not JSON"),
    "a reply of another id": ("UPDATE inputs SET reply = REPLACE(reply, '\"p1\"', '\"p9\"') "
                              "WHERE seq = 3", "id does not match"),
}  # fmt: skip


def test_an_edited_or_damaged_journal_is_refused_in_one_line(tmp_path):
    import shutil
    import sqlite3

    base = journal_of_two(tmp_path, "base")
    for i, (case, (sql, want)) in enumerate(DAMAGE.items()):
        d = tmp_path / f"d{i}"
        d.mkdir()
        shutil.copy(base, d / "journal.sqlite")
        con = sqlite3.connect(d / "journal.sqlite")
        con.executescript(sql)
        con.commit()
        con.close()
        before = (d / "journal.sqlite").read_bytes()
        p = live_stdin(tmp_path, "--resume", out=f"d{i}")
        out, err = p.communicate("", timeout=60)
        assert p.returncode == 2, (case, err)
        assert err.count("\n") == 1 and want in err and "refused" in err, (case, err)
        assert (d / "journal.sqlite").read_bytes() == before, case  # not repaired silently
