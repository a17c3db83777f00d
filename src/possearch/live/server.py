"""``possearch live``: the journaled live mission behind a transport (SPEC §11.4).

:class:`LiveServer` takes lines from its sources (standard input, TCP clients, the MAVLink
bridge) through one queue and answers each in order: parse and check it, answer a
journaled id from the journal, apply it, commit it to ``DIR/journal.sqlite``, then reply.
A line that cannot be applied gets one error reply and changes nothing; the server keeps
serving. A client that disconnects mid-line loses only that line.

The outputs of the steps flown so far (``steps.csv``, ``history.npz``, ``summary.json``) are
rewritten at most every :data:`WRITE_EVERY_S` seconds after a step, so that ``possearch view
DIR`` works while the mission flies; every output (and the figures) when the mission ends.
"""

from __future__ import annotations

import contextlib
import copy
import hmac
import queue
import socket
import struct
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
        journal_wait_s: float | None = None,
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
            self.journal = Journal.open(out, journal_wait_s)
            try:
                self._check_meta(self.journal.meta(), meta)
                self.replayed = self._replay()
            except BaseException:
                self.journal.close()
                raise
        else:
            self.journal = Journal.create(out, meta, journal_wait_s)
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
        """Serve TCP clients (a thread; each client in its own, at most :data:`MAX_CLIENTS`
        at once, their lines through the one queue). With ``token`` a client's first line
        must be exactly it, within :data:`AUTH_TIMEOUT_S` of connecting (compared in constant
        time; a wrong, late or absent one is refused, logged and disconnected). No socket
        event of a client (a reset, a half line, silence) reaches past its own thread."""
        srv = socket.create_server((host, port), family=_family(host), backlog=16)
        port = srv.getsockname()[1]
        if ready is not None:
            ready(port)
        pending = threading.BoundedSemaphore(MAX_PENDING)
        clients = threading.BoundedSemaphore(MAX_CLIENTS)

        def serve_one(conn: socket.socket, who: str) -> None:
            try:
                with conn:
                    self._client(conn, who, token, pending, clients)
            except Exception as exc:  # a socket's own failure ends only this client
                self._log(f"{who}: connection ended ({type(exc).__name__}: {exc})")

        def loop() -> None:
            while True:
                try:
                    conn, addr = srv.accept()
                except OSError as exc:  # an aborted handshake: keep accepting
                    self._log(f"accept: {exc.strerror or exc}")
                    time.sleep(0.05)
                    continue
                who = f"{addr[0]}:{addr[1]}"
                if not pending.acquire(blocking=False):
                    self._log(f"{who}: refused ({MAX_PENDING} connections wait for their token)")
                    _refuse(conn, "busy: too many connections waiting for their token")
                    continue
                threading.Thread(target=serve_one, args=(conn, who), daemon=True,
                                 name=f"possearch-live-{who}").start()  # fmt: skip

        t = threading.Thread(target=loop, name="possearch-live-tcp", daemon=True)
        t.start()
        return t

    def _client(self, conn: socket.socket, who: str, token: bytes | None,
                pending: threading.BoundedSemaphore,
                clients: threading.BoundedSemaphore) -> None:  # fmt: skip
        """One client: its token (holding a ``pending`` place), then its lines (holding a
        ``clients`` place)."""
        try:
            ok = self._authenticate(conn, who, token)
        finally:
            pending.release()
        if not ok:
            return
        if not clients.acquire(blocking=False):
            self._log(f"{who}: refused ({MAX_CLIENTS} clients connected already)")
            _refuse(conn, f"busy: {MAX_CLIENTS} clients connected already")
            return
        if token is not None:
            _send(conn, dumps({"type": "ok", "auth": True}))
        try:
            self._serve_client(conn, who)
        finally:
            clients.release()

    def _authenticate(self, conn: socket.socket, who: str, token: bytes | None) -> bool:
        if token is None:
            return True
        first = first_line(conn, len(token) + 2, AUTH_TIMEOUT_S)
        if first is None or not hmac.compare_digest(first, token):
            why = "no token in time" if first is None else "wrong token"  # too long: wrong
            self._log(f"{who}: {why}; connection refused")
            _send(conn, dumps({"type": "error", "id": None, "message": why}))
            return False
        return True

    def _serve_client(self, conn: socket.socket, who: str) -> None:
        lock = threading.Lock()

        def reply(text: str) -> None:  # called by the serving loop: must never block it long
            with lock:
                try:
                    conn.sendall(text.encode("utf-8"))
                except OSError:  # gone, or not reading its replies: it is disconnected
                    with contextlib.suppress(OSError):
                        conn.shutdown(socket.SHUT_RDWR)

        conn.settimeout(None)
        # a client that stops reading its replies must not hold the loop: sends time out
        conn.setsockopt(socket.SOL_SOCKET, socket.SO_SNDTIMEO,
                        struct.pack("ll", int(SEND_TIMEOUT_S), 0))  # fmt: skip
        rfile = conn.makefile("rb")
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
        finally:
            rfile.close()
        self._log(f"{who}: disconnected")


#: TCP clients served at once; one more is told so and disconnected
MAX_CLIENTS = 8
#: seconds a reply may wait for a client to read; then the client is disconnected
SEND_TIMEOUT_S = 5
#: TCP connections waiting for their token at once (each for at most AUTH_TIMEOUT_S)
MAX_PENDING = 64
#: seconds a TCP client has to send its token line after connecting
AUTH_TIMEOUT_S = 10.0


#: what :func:`first_line` answers for a line longer than its limit (never a token)
TOO_LONG = b"\n"


def first_line(conn: socket.socket, limit: int, timeout_s: float) -> bytes | None:
    """The first line a client sends, without its newline, read within ``timeout_s`` of
    now in all (a byte now and then does not extend it); None if it does not come in time
    or the client goes away; :data:`TOO_LONG` when the line is longer than ``limit`` bytes.
    Reads byte by byte so that nothing after the line is consumed."""
    deadline = time.monotonic() + timeout_s
    got = bytearray()
    while True:
        if len(got) > limit:
            return TOO_LONG
        left = deadline - time.monotonic()
        if left <= 0.0:
            return None
        conn.settimeout(left)
        try:
            b = conn.recv(1)
        except (TimeoutError, OSError):
            return None
        if not b:
            return None
        if b == b"\n":
            return bytes(got)
        got += b


def _send(conn: socket.socket, text: str) -> None:
    """Send a line to a client, in at most a second; a client gone is no error."""
    try:
        conn.settimeout(1.0)
        conn.sendall(text.encode("utf-8"))
    except OSError:
        pass


def _refuse(conn: socket.socket, message: str) -> None:
    with conn:
        _send(conn, dumps({"type": "error", "id": None, "message": message}))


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
