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
