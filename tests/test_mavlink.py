"""The MAVLink bridge (SPEC §11.4, issue 23): a vehicle in another process, built on
pymavlink, over UDP loopback, receives the guided targets and the uploaded mission through
the real message sequence, and its pose stream drives the mission."""

from __future__ import annotations

import json
import math
import signal
import socket
import sqlite3
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
import tomli_w

from possearch.config.scenario import from_dict
from possearch.live.mavlink import (
    FENCE_EXCLUSION,
    FENCE_INCLUSION,
    NAV_WAYPOINT,
    POSITION_ONLY,
    RALLY_POINT,
    accept_radius,
    mission_items,
)
from possearch.mission.batch import fly_open_loop
from possearch.outputs.flightplan import flight_plans
from possearch.world.build import world
from tests.conftest import small_dict
from tests.helpers import ROOT

VEHICLE = Path(__file__).with_name("mav_vehicle.py")


def _free_udp_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def _placed() -> dict:
    d = small_dict()
    d["area"].update(origin_lon=8.5, origin_lat=47.3)
    d.setdefault("plan", {}).update(altitude_m=120.0)
    return d


def test_mission_items_follow_the_flight_plan():
    sc = from_dict(_placed())
    plan = flight_plans(fly_open_loop(sc, "possibilistic", 0, steps=5), sc)[0]
    items = mission_items(plan)
    assert len(items[0]) == len(plan.lon) + 1  # home first
    assert items[0][0][6:8] == (plan.home[1], plan.home[0])
    assert all(i[1] == NAV_WAYPOINT and i[8] == 120.0 for i in items[0][1:])
    ring = plan.area[0]
    assert [i[1] for i in items[1]] == [FENCE_INCLUSION] * (len(ring) - 1)
    assert all(i[2] == len(ring) - 1 for i in items[1])  # param1: the polygon's vertex count
    assert items[2] == [(6, RALLY_POINT, 0.0, 0.0, 0.0, 0.0, plan.home[1], plan.home[0], 120.0)]


@pytest.mark.slow
def test_a_pymavlink_vehicle_gets_targets_and_the_mission_and_drives_the_pose(tmp_path):
    d = _placed()
    cfg = tmp_path / "placed.toml"
    cfg.write_text(tomli_w.dumps(d), encoding="utf-8")
    sc = from_dict(d)
    geo = world(sc).placement
    port = _free_udp_port()
    out = tmp_path / "m"
    live = subprocess.Popen(
        [sys.executable, "-m", "possearch", "live", "--config", str(cfg), "--out", str(out),
         "--mavlink", f"udpin:127.0.0.1:{port}", "--no-figures", "--quiet"],
        stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True, cwd=ROOT,
    )  # fmt: skip
    lon, lat = (float(v[0]) for v in geo.to_lonlat([10_000.0], [1_000.0]))
    report = tmp_path / "vehicle.json"
    vehicle = subprocess.Popen(
        [sys.executable, str(VEHICLE), f"udpout:127.0.0.1:{port}", str(report), str(lon),
         str(lat), "90", "20"],
        cwd=ROOT,
    )  # fmt: skip

    def ask(message: dict) -> dict:
        live.stdin.write(json.dumps(message) + "\n")  # type: ignore[union-attr]
        live.stdin.flush()  # type: ignore[union-attr]
        return json.loads(live.stdout.readline())  # type: ignore[union-attr]

    try:
        deadline = time.monotonic() + 60
        while ask({"type": "state"})["drones"][0]["t"] < 3.0:  # the pose stream arrives
            assert time.monotonic() < deadline, "no pose from the vehicle"
            time.sleep(0.1)
        start = ask({"type": "state"})["drones"][0]
        assert start["x_m"] == pytest.approx(10_000.0, abs=300.0)
        action = ask({"type": "plan", "id": "p"})
        assert action["type"] == "action"
        end = action["end"]
        # the vehicle flies the guided targets: the mission's pose reaches the action's end
        deadline = time.monotonic() + 60
        while True:
            pose = ask({"type": "state"})["drones"][0]
            gap = math.hypot(pose["x_m"] - end["x_m"], pose["y_m"] - end["y_m"])
            if gap < 2 * accept_radius(20.0) + 40.0:
                break
            assert time.monotonic() < deadline, f"the vehicle did not fly the plan ({gap:.0f} m)"
            time.sleep(0.1)
        uploaded = ask({"type": "upload", "id": "u"})
        assert uploaded["type"] == "uploaded", uploaded
    finally:
        vehicle.send_signal(signal.SIGTERM)
        vehicle.wait(timeout=30)
        live.stdin.close()  # type: ignore[union-attr]
        code = live.wait(timeout=60)
        live.stdout.close()  # type: ignore[union-attr]
    assert code == 0
    got = json.loads(report.read_text())
    # the guided targets: every waypoint of the action, in order, position only
    want = [[round(w["lat"] * 1e7), round(w["lon"] * 1e7)] for w in action["waypoints"]]
    assert [t[:2] for t in got["targets"]] == want
    assert {(t[2], t[3], t[4]) for t in got["targets"]} == {(120.0, 6, POSITION_ONLY)}
    # the mission protocol: every item asked for and acknowledged, for the three types
    plan = flight_plans(fly_open_loop(sc, "possibilistic", 0), sc)[0]
    items = mission_items(plan)
    assert got["acks"] == [0, 1, 2]
    for kind, name in ((0, "mission"), (1, "fence"), (2, "rally")):
        rows = got["items"][str(kind)]
        assert uploaded[name] == len(items[kind]) == len(rows)
        assert [r[0] for r in rows] == list(range(len(rows)))
        for r, it in zip(rows, items[kind], strict=True):
            assert (r[1], r[2]) == (it[0], it[1])
            assert (r[4], r[5]) == (round(it[6] * 1e7), round(it[7] * 1e7))
    assert {r[2] for r in got["items"]["1"]} <= {FENCE_INCLUSION, FENCE_EXCLUSION}
    # the vehicle's poses are journaled inputs like any other
    with sqlite3.connect(out / "journal.sqlite") as db:
        n = db.execute("SELECT COUNT(*) FROM inputs WHERE source = 'mavlink'").fetchone()[0]
    assert n >= 3


# -- issue 34.4: the link's guard, its clock, its rounding ------------------------------------
@pytest.mark.parametrize("url", ["udpin:0.0.0.0:14550", "tcpin:0.0.0.0:5760", "udp:10.0.0.1:1",
                                 "udpout:192.0.2.7:14550", "tcp:[2001:db8::1]:5760"])  # fmt: skip
def test_a_link_beyond_loopback_needs_allow_remote(url):
    from possearch.errors import ExperimentError
    from possearch.live.mavlink import check_url

    with pytest.raises(ExperimentError, match="--mavlink: .*not loopback.*--allow-remote"):
        check_url(url, allow_remote=False)
    check_url(url, allow_remote=True)
    check_url(url.replace(url.split(":", 1)[1].rsplit(":", 1)[0], "127.0.0.1"), False)


def test_empty_and_non_telemetry_links_are_one_line_and_write_nothing(tmp_path):
    from tests.helpers import cli

    cfg = tmp_path / "placed.toml"
    cfg.write_text(tomli_w.dumps(_placed()), encoding="utf-8")
    text = tmp_path / "notes.txt"
    text.write_text("this is not a telemetry log\n" * 10)
    tlog = tmp_path / "flight.tlog"  # 8 bytes of time, then a MAVLink 2 frame's start
    tlog.write_bytes(b"\0" * 8 + b"\xfd" + b"\0" * 40)
    for url, want in (("", "empty"), ("   ", "empty"), (str(text), "not a MAVLink telemetry"),
                      ("udpin:0.0.0.0:14550", "not loopback"), ("nonsense", "not a link"),
                      ("udpin:127.0.0.1:x", "not udpin:HOST:PORT")):  # fmt: skip
        out = tmp_path / "never"
        r = cli("live", "--config", str(cfg), "--out", str(out), "--mavlink", url)
        assert r.returncode == 2, (url, r.stderr)
        assert r.stderr.count("\n") == 1 and want in r.stderr, (url, r.stderr)
        assert not out.exists(), url
    from possearch.live.mavlink import check_url

    check_url(str(tlog), allow_remote=False)  # a telemetry log replays
    check_url("/dev/ttyUSB0,57600", allow_remote=False)  # a serial wire


class _Clock:
    """The bridge's clock rule alone (Bridge.mission_time on a bare object)."""

    def __init__(self, t0: float = 0.0) -> None:
        from possearch.live.mavlink import Bridge

        self.b = object.__new__(Bridge)
        self.b.first_ms = None
        self.b.t0 = t0
        self.lines: list[str] = []
        self.b.log = self.lines.append

    def __call__(self, ms: int, wall: float) -> float:
        return self.b.mission_time(ms, wall)


def test_a_clock_jump_or_a_reboot_is_logged_and_time_goes_on_by_the_wall_clock():
    c = _Clock(t0=100.0)
    assert c(5_000, 0.0) == 100.0
    assert c(6_000, 1.0) == 101.0  # the vehicle's clock runs with the wall clock
    assert c(7_500, 1.9) == 102.5  # a little ahead of the wall (delays): believed
    assert c.lines == []
    assert c(4_294_967_295, 2.9) == pytest.approx(103.5)  # 49 days ahead: a bad clock
    assert len(c.lines) == 1 and "jumped" in c.lines[0]
    assert c(0, 3.9) == pytest.approx(104.5)  # wrapped / rebooted back to 0
    assert c(1_000, 4.9) == pytest.approx(105.5)  # and on from the new anchor
    assert len(c.lines) == 2
    times = [c(1_000 + 500 * i, 4.9 + 0.5 * i) for i in range(1, 5)]
    assert times == pytest.approx([106.0, 106.5, 107.0, 107.5])  # never back, never a jump


def test_a_start_on_the_edge_rounded_by_the_link_is_accepted(tmp_path):
    """The start at y = 0 comes back from 1e-7-degree lat/lon a hair outside S (0.3 refused
    it as outside); within 5 cm it is on the edge, and further out still refused."""
    from possearch.live.protocol import ProtocolError, parse
    from possearch.live.session import LiveMission

    sc = from_dict(_placed())
    geo = world(sc).placement
    live = LiveMission(sc, "possibilistic", 0)
    worst = 0.0
    for x in np.linspace(0.0, 20_000.0, 41):
        lon, lat = (float(v[0]) for v in geo.to_lonlat([x], [0.0]))
        lon, lat = round(lon, 7), round(lat, 7)
        _, y = (float(v[0]) for v in geo.to_local([lon], [lat]))
        worst = min(worst, y)
        line = json.dumps({"type": "pose", "t": 0.0, "lon": lon, "lat": lat, "heading_rad": 1.5})
        live.handle(parse(line.encode(), 10_000))  # accepted
    assert worst < 0.0  # the rounding did put some outside
    lon, lat = (float(v[0]) for v in geo.to_lonlat([10_000.0], [-1.0]))
    line = json.dumps({"type": "pose", "t": 1.0, "lon": lon, "lat": lat, "heading_rad": 1.5})
    with pytest.raises(ProtocolError, match="outside the area S"):
        live.handle(parse(line.encode(), 10_000))


@pytest.mark.parametrize("framed", [False, True])
def test_a_garbage_datagram_does_not_swallow_the_next_valid_ones(framed):
    """pymavlink alone takes the valid datagrams after `0xFD 0xFF ...` as that frame's
    payload (framed=False shows it); possearch's framing drops the unfinished frame."""
    from possearch.live.mavlink import datagram_framing, mavutil

    mu = mavutil()
    port = _free_udp_port()
    rx = mu.mavlink_connection(f"udpin:127.0.0.1:{port}")
    if framed:
        datagram_framing(rx, mu)
    tx = mu.mavlink_connection(f"udpout:127.0.0.1:{port}", source_system=1)
    raw = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    try:
        raw.sendto(b"\xfd\xff" + b"\x00" * 20, ("127.0.0.1", port))
        time.sleep(0.05)
        for i in range(5):
            tx.mav.global_position_int_send(1000 * i, 450000000, 100000000, 0, 0, 0, 0, 0, 0)
            time.sleep(0.02)
        got = []
        deadline = time.monotonic() + 2.0
        while time.monotonic() < deadline and len(got) < 5:
            m = rx.recv_match(type="GLOBAL_POSITION_INT", blocking=True, timeout=0.2)
            if m is not None:
                got.append(m.time_boot_ms)
    finally:
        raw.close()
        tx.close()
        rx.close()
    if framed:
        assert got == [0, 1000, 2000, 3000, 4000]
    else:
        assert len(got) < 5  # the unframed parser lost some: the test can tell
