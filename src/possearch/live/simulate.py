"""``possearch simulate``: the simulator plays the truth against a live mission over the
protocol (SPEC §11.4), as a separate process.

It places the targets (or draws the drifting objects, sensed where they are at each scan's
time and not told to the live mission) and starts of run 0 of the seed and draws every scan
from the sensing
streams of §7.1, exactly as :func:`possearch.mission.batch.fly` does, but everything the
mission learns goes through JSON lines: the truth (for scoring only), each drone's start,
each ``plan`` and the scans of the action it answers (positions in metres, headings in
radians, report positions at the centres of their cells). The live mission's decisions and
``steps.csv`` then equal ``possearch run``'s with the same seed.

Every message carries an ``id`` (its order); :func:`simulate` can start again from the
beginning against a resumed mission: the journaled ones are answered from the journal and
the rest applied, so a crash of the live process between any two bytes loses nothing.
"""

from __future__ import annotations

import json
import os
import socket
import subprocess
import sys
import tempfile
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from possearch.config.schema import Scenario
from possearch.errors import ExperimentError
from possearch.methods import parse_method
from possearch.mission.batch import draw_truth, start_poses
from possearch.seeding import drone_sensing, streams
from possearch.world.build import world
from possearch.world.drift import Ensemble
from possearch.world.sensor import Simulator


class LinkError(ExperimentError):
    """The live mission went away or answered what the protocol does not allow."""


class Link:
    """A line-at-a-time conversation with a live mission: :meth:`ask` sends one message
    and returns its reply."""

    def __init__(self, rfile, wfile, closer: Callable[[], None]) -> None:
        self.rfile, self.wfile, self._closer = rfile, wfile, closer
        self.sent = 0
        self.process: subprocess.Popen | None = None  # the child, when spawned

    def ask(self, message: dict[str, Any]) -> dict[str, Any]:
        try:
            self.wfile.write((json.dumps(message, separators=(",", ":")) + "\n").encode())
            self.wfile.flush()
            line = self.rfile.readline()
        except (BrokenPipeError, ConnectionError, OSError) as exc:
            raise LinkError(f"the live mission went away ({exc})") from None
        if not line.endswith(b"\n"):
            raise LinkError("the live mission went away (no reply)")
        self.sent += 1
        return json.loads(line)

    def close(self) -> None:
        self._closer()

    def __enter__(self) -> Link:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def spawn(scenario: Scenario, args: Sequence[str], env: dict[str, str] | None = None) -> Link:
    """Start ``possearch live`` with this scenario as a child process over pipes."""
    fd, name = tempfile.mkstemp(prefix="possearch-live-", suffix=".toml")
    with os.fdopen(fd, "w", encoding="utf-8") as fh:
        fh.write(scenario.to_toml())
    proc = subprocess.Popen(
        [sys.executable, "-m", "possearch", "live", "--config", name, *args],
        stdin=subprocess.PIPE,
        stdout=subprocess.PIPE,
        env=env,
    )

    def close() -> None:
        try:
            if proc.stdin is not None:
                proc.stdin.close()  # the end of input ends the mission: the files are written
        except OSError:
            pass
        code = proc.wait()
        if proc.stdout is not None:
            proc.stdout.close()
        Path(name).unlink(missing_ok=True)
        if code != 0:
            raise LinkError(f"possearch live exited with code {code}")

    link = Link(proc.stdout, proc.stdin, close)
    link.process = proc
    return link


def connect(host: str, port: int, token: bytes | None = None, timeout: float = 30.0) -> Link:
    """A link to ``possearch live --listen HOST:PORT``."""
    try:
        sock = socket.create_connection((host, port), timeout=timeout)
    except OSError as exc:
        raise LinkError(f"--connect {host}:{port}: {exc.strerror or exc}") from None
    sock.settimeout(None)
    rfile, wfile = sock.makefile("rb"), sock.makefile("wb")
    if token is not None:
        wfile.write(token + b"\n")
        wfile.flush()
        answer = json.loads(rfile.readline() or b"{}")
        if answer.get("type") != "ok":
            raise LinkError(f"--connect {host}:{port}: the token was refused")

    def close() -> None:
        rfile.close()
        wfile.close()
        sock.close()

    return Link(rfile, wfile, close)


def simulate(
    scenario: Scenario,
    method: str,
    seed: int,
    link: Link,
    steps: int | None = None,
    check: Callable[[], None] | None = None,
    on_reply: Callable[[dict[str, Any], dict[str, Any]], None] | None = None,
    end: bool = False,
) -> dict[str, Any]:
    """Drive the live mission behind ``link`` with run 0 of ``seed``; the final state
    (``messages``: how many were sent, ``steps``, ``ospa_m``). ``on_reply(message, reply)``
    sees every exchange (tests); ``end``: send ``end`` last (the live mission writes its
    files and exits)."""
    name = parse_method(method).name
    s = streams(seed, 0, name)
    truth, _ = draw_truth(s.targets, scenario, steps)
    # a drifting object (SPEC §12.2) is sensed where it is at each scan's time; the live
    # mission is not told it (the protocol's truth is of targets that stand still)
    moving = isinstance(truth, Ensemble)
    targets = np.zeros((0, 2)) if moving else np.asarray(truth)
    starts = start_poses(scenario, s.jitter)
    n = starts.shape[0]
    sensing = [s.sensing] + [drone_sensing(seed, 0, name, d) for d in range(1, n)]
    w = world(scenario)
    simulator = Simulator(w.grid, w.truth)
    centres = w.grid.centres
    counter = iter(range(1, 1 << 62))

    def ask(message: dict[str, Any]) -> dict[str, Any]:
        message = {"id": next(counter)} | message
        reply = link.ask(message)
        if on_reply is not None:
            on_reply(message, reply)
        if reply.get("type") == "error":
            raise LinkError(f"the live mission refused message {message['id']}: {reply['message']}")
        if check is not None:
            check()
        return reply

    if not moving:
        ask({"type": "truth", "targets": targets.tolist()})
    for d, (x, y, th) in enumerate(starts.tolist()):
        ask({"type": "pose", "t": 0.0, "drone": d, "x_m": x, "y_m": y, "heading_rad": th})
    most = steps if steps is not None else scenario.search.max_steps
    k = 0
    over = False
    while k < most and not over:
        for d in range(n):
            r = ask({"type": "plan", "drone": d})
            if r["type"] == "done":
                if r["reason"] == "home":
                    continue
                over = True
                break
            for p in r["scans"]:
                x, y = p["x_m"], p["y_m"]
                where = truth.at(float(p["t"])) if isinstance(truth, Ensemble) else targets
                scan = simulator.scan(sensing[d], x, y, where)
                reports = centres[scan.report_cells].tolist()
                detected = [] if moving else np.flatnonzero(scan.detected).tolist()
                message = {"type": "scan", "t": p["t"], "drone": d, "x_m": x, "y_m": y,
                           "heading_rad": p["heading_rad"], "reports": reports}  # fmt: skip
                if not moving:
                    message["detected"] = detected
                ask(message)
        k += 0 if over else 1
    state = ask({"type": "state"})
    if end:
        ask({"type": "end"})
    return {
        "messages": link.sent,
        "steps": state["steps_done"],
        "ospa_m": state["ospa_m"],
        "state": state,
    }
