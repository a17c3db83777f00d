"""A MAVLink vehicle for the bridge's test, in its own process (pymavlink over UDP).

``python tests/mav_vehicle.py URL REPORT LON LAT HEADING_DEG SPEED``: starts at (LON, LAT),
streams HEARTBEAT and GLOBAL_POSITION_INT (its clock runs 50 times faster than the wall),
flies straight at the latest SET_POSITION_TARGET_GLOBAL_INT it was sent, and answers the
mission protocol as a vehicle does (MISSION_COUNT -> MISSION_REQUEST_INT for each item ->
MISSION_ACK). On SIGTERM it writes what it received to REPORT (JSON) and exits.
"""

from __future__ import annotations

import json
import math
import os
import signal
import sys
import time

os.environ["MAVLINK20"] = "1"
from pymavlink import mavutil  # noqa: E402

SPEEDUP = 50.0


def main() -> None:
    url, report = sys.argv[1], sys.argv[2]
    lon, lat, heading, speed = (float(v) for v in sys.argv[3:7])
    conn = mavutil.mavlink_connection(url, source_system=1, source_component=1)
    mav = conn.mav
    got = {"targets": [], "items": {"0": [], "1": [], "2": []}, "acks": []}
    stopping = []
    signal.signal(signal.SIGTERM, lambda *_: stopping.append(1))
    target = None
    pending: dict[int, int] = {}  # mission type -> items expected
    boot = time.monotonic()
    last_beat = last_pos = 0.0
    sim_ms = 0
    while not stopping:
        now = time.monotonic()
        if now - last_beat > 0.5:
            mav.heartbeat_send(
                mavutil.mavlink.MAV_TYPE_FIXED_WING,
                mavutil.mavlink.MAV_AUTOPILOT_ARDUPILOTMEGA,
                0,
                0,
                0,
            )
            last_beat = now
        if now - last_pos >= 0.02:  # 50 Hz wall = 1 s of vehicle time
            dt = 1.0
            sim_ms += int(dt * 1000)
            if target is not None:
                tlat, tlon = target
                north = (tlat - lat) * 111_320.0
                east = (tlon - lon) * 111_320.0 * math.cos(math.radians(lat))
                heading = math.degrees(math.atan2(north, east))
            step = speed * dt
            lat += step * math.sin(math.radians(heading)) / 111_320.0
            lon += (
                step * math.cos(math.radians(heading)) / (111_320.0 * math.cos(math.radians(lat)))
            )
            hdg = round((90.0 - heading) * 100.0) % 36000
            vn = speed * math.sin(math.radians(heading))
            ve = speed * math.cos(math.radians(heading))
            mav.global_position_int_send(
                sim_ms,
                round(lat * 1e7),
                round(lon * 1e7),
                100_000,
                100_000,
                round(vn * 100),
                round(ve * 100),
                0,
                hdg,
            )
            last_pos = now
        msg = conn.recv_match(blocking=True, timeout=0.005)
        if msg is None:
            continue
        kind = msg.get_type()
        if kind == "SET_POSITION_TARGET_GLOBAL_INT":
            target = (msg.lat_int / 1e7, msg.lon_int / 1e7)
            got["targets"].append(
                [msg.lat_int, msg.lon_int, msg.alt, msg.coordinate_frame, msg.type_mask]
            )
        elif kind == "MISSION_COUNT":
            pending[msg.mission_type] = msg.count
            got["items"][str(msg.mission_type)] = []
            mav.mission_request_int_send(
                msg.get_srcSystem(), msg.get_srcComponent(), 0, msg.mission_type
            )
        elif kind == "MISSION_ITEM_INT":
            items = got["items"][str(msg.mission_type)]
            items.append([msg.seq, msg.frame, msg.command, msg.param1, msg.x, msg.y, msg.z])
            if msg.seq + 1 < pending[msg.mission_type]:
                mav.mission_request_int_send(
                    msg.get_srcSystem(), msg.get_srcComponent(), msg.seq + 1, msg.mission_type
                )
            else:
                mav.mission_ack_send(
                    msg.get_srcSystem(), msg.get_srcComponent(), 0, msg.mission_type
                )
                got["acks"].append(msg.mission_type)
    with open(report, "w", encoding="utf-8") as fh:
        json.dump(got | {"wall_s": time.monotonic() - boot}, fh)


if __name__ == "__main__":
    main()
