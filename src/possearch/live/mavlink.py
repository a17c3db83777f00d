"""The MAVLink bridge of ``possearch live --mavlink URL`` (SPEC §11.4; extra ``mavlink``).

Poses come from the vehicle's ``GLOBAL_POSITION_INT``: ``lat``, ``lon`` (1e-7 degrees),
``hdg`` (centidegrees clockwise from north, converted to counter-clockwise from east; when
unknown, the direction of the velocity), ``time_boot_ms`` mapped to the mission's time from
the first message (after a ``--resume``, from the mission's last time; a clock that jumps, or
a vehicle that reboots, is logged and the time goes on by the wall clock: :data:`CLOCK_SLACK_S`).
They enter the same
queue as the JSON lines, one every :data:`POSE_INTERVAL_S` seconds of vehicle time, and are
journaled like any input.

Each planned action's waypoints (SPEC §11.3) are sent as guided targets,
``SET_POSITION_TARGET_GLOBAL_INT`` in ``MAV_FRAME_GLOBAL_RELATIVE_ALT_INT`` with the
position-only type mask, one at a time: the next when the vehicle is within
:func:`accept_radius` of the current one. ``{"type": "upload"}`` sends the flight plan of
``possearch plan`` (the method's path when nothing is reported), the fence (the area as an
inclusion polygon, every no-fly zone as an exclusion polygon) and the rally point (home)
through the mission protocol: ``MISSION_COUNT``, the vehicle's ``MISSION_REQUEST_INT`` for
each item, ``MISSION_ITEM_INT``, its ``MISSION_ACK``, for mission types MISSION, FENCE and
RALLY. Scans still arrive as JSON lines from the detector.
"""

from __future__ import annotations

import json
import math
import os
import queue
import threading
import time
from collections.abc import Callable
from typing import Any

from possearch.errors import ExperimentError
from possearch.live.protocol import ProtocolError

#: a pose from the vehicle is queued at most this often (seconds of its clock)
POSE_INTERVAL_S = 1.0
#: how long the vehicle may take to answer one step of the mission protocol
MISSION_TIMEOUT_S = 5.0
#: ``POSITION_TARGET_TYPEMASK``: ignore velocity, acceleration, yaw and yaw rate
POSITION_ONLY = 0b110111111000  # 3576
#: MAVLink's mission types and the commands of SPEC §11.4
MISSION, FENCE, RALLY = 0, 1, 2
NAV_WAYPOINT = 16
FENCE_INCLUSION, FENCE_EXCLUSION = 5001, 5002
RALLY_POINT = 5100
FRAME_GLOBAL, FRAME_RELATIVE_ALT_INT = 0, 6


def mavutil() -> Any:
    """pymavlink's ``mavutil`` speaking MAVLink 2 (mission types need it)."""
    os.environ.setdefault("MAVLINK20", "1")
    try:
        from pymavlink import mavutil as mu
    except ImportError:
        raise ExperimentError(
            "--mavlink: needs pymavlink (pip install 'possearch[mavlink]')"
        ) from None
    if getattr(mu, "mavlink", None) is None or mu.mavlink.WIRE_PROTOCOL_VERSION != "2.0":
        mu.set_dialect("ardupilotmega")
    return mu


def accept_radius(speed_mps: float) -> float:
    """A guided target counts as reached within this many metres: three seconds of flight,
    at least 30 m."""
    return max(30.0, 3.0 * speed_mps)


def mission_items(plan: Any) -> dict[int, list[tuple]]:
    """The items of each mission type for a :class:`~possearch.outputs.flightplan.FlightPlan`:
    ``(frame, command, param1..4, lat, lon, alt)``. Mission item 0 is home (ArduPilot's
    convention, as in ``mission.waypoints``)."""
    hlon, hlat = plan.home
    alt = float(plan.altitude_m)
    mission = [(FRAME_RELATIVE_ALT_INT, NAV_WAYPOINT, 0.0, 0.0, 0.0, 0.0, hlat, hlon, 0.0)]
    mission += [(FRAME_RELATIVE_ALT_INT, NAV_WAYPOINT, 0.0, 0.0, 0.0, 0.0, la, lo, alt)
                for lo, la in zip(plan.lon.tolist(), plan.lat.tolist(), strict=True)]  # fmt: skip
    fence: list[tuple] = []
    for rings, cmd in ((plan.area, FENCE_INCLUSION), (plan.no_fly, FENCE_EXCLUSION)):
        for ring in rings:
            pts = ring[:-1] if len(ring) > 1 and (ring[0] == ring[-1]).all() else ring
            fence += [(FRAME_GLOBAL, cmd, float(len(pts)), 0.0, 0.0, 0.0, float(la), float(lo),
                       0.0) for lo, la in pts.tolist()]  # fmt: skip
    rally = [(FRAME_RELATIVE_ALT_INT, RALLY_POINT, 0.0, 0.0, 0.0, 0.0, hlat, hlon, alt)]
    return {MISSION: mission, FENCE: fence, RALLY: rally}


#: pymavlink's network links: the URL's scheme and whether the HOST is where it listens
NETWORK_SCHEMES = {"udpin": True, "udp": True, "udpbcast": True, "tcpin": True,
                   "udpout": False, "tcp": False}  # fmt: skip


def check_url(url: str, allow_remote: bool) -> None:
    """Refuse, in one line, a ``--mavlink`` URL that is empty, a network endpoint beyond
    loopback without ``--allow-remote`` (any peer could feed poses, which are journaled), or
    a file that is not a MAVLink telemetry log (pymavlink would read any file as one).
    Serial devices (``/dev/...``, ``COM3``, with ``,BAUD``) are a wire: allowed."""
    from possearch.live.server import is_loopback

    if not url.strip():
        raise ExperimentError("--mavlink: empty (expected e.g. udpin:127.0.0.1:14550)")
    scheme, sep, rest = url.partition(":")
    if sep and scheme.lower() in NETWORK_SCHEMES:
        host, _, port = rest.rpartition(":")
        host = host.strip("[]")
        if not host or not port.isdigit():
            raise ExperimentError(f"--mavlink: {url!r} is not {scheme}:HOST:PORT")
        if not is_loopback(host) and not allow_remote:
            where = "listens on" if NETWORK_SCHEMES[scheme.lower()] else "talks to"
            raise ExperimentError(
                f"--mavlink: {url} {where} {host}, not loopback: any peer there could feed "
                "poses (pass --allow-remote to link a vehicle beyond this machine)"
            )
        return
    device = url.split(",", 1)[0]
    if device.startswith("/dev/") or device.upper().startswith("COM"):
        return
    path = os.path.abspath(device)
    if os.path.isfile(path):
        with open(path, "rb") as fh:
            head = fh.read(9)
        # a telemetry log: 8 bytes of timestamp, then a MAVLink 1 or 2 frame's start byte
        if len(head) < 9 or head[8] not in (0xFE, 0xFD):
            raise ExperimentError(f"--mavlink: {url}: not a MAVLink telemetry log (.tlog)")
        return
    raise ExperimentError(
        f"--mavlink: {url!r}: not a link (expected udpin:HOST:PORT, tcp:HOST:PORT, a serial "
        "device or a .tlog file)"
    )


def datagram_framing(conn: Any, mu: Any) -> None:
    """On a UDP link, a frame that a datagram leaves unfinished is dropped when the next
    datagram arrives: every MAVLink sender puts whole frames in a datagram, so the rest of a
    frame is never in the next one. Without this, a garbage datagram that reads as the start
    of a long frame (``0xFD`` and a length of 255) makes pymavlink's parser take the next
    valid datagrams as that frame's payload, and drop them."""
    if not isinstance(conn, mu.mavudp):
        return
    recv = conn.recv
    initial = mu.mavlink.HEADER_LEN_V1 + 2  # the parser's expected length when empty

    def recv_whole(n: int | None = None) -> bytes:
        data = recv(n)
        mav = conn.mav
        if data and mav.buf_len() > 0 and mav.expected_length > mav.buf_len():
            mav.buf = bytearray()
            mav.buf_index = 0
            mav.expected_length = initial
            mav.have_prefix_error = False
        return bytes(data)

    conn.recv = recv_whole


#: a vehicle clock (time_boot_ms) that goes back, or ahead by more than the wall time since
#: its last pose plus this many seconds, is a discontinuity (a reboot, a wrapped or bad
#: clock): logged, and the mission time then goes on from its last value by the wall time
CLOCK_SLACK_S = 10.0


class Bridge:
    """The link to one vehicle (drone 0 of the mission)."""

    def __init__(self, conn: Any, server: Any, log: Callable[[str], None]) -> None:
        self.conn = conn
        self.server = server
        self.log = log
        self.mu = mavutil()
        sc = server.scenario
        self.speed = float(sc.drone.speed_mps)
        from possearch.outputs.flightplan import plan_altitude

        self.altitude = plan_altitude(sc)
        self.targets: list[tuple[float, float]] = []  # (lat, lon) still to send, in order
        self.current: tuple[float, float] | None = None
        self.sent: list[tuple[float, float]] = []
        self.mission_queue: queue.Queue[Any] = queue.Queue()
        self.lock = threading.Lock()
        self.first_ms: int | None = None
        self.last_ms, self.last_wall, self.last_t = 0, 0.0, 0.0
        self.t0 = float(server.live.last_t[0])
        self.last_queued = -math.inf
        self.heading = math.radians(float(sc.drone.start_heading_deg))
        self.target_system, self.target_component = 1, 1
        self.stop = threading.Event()
        self.thread = threading.Thread(target=self._read, name="possearch-mavlink", daemon=True)
        self.thread.start()

    @classmethod
    def open_link(cls, url: str, scenario: Any, allow_remote: bool = False) -> Any:
        """The checked, opened link of ``--mavlink URL`` for ``scenario`` (one line for a
        bad one), before anything of the mission is written."""
        from possearch.outputs.flightplan import require_placement

        check_url(url, allow_remote)
        require_placement(scenario, "--mavlink")
        if int(scenario.drone.count) != 1:
            raise ExperimentError("--mavlink: links one vehicle, the mission has a fleet")
        mu = mavutil()
        try:
            conn = mu.mavlink_connection(url, source_system=255, source_component=190)
        except Exception as exc:  # pymavlink raises bare exceptions for a bad URL or port
            raise ExperimentError(f"--mavlink: {url}: {exc}") from None
        datagram_framing(conn, mu)
        return conn

    @classmethod
    def connect(
        cls, url: str, server: Any, log: Callable[[str], None], allow_remote: bool = False,
        conn: Any = None,
    ) -> Bridge:  # fmt: skip
        """The bridge between ``server`` and the vehicle at ``url`` (``conn``: the link
        :meth:`open_link` opened already)."""
        if conn is None:
            conn = cls.open_link(url, server.scenario, allow_remote)
        log(f"MAVLink on {url}")
        return cls(conn, server, log)

    # -- from the vehicle -----------------------------------------------------------------------
    def _read(self) -> None:
        while not self.stop.is_set():
            try:
                msg = self.conn.recv_match(blocking=True, timeout=0.2)
            except Exception as exc:  # a garbled datagram: pymavlink's own errors
                self.log(f"MAVLink: {exc}")
                continue
            if msg is None:
                continue
            kind = msg.get_type()
            if kind == "HEARTBEAT":
                self.target_system = msg.get_srcSystem()
                self.target_component = msg.get_srcComponent()
            elif kind == "GLOBAL_POSITION_INT":
                self._position(msg)
            elif kind in ("MISSION_REQUEST_INT", "MISSION_REQUEST", "MISSION_ACK"):
                self.mission_queue.put(msg)

    def _position(self, msg: Any) -> None:
        t = self.mission_time(int(msg.time_boot_ms), time.monotonic())
        lat, lon = msg.lat / 1e7, msg.lon / 1e7
        if msg.hdg != 65535:  # centidegrees clockwise from north
            self.heading = math.radians(90.0 - msg.hdg / 100.0)
        elif msg.vx or msg.vy:  # NED velocity: vx north, vy east
            self.heading = math.atan2(msg.vx, msg.vy)
        self._follow(lat, lon)
        if t - self.last_queued < POSE_INTERVAL_S:
            return
        self.last_queued = t
        from possearch.live.server import Line

        line = {"type": "pose", "t": t, "drone": 0, "lon": lon, "lat": lat,
                "heading_rad": (self.heading + math.pi) % (2 * math.pi) - math.pi}  # fmt: skip
        self.server.queue.put(Line((json.dumps(line) + "\n").encode(), "mavlink", None))

    def mission_time(self, ms: int, wall: float) -> float:
        """The mission time (s) of a vehicle time ``ms`` (``time_boot_ms``) received at wall
        time ``wall``: ``t0 + (ms - first ms) / 1000`` while the vehicle's clock runs with the
        wall clock; after a discontinuity (see :data:`CLOCK_SLACK_S`) the anchor moves so
        that the time goes on from the last one by the wall time elapsed."""
        if self.first_ms is None:
            self.first_ms, self.last_ms, self.last_wall = ms, ms, wall
            self.last_t = self.t0
            return self.t0
        dt = (ms - self.last_ms) / 1000.0
        elapsed = max(0.0, wall - self.last_wall)
        if dt < 0.0 or dt > elapsed + CLOCK_SLACK_S:
            t = self.last_t + elapsed
            self.log(
                f"MAVLink: the vehicle's clock jumped by {dt:+.3f} s in {elapsed:.3f} s "
                f"(a reboot or a bad time_boot_ms); mission time goes on at {t:.3f} s"
            )
            self.t0, self.first_ms = t, ms
        self.last_ms, self.last_wall = ms, wall
        self.last_t = self.t0 + (ms - self.first_ms) / 1000.0
        return self.last_t

    # -- guided targets -------------------------------------------------------------------------
    def follow(self, action: dict[str, Any]) -> None:
        """Fly a planned action's waypoints (an ``action`` reply) as guided targets."""
        points = [(w["lat"], w["lon"]) for w in action["waypoints"] if "lat" in w]
        with self.lock:
            self.targets = points
            self.current = None
            self._next()

    def _next(self) -> None:
        if not self.targets:
            return
        lat, lon = self.targets.pop(0)
        self.current = (lat, lon)
        self.sent.append((lat, lon))
        self.conn.mav.set_position_target_global_int_send(
            0, self.target_system, self.target_component, FRAME_RELATIVE_ALT_INT,
            POSITION_ONLY, round(lat * 1e7), round(lon * 1e7), self.altitude,
            0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0,
        )  # fmt: skip

    def _follow(self, lat: float, lon: float) -> None:
        with self.lock:
            if self.current is None:
                return
            clat, clon = self.current
            north = (lat - clat) * 111_320.0
            east = (lon - clon) * 111_320.0 * math.cos(math.radians(clat))
            if math.hypot(north, east) <= accept_radius(self.speed):
                self.current = None
                self._next()

    # -- the mission protocol -------------------------------------------------------------------
    def upload(self) -> dict[str, Any]:
        """Send the plan, the fence and the rally points; the counts the vehicle accepted."""
        from possearch.mission.batch import fly_open_loop
        from possearch.outputs.flightplan import flight_plans

        sc = self.server.scenario
        res = fly_open_loop(sc, self.server.method, self.server.seed)
        items = mission_items(flight_plans(res, sc)[0])
        counts = {}
        for kind, name in ((MISSION, "mission"), (FENCE, "fence"), (RALLY, "rally")):
            self._send_items(kind, items[kind])
            counts[name] = len(items[kind])
        return {"type": "uploaded"} | counts

    def _send_items(self, kind: int, items: list[tuple]) -> None:
        while not self.mission_queue.empty():  # stale answers of an earlier upload
            self.mission_queue.get_nowait()
        mav = self.conn.mav
        with self.lock:
            mav.mission_count_send(self.target_system, self.target_component, len(items), kind)
        deadline = time.monotonic() + MISSION_TIMEOUT_S
        while True:
            try:
                msg = self.mission_queue.get(timeout=max(0.0, deadline - time.monotonic()))
            except queue.Empty:
                raise ProtocolError(
                    f"upload: the vehicle did not answer (mission type {kind}) within "
                    f"{MISSION_TIMEOUT_S:g} s"
                ) from None
            if getattr(msg, "mission_type", 0) != kind:
                continue
            if msg.get_type() == "MISSION_ACK":
                if msg.type != 0:  # MAV_MISSION_ACCEPTED
                    raise ProtocolError(f"upload: the vehicle refused mission type {kind} "
                                        f"(MAV_MISSION_RESULT {msg.type})")  # fmt: skip
                return
            seq = int(msg.seq)
            if not 0 <= seq < len(items):
                raise ProtocolError(f"upload: the vehicle asked for item {seq} of {len(items)}")
            frame, cmd, p1, p2, p3, p4, lat, lon, alt = items[seq]
            with self.lock:
                mav.mission_item_int_send(
                    self.target_system, self.target_component, seq, frame, cmd,
                    1 if seq == 0 and kind == MISSION else 0, 1, p1, p2, p3, p4,
                    round(lat * 1e7), round(lon * 1e7), alt, kind,
                )  # fmt: skip
            deadline = time.monotonic() + MISSION_TIMEOUT_S

    def close(self) -> None:
        self.stop.set()
        self.thread.join(timeout=2.0)
        try:
            self.conn.close()
        except Exception:  # closing a socket pymavlink already lost
            pass
