"""``possearch live``: the journaled live mission behind a transport (SPEC §11.4).

:class:`LiveServer` takes lines from its sources (standard input, one TCP client at a time,
the MAVLink bridge) through one queue and answers each in order: parse and check it, answer a
journaled id from the journal, apply it, commit it to ``DIR/journal.sqlite``, then reply.
A line that cannot be applied gets one error reply and changes nothing; the server keeps
serving. A client that disconnects mid-line loses only that line.

The outputs of the steps flown so far (``steps.csv``, ``history.npz``, ``summary.json``) are
rewritten at most every :data:`WRITE_EVERY_S` seconds after a step, so that ``possearch view
DIR`` works while the mission flies; every output (and the figures) when the mission ends.
"""

from __future__ import annotations

import copy
import hmac
import queue
import socket
import sys
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any, BinaryIO

from possearch.config.schema import Scenario
from possearch.errors import ExperimentError
from possearch.live.journal import Journal
from possearch.live.protocol import INPUTS, MAX_LINE_BYTES, ProtocolError, dumps, parse
from possearch.live.session import LiveMission

#: the outputs of a live mission are rewritten at most this often (wall seconds)
WRITE_EVERY_S = 2.0
#: what ``possearch view`` and a reader of the directory need while the mission flies
LIVE_OUTPUTS = ("steps", "history", "summary")

Reply = Callable[[str], None]


@dataclass
class Line:
    """One line from a source; ``reply`` writes the answer back (None: nobody listens)."""

    data: bytes | None  # None: the source ended (standard input closed)
    source: str
    reply: Reply | None
    too_long: bool = False


def read_lines(stream: BinaryIO, limit: int):
    """The lines of ``stream`` (newline included), ``b""``-free; a line longer than
    ``limit`` bytes is yielded as ``None`` (its rest skipped); a last line without its
    newline (the client went away mid-line) is dropped."""
    while True:
        line = stream.readline(limit + 1)
        if not line:
            return
        if line.endswith(b"\n"):
            yield line
            continue
        if len(line) <= limit:  # end of stream mid-line
            return
        yield None
        while True:  # skip the rest of the long line
            rest = stream.readline(limit + 1)
            if not rest:
                return
            if rest.endswith(b"\n"):
                break


class LiveServer:
    """One live mission in ``out`` and the loop that serves it."""

    def __init__(
        self,
        scenario: Scenario,
        method: str,
        out: Path,
        seed: int = 0,
        resume: bool = False,
        figures: bool = True,
        max_line_bytes: int = MAX_LINE_BYTES,
        log: Callable[[str], None] | None = None,
    ) -> None:
        from possearch.outputs import MissionRecorder

        self.scenario = scenario
        self.out = out
        self.seed = seed
        self.figures = figures
        self.max_line_bytes = max_line_bytes
        self.queue: queue.Queue[Line] = queue.Queue()
        self._log = log or (lambda text: print(f"possearch live: {text}", file=sys.stderr))
        self.recorder = MissionRecorder(scenario, scenario.search.max_steps)
        self._last_write = 0.0
        self._replaying = False
        self.live = LiveMission(scenario, method, seed, on_step=self._on_step)
        self.method = self.live.method
        self.ending = False
        self.bridge: Any = None
        meta = {"method": self.method, "seed": str(seed), "scenario": scenario.to_toml()}
        if resume:
            self.journal = Journal.open(out)
            self._check_meta(self.journal.meta(), meta)
            self.replayed = self._replay()
        else:
            self.journal = Journal.create(out, meta)
            self.replayed = 0
        self.write_outputs(final=False)

    # -- the journal ----------------------------------------------------------------------------
    @staticmethod
    def _check_meta(have: dict[str, str], want: dict[str, str]) -> None:
        for key in ("method", "seed", "scenario"):
            if have.get(key) != want[key]:
                what = "the scenario" if key == "scenario" else f"--{key} {want[key]}"
                raise ExperimentError(
                    f"--resume: the journal's mission has another {key} than {what} "
                    f"(journal: {have.get(key, '?')[:60]!r}); resume with the same config, "
                    "method and seed"
                )

    def _replay(self) -> int:
        """Apply every journaled input again; each must give its journaled reply."""
        self._replaying = True
        n = 0
        try:
            for seq, _source, line, stored in self.journal.inputs():
                msg = parse(line.encode("utf-8"), 1 << 62)
                reply = self.live.handle(msg)
                if msg.id is not None:
                    reply["id"] = msg.id
                if dumps(reply) != stored:
                    raise ExperimentError(
                        f"{self.journal.path}: input {seq} does not replay to its journaled "
                        "reply (a journal of another possearch version or an edited file)"
                    )
                n += 1
        except ProtocolError as exc:
            raise ExperimentError(
                f"{self.journal.path}: a journaled input is refused ({exc})"
            ) from None
        finally:
            self._replaying = False
        return n

    # -- the outputs ----------------------------------------------------------------------------
    def _on_step(self, k: int, belief: Any, poses: Any) -> None:
        self.recorder(k, belief, poses)
        if not self._replaying and time.monotonic() - self._last_write >= WRITE_EVERY_S:
            self.write_outputs(final=False)

    def write_outputs(self, final: bool) -> list[str]:
        """The files of the steps flown so far (``final``: all of them, figures too)."""
        from possearch.outputs import write_mission

        res = self.live.mission.result()
        early = not final or not self.recorder.history.ks
        recorder = copy.deepcopy(self.recorder) if early else self.recorder
        if not recorder.history.ks:  # no step yet: the page shows the belief at the start
            recorder.history.add(self.live.mission.belief, 1)
            recorder.history.ks[-1] = recorder.history.last_k = 0
        written, notes = write_mission(
            self.out,
            res,
            self.scenario,
            self.seed,
            recorder,
            self.figures and final,
            None if final else LIVE_OUTPUTS,
        )
        self._last_write = time.monotonic()
        return written

    # -- one line -------------------------------------------------------------------------------
    def handle_line(self, raw: bytes | None, source: str = "client") -> str:
        """The reply to one line (``None``: a line over the size limit)."""
        if raw is None:
            return dumps(
                {
                    "type": "error",
                    "id": None,
                    "message": f"line over the limit of {self.max_line_bytes} bytes",
                }
            )
        try:
            msg = parse(raw, self.max_line_bytes)
        except ProtocolError as exc:
            return dumps({"type": "error", "id": exc.id, "message": str(exc)})
        except Exception as exc:  # a checker's own bug: reading changes nothing, keep serving
            self._log(f"internal error reading a line: {type(exc).__name__}: {exc}")
            return dumps(
                {
                    "type": "error",
                    "id": None,
                    "message": f"internal error reading the line ({type(exc).__name__})",
                }
            )
        if msg.type in INPUTS:
            stored = self.journal.reply_of(msg.id)
            if stored is not None:  # sent again: answered, not applied twice
                return stored
        if msg.type == "end":
            self.ending = True
            return dumps({"type": "bye", "id": msg.id, "step": self.live.mission.k})
        if msg.type == "upload":
            if self.bridge is None:
                return dumps(
                    {
                        "type": "error",
                        "id": msg.id,
                        "message": "upload: no vehicle link (start with --mavlink URL)",
                    }
                )
            try:
                reply = self.bridge.upload()
            except ProtocolError as exc:
                return dumps({"type": "error", "id": msg.id, "message": str(exc)})
            return dumps(reply | {"id": msg.id})
        try:
            reply = self.live.handle(msg)
        except ProtocolError as exc:
            return dumps({"type": "error", "id": msg.id, "message": str(exc)})
        if msg.id is not None:
            reply["id"] = msg.id
        text = dumps(reply)
        if msg.type in INPUTS:
            self.journal.append(source, msg.id, raw.decode("utf-8"), text)
        if reply.get("type") == "action" and self.bridge is not None:
            self.bridge.follow(reply)
        return text

    # -- the loop -------------------------------------------------------------------------------
    def serve(self, idle: Callable[[], None] | None = None) -> None:
        """Answer lines from the queue until a source ends it (standard input closed, an
        ``end`` message); ``idle`` is called between lines (signals)."""
        while not self.ending:
            try:
                item = self.queue.get(timeout=0.25)
            except queue.Empty:
                if idle is not None:
                    idle()
                continue
            if item.data is None and not item.too_long:
                break
            text = self.handle_line(None if item.too_long else item.data, item.source)
            if item.reply is not None:
                item.reply(text)
            elif text.startswith('{"type":"error"'):
                self._log(f"{item.source}: {text.strip()}")
            if idle is not None:
                idle()

    def finish(self) -> list[str]:
        written = self.write_outputs(final=True)
        self.journal.close()
        if self.bridge is not None:
            self.bridge.close()
        return written

    # -- sources --------------------------------------------------------------------------------
    def read_stream(self, stream: BinaryIO, source: str, reply: Reply | None, end: bool) -> None:
        """Queue the lines of ``stream`` (a thread's loop); ``end``: its end ends the mission."""
        for line in read_lines(stream, self.max_line_bytes):
            self.queue.put(Line(line, source, reply, too_long=line is None))
        if end:
            self.queue.put(Line(None, source, None))

    def listen(
        self, host: str, port: int, token: bytes | None, ready: Callable[[int], None] | None = None
    ) -> threading.Thread:
        """Serve one TCP client at a time (a thread); with ``token`` the first line must be
        it (compared in constant time; a wrong one is refused, logged and disconnected)."""
        srv = socket.create_server((host, port), family=_family(host), backlog=4)
        port = srv.getsockname()[1]
        if ready is not None:
            ready(port)

        def loop() -> None:
            while True:
                conn, addr = srv.accept()
                with conn:
                    self._client(conn, f"{addr[0]}:{addr[1]}", token)

        t = threading.Thread(target=loop, name="possearch-live-tcp", daemon=True)
        t.start()
        return t

    def _client(self, conn: socket.socket, who: str, token: bytes | None) -> None:
        rfile = conn.makefile("rb")
        lock = threading.Lock()
        done = threading.Event()

        def reply(text: str) -> None:
            with lock:
                try:
                    conn.sendall(text.encode("utf-8"))
                except OSError:
                    pass

        if token is not None:
            first = rfile.readline(4097)
            if not hmac.compare_digest(first.strip(), token):
                self._log(f"{who}: wrong token; connection refused")
                reply(dumps({"type": "error", "id": None, "message": "wrong token"}))
                return
            reply(dumps({"type": "ok", "auth": True}))
        self._log(f"{who}: connected")
        try:
            for line in read_lines(rfile, self.max_line_bytes):  # type: ignore[arg-type]
                answered = threading.Event()

                def reply_once(text: str, ev: threading.Event = answered) -> None:
                    reply(text)
                    ev.set()

                self.queue.put(Line(line, "tcp", reply_once, too_long=line is None))
                answered.wait()  # one line at a time: the replies keep the client's order
        except OSError:
            pass
        done.set()
        self._log(f"{who}: disconnected")


def _family(host: str) -> socket.AddressFamily:
    return socket.AF_INET6 if ":" in host else socket.AF_INET


def is_loopback(host: str) -> bool:
    """Whether ``host`` names only this machine."""
    import ipaddress

    if host == "localhost":
        return True
    try:
        return ipaddress.ip_address(host).is_loopback
    except ValueError:
        return False
