"""``possearch live``: one mission in real time over JSON lines, journaled (and MAVLink)."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Any, BinaryIO

from possearch.cli._common import _check_out, load_scenario
from possearch.cli._options import _add_scenario, _positive_int, _seconds, _seed
from possearch.cli._signals import raise_pending
from possearch.errors import ExperimentError


def add_parser_live(sub: Any) -> None:
    """The arguments of ``possearch live``."""
    lv = sub.add_parser(
        "live",
        help="fly one mission in real time: poses, scans and plan requests as JSON lines",
        description="Run one mission whose poses and scans come from outside (SPEC §11.4): "
        "JSON lines on standard input (or one TCP client at a time with --listen), one "
        "reply line each. Every accepted input is committed to DIR/journal.sqlite before "
        "its reply; --resume replays it after a crash. The files of 'possearch run' are "
        "kept up to date in DIR ('possearch view DIR' works at any time).",
    )
    _add_scenario(lv)
    lv.add_argument(
        "--method",
        default="possibilistic",
        help="search method BELIEF[:PLANNER] (default: %(default)s)",
    )
    lv.add_argument(
        "--seed",
        type=_seed,
        default=0,
        help="the planner's stream (run 0 of this seed; mcts); default %(default)s",
    )
    lv.add_argument("--out", type=Path, required=True, help="the mission's directory")
    lv.add_argument("--resume", action="store_true", help="continue the mission journaled in --out")
    lv.add_argument(
        "--listen",
        default=None,
        metavar="HOST:PORT",
        help="serve TCP clients (up to 8 at once) instead of standard input; "
        "HOST must be loopback unless --allow-remote (PORT 0: any free port)",
    )
    lv.add_argument(
        "--allow-remote",
        action="store_true",
        help="let --listen bind beyond loopback (needs --token-file) and --mavlink link "
        "a vehicle beyond loopback",
    )
    lv.add_argument(
        "--token-file",
        type=Path,
        default=None,
        metavar="FILE",
        help="a shared secret: a TCP client's first line must be its text",
    )
    lv.add_argument(
        "--mavlink",
        default=None,
        metavar="URL",
        help="a MAVLink vehicle (pymavlink URL, e.g. udpin:127.0.0.1:14550): "
        "poses from GLOBAL_POSITION_INT, planned waypoints as guided targets, "
        "'upload' sends the plan, fence and rally points (needs possearch[mavlink])",
    )
    lv.add_argument(
        "--max-line-bytes",
        type=_positive_int("--max-line-bytes"),
        default=1 << 20,
        help="the longest line accepted (default %(default)s)",
    )
    lv.add_argument(
        "--journal-wait",
        type=_seconds("--journal-wait", 0.0, 3600.0),
        default=30.0,
        metavar="S",
        help="how long a write waits for a journal another process holds locked before the "
        "mission stops in one line (default %(default)s s)",
    )
    lv.add_argument("--no-figures", action="store_true", help="skip the PNG figures at the end")
    lv.add_argument("--quiet", action="store_true", help="no log lines on standard error")


def _token(path: Path | None) -> bytes | None:
    if path is None:
        return None
    from possearch.files import InputFileError, read_input

    try:
        token = read_input(path, 4096)
    except InputFileError as exc:
        raise ExperimentError(f"--token-file: {path}: {exc.problem}") from None
    # the token is the file's bytes exactly, but for its final newline
    token = token.removesuffix(b"\n").removesuffix(b"\r")
    if b"\n" in token or b"\r" in token:
        raise ExperimentError(f"--token-file: {path}: a token of more than one line")
    if len(token) < 16:
        raise ExperimentError(
            f"--token-file: {path}: a token of {len(token)} bytes (expected at least 16)"
        )
    return token


def _host_port(option: str, text: str) -> tuple[str, int]:
    host, sep, port = text.rpartition(":")
    host = host.strip("[]")
    if not sep or not host or not port.isdigit() or not 0 <= int(port) <= 65535:
        raise ExperimentError(f"{option}: not HOST:PORT (got {text!r}; e.g. 127.0.0.1:5760)")
    return host, int(port)


def cmd_live(a: argparse.Namespace) -> int:
    from possearch.files import own_directory
    from possearch.live.server import is_loopback
    from possearch.methods import check_fits, parse_method

    sc = load_scenario(a.preset, a.config, a.sets)
    method = parse_method(a.method).name
    check_fits(sc, method)
    listen = _host_port("--listen", a.listen) if a.listen else None
    token = _token(a.token_file)
    if listen is not None and not is_loopback(listen[0]):
        if not a.allow_remote:
            raise ExperimentError(
                f"--listen: {listen[0]} is not loopback (pass --allow-remote and --token-file "
                "to serve other machines)"
            )
        if token is None:
            raise ExperimentError("--allow-remote: needs --token-file (a shared secret)")
    link = None
    if a.mavlink is not None:  # checked and opened before anything is written
        from possearch.live.mavlink import Bridge

        link = Bridge.open_link(a.mavlink, sc, a.allow_remote)
    a.mavlink_link = link
    if a.resume:
        if not a.out.is_dir():
            raise ExperimentError(f"{a.out}: no such directory to resume")
    else:
        _check_out(a.out, False)
        a.out.mkdir(parents=True, exist_ok=True)
    with own_directory(a.out):
        return _live_into(a, sc, method, listen, token)


def _live_into(a: argparse.Namespace, sc, method: str, listen, token) -> int:
    import threading

    from possearch.live.server import LiveServer

    def log(text: str) -> None:
        if not a.quiet:
            print(f"possearch live: {text}", file=sys.stderr, flush=True)

    server = LiveServer(sc, method, a.out, a.seed, a.resume, not a.no_figures,
                        a.max_line_bytes, log, a.journal_wait)  # fmt: skip
    if a.resume:
        log(f"resumed {a.out}: {server.replayed} journaled inputs replayed, "
            f"step {server.live.mission.k}")  # fmt: skip
    try:
        if a.mavlink is not None:
            from possearch.live.mavlink import Bridge

            server.bridge = Bridge.connect(a.mavlink, server, log, a.allow_remote,
                                           getattr(a, "mavlink_link", None))  # fmt: skip
        if listen is not None:
            server.listen(
                listen[0], listen[1], token, ready=lambda p: log(f"listening on {listen[0]}:{p}")
            )
        else:
            out = sys.stdout.buffer

            def reply(text: str) -> None:
                out.write(text.encode("utf-8"))
                out.flush()

            threading.Thread(target=server.read_stream, args=(_own_stdin(), "stdin", reply,
                             True), daemon=True).start()  # fmt: skip
        server.serve(idle=raise_pending)
    finally:
        written = server.finish()
    log(f"{method}: {server.live.mission.k} steps; wrote {', '.join(written)} to {a.out}")
    return 0


def _own_stdin() -> BinaryIO:
    """A reader of standard input of its own for the reading thread: the interpreter's
    ``sys.stdin.buffer``, held by a thread blocked in a read, aborts the process when it is
    flushed at exit ("Fatal Python error: _enter_buffered_busy")."""
    import io

    try:
        return io.BufferedReader(io.FileIO(sys.stdin.fileno(), "rb", closefd=False))
    except (OSError, ValueError, AttributeError):  # no file descriptor (an embedding host)
        return sys.stdin.buffer
