"""Flight plans a ground station or an autopilot loads (SPEC §11.3).

One file set per drone (``mission.*``, or ``mission-<i>.*`` in a fleet), in WGS84:

- ``mission.plan``: QGroundControl's plan JSON (``fileType "Plan"``, ``version 1``): the
  waypoints as ``SimpleItem`` ``MAV_CMD_NAV_WAYPOINT`` (16) items in
  ``MAV_FRAME_GLOBAL_RELATIVE_ALT`` (3), the area as an inclusion geofence polygon and every
  no-fly zone as an exclusion polygon, home as the planned home position and a rally point;
- ``mission.waypoints``: MAVLink's waypoint text (``QGC WPL 110``), item 0 = home;
- ``mission.kml``: the path as a LineString, the area and no-fly polygons, the waypoints;
- ``mission.gpx``: one track, the waypoints as ``wpt``.

The waypoints are the flyable polyline of :mod:`possearch.world.flight`: every scan pose and
the points that keep each straight leg within ``plan.max_chord_error_m`` of its arc, at
``plan.altitude_m`` above home. Coordinates come from the area's placement on the Earth
(:attr:`possearch.world.build.World.placement`: a polygon area's own, or a rectangle's
``area.origin_lon`` / ``origin_lat``); without one the files cannot be written and
:func:`require_placement` says so in one line.

Altitudes are relative to home everywhere (GPX has no relative altitude: its ``ele`` holds
the same number, and the file's description says so).
"""

from __future__ import annotations

import json
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any
from xml.sax.saxutils import escape, quoteattr

import numpy as np
from numpy.typing import NDArray

from possearch.config.schema import Scenario
from possearch.errors import ConfigError
from possearch.files import atomic_write_text
from possearch.records import MissionResult
from possearch.version import __version__
from possearch.world.build import world
from possearch.world.endurance import HOME
from possearch.world.flight import FlyablePath, flyable_path

#: MAVLink constants the files use (common.xml)
MAV_CMD_NAV_WAYPOINT = 16
MAV_FRAME_GLOBAL = 0
MAV_FRAME_GLOBAL_RELATIVE_ALT = 3
FIRMWARE = {"generic": 0, "ardupilot": 3, "px4": 12}  # MAV_AUTOPILOT
VEHICLE = {"fixed-wing": 1, "multirotor": 2}  # MAV_TYPE
#: decimals of a degree written (1e-8 degrees is about 1 mm)
DIGITS = 8
SUFFIXES = (".plan", ".waypoints", ".kml", ".gpx")


@dataclass(frozen=True)
class FlightPlan:
    """One drone's plan in WGS84: waypoints ``lon``, ``lat`` (degrees, home excluded),
    ``scan`` flags, home ``(lon, lat)``, the altitude above home (m), the speed (m/s), the
    area's outer rings and the no-fly zones' rings (each ``(n, 2)`` lon, lat, closed)."""

    lon: NDArray[np.float64]
    lat: NDArray[np.float64]
    scan: NDArray[np.bool_]
    home: tuple[float, float]
    altitude_m: float
    speed_mps: float
    area: list[NDArray[np.float64]]
    no_fly: list[NDArray[np.float64]]
    name: str = "possearch"
    firmware: str = "generic"
    vehicle: str = "fixed-wing"


def plan_altitude(scenario: Scenario) -> float:
    """``plan.altitude_m``, else ``sensor.altitude_m`` if positive, else 100 m (SPEC §11.3)."""
    a = scenario.plan.altitude_m
    if a is not None:
        return float(a)
    return float(scenario.sensor.altitude_m) if scenario.sensor.altitude_m > 0 else 100.0


def require_placement(scenario: Scenario, what: str = "a flight plan") -> Any:
    """The area's placement on the Earth, or a one-line error saying how to give one."""
    frame = world(scenario).placement
    if frame is None:
        raise ConfigError(
            "area.origin_lon", f"{what} needs the area on the Earth", None,
            "area.origin_lon and area.origin_lat (the rectangle's south-west corner), "
            "or area.polygon_file",
        )  # fmt: skip
    return frame


def drone_paths(result: MissionResult, scenario: Scenario) -> list[FlyablePath]:
    """Each drone's flyable polyline of a mission's recorded steps (SPEC §11.3)."""
    w = world(scenario)
    c = result.columns
    out = []
    for i in range(result.n_drones):
        rows = c["drone"] == i
        if result.phase.size:  # a drone home or held flies no more (no waypoint added)
            rows &= result.phase < HOME
        ends = np.column_stack([c["x_m"][rows], c["y_m"][rows], c["heading_rad"][rows]])
        out.append(flyable_path(result.starts[i], c["turn_rate_rad_s"][rows],
                                c["duration_s"][rows], scenario.drone.speed_mps, w.actions,
                                scenario.plan.max_chord_error_m, ends))  # fmt: skip
    return out


def _rings(geometry: Any) -> list[NDArray[np.float64]]:
    """The outer rings of a (Multi)Polygon (a zone's hole is not airspace one may enter
    from outside: the fence excludes the whole zone, conservatively)."""
    polys = getattr(geometry, "geoms", [geometry])
    return [np.asarray(p.exterior.coords)[:, :2] for p in polys if not p.is_empty]


def flight_plans(result: MissionResult, scenario: Scenario) -> list[FlightPlan]:
    """The flight plan of every drone of a mission, in WGS84."""
    frame = require_placement(scenario)
    from possearch.geo import require

    shapely = require("area.origin_lon", "shapely")
    area = _rings(shapely.from_wkb(frame.lonlat_wkb))
    alt = plan_altitude(scenario)
    no_fly = []
    air = world(scenario).airspace
    if air is not None and air.zones_wkb is not None:  # exclusion polygons in lon/lat
        for ring in _rings(shapely.from_wkb(air.zones_wkb)):
            lon, lat = frame.to_lonlat(ring[:, 0], ring[:, 1])
            no_fly.append(np.column_stack([lon, lat]))
    plans = []
    for path, start in zip(drone_paths(result, scenario), result.starts, strict=True):
        lon, lat = frame.to_lonlat(path.xy[1:, 0], path.xy[1:, 1])
        home = world(scenario).home_xy or (float(start[0]), float(start[1]))
        hlon, hlat = frame.to_lonlat(home[0], home[1])
        plans.append(FlightPlan(np.atleast_1d(lon), np.atleast_1d(lat), path.scan[1:],
                                (float(hlon), float(hlat)), alt, scenario.drone.speed_mps,
                                area, no_fly, scenario.name, scenario.plan.firmware,
                                scenario.plan.vehicle))  # fmt: skip
    return plans


def _deg(v: float) -> float:
    return round(float(v), DIGITS)


def _ring_latlon(ring: NDArray[np.float64]) -> list[list[float]]:
    """A closed lon/lat ring as QGroundControl's open ``[lat, lon]`` vertex list."""
    pts = ring[:-1] if len(ring) > 1 and np.array_equal(ring[0], ring[-1]) else ring
    return [[_deg(lat), _deg(lon)] for lon, lat in pts]


def qgc_plan(p: FlightPlan) -> dict[str, Any]:
    """The QGroundControl plan (its documented ``.plan`` format, mission version 2)."""
    items = []
    for n, (lon, lat) in enumerate(zip(p.lon.tolist(), p.lat.tolist(), strict=True), start=1):
        items.append({
            "AMSLAltAboveTerrain": None,
            "Altitude": p.altitude_m,
            "AltitudeMode": 1,
            "autoContinue": True,
            "command": MAV_CMD_NAV_WAYPOINT,
            "doJumpId": n,
            "frame": MAV_FRAME_GLOBAL_RELATIVE_ALT,
            "params": [0, 0, 0, None, _deg(lat), _deg(lon), p.altitude_m],
            "type": "SimpleItem",
        })  # fmt: skip
    fences = [{"inclusion": True, "polygon": _ring_latlon(r), "version": 1} for r in p.area]
    fences += [{"inclusion": False, "polygon": _ring_latlon(r), "version": 1} for r in p.no_fly]
    home = [_deg(p.home[1]), _deg(p.home[0]), 0.0]
    return {
        "fileType": "Plan",
        "version": 1,
        "groundStation": "QGroundControl",
        "mission": {
            "version": 2,
            "firmwareType": FIRMWARE[p.firmware],
            "vehicleType": VEHICLE[p.vehicle],
            "cruiseSpeed": p.speed_mps,
            "hoverSpeed": p.speed_mps,
            "globalPlanAltitudeMode": 1,
            "plannedHomePosition": home,
            "items": items,
        },
        "geoFence": {"version": 2, "circles": [], "polygons": fences},
        "rallyPoints": {"version": 2, "points": [[home[0], home[1], p.altitude_m]]},
    }


def wpl_text(p: FlightPlan) -> str:
    """MAVLink's waypoint text file (``QGC WPL 110``): item 0 is home (absolute frame,
    current), then one ``MAV_CMD_NAV_WAYPOINT`` per waypoint at the altitude above home."""

    def line(i: int, current: int, frame: int, lat: float, lon: float, alt: float) -> str:
        fields = [i, current, frame, MAV_CMD_NAV_WAYPOINT, 0, 0, 0, 0,
                  f"{lat:.{DIGITS}f}", f"{lon:.{DIGITS}f}", f"{alt:.6f}", 1]  # fmt: skip
        return "\t".join(str(f) for f in fields)

    lines = ["QGC WPL 110", line(0, 1, MAV_FRAME_GLOBAL, p.home[1], p.home[0], 0.0)]
    for n, (lon, lat) in enumerate(zip(p.lon.tolist(), p.lat.tolist(), strict=True), start=1):
        lines.append(line(n, 0, MAV_FRAME_GLOBAL_RELATIVE_ALT, lat, lon, p.altitude_m))
    return "\n".join(lines) + "\n"


def _kml_coords(lon: Sequence[float], lat: Sequence[float], alt: float | Sequence[float]) -> str:
    alts = [alt] * len(lon) if isinstance(alt, float | int) else list(alt)
    return " ".join(f"{a:.{DIGITS}f},{b:.{DIGITS}f},{h:g}"
                    for a, b, h in zip(lon, lat, alts, strict=True))  # fmt: skip


def kml_text(p: FlightPlan) -> str:
    """KML 2.2: the path (LineString, altitude relative to the ground), the area and no-fly
    polygons (clamped to the ground) and the waypoints (Points)."""

    def polygon(name: str, ring: NDArray[np.float64], kind: str) -> str:
        coords = _kml_coords(ring[:, 0].tolist(), ring[:, 1].tolist(), 0.0)
        return (f"<Placemark><name>{escape(name)}</name><ExtendedData><Data name=\"kind\">"
                f"<value>{kind}</value></Data></ExtendedData><Polygon><outerBoundaryIs>"
                f"<LinearRing><coordinates>{coords}</coordinates></LinearRing>"
                "</outerBoundaryIs></Polygon></Placemark>")  # fmt: skip

    lon = [p.home[0], *p.lon.tolist()]
    lat = [p.home[1], *p.lat.tolist()]
    parts = [
        '<?xml version="1.0" encoding="UTF-8"?>',
        '<kml xmlns="http://www.opengis.net/kml/2.2"><Document>',
        f"<name>{escape(p.name)}</name>",
        "<Placemark><name>path</name><LineString><altitudeMode>relativeToGround</altitudeMode>"
        # home on the ground (0 m), as in the waypoint file, the plan and the GPX
        f"<coordinates>{_kml_coords(lon, lat, [0.0] + [p.altitude_m] * (len(lon) - 1))}"
        "</coordinates></LineString>"
        "</Placemark>",
    ]
    parts += [polygon("area", r, "area") for r in p.area]
    parts += [polygon(f"no-fly {i}", r, "no-fly") for i, r in enumerate(p.no_fly)]
    parts.append("<Folder><name>waypoints</name>")
    for n, (a, b) in enumerate(zip(lon, lat, strict=True)):
        name, alt = ("home", 0.0) if n == 0 else (f"{n}", p.altitude_m)
        parts.append(f"<Placemark><name>{name}</name><Point><altitudeMode>relativeToGround"
                     f"</altitudeMode><coordinates>{a:.{DIGITS}f},{b:.{DIGITS}f},{alt:g}"
                     "</coordinates></Point></Placemark>")  # fmt: skip
    parts.append("</Folder></Document></kml>")
    return "\n".join(parts) + "\n"


def gpx_text(p: FlightPlan) -> str:
    """GPX 1.1: the waypoints as ``wpt`` (home first) and the path as one track."""

    def pt(tag: str, lon: float, lat: float, ele: float, name: str | None) -> str:
        inner = f"<ele>{ele:g}</ele>" + (f"<name>{escape(name)}</name>" if name else "")
        return f'<{tag} lat="{lat:.{DIGITS}f}" lon="{lon:.{DIGITS}f}">{inner}</{tag}>'

    lon = [p.home[0], *p.lon.tolist()]
    lat = [p.home[1], *p.lat.tolist()]
    desc = "ele: altitude above home (m), not above the geoid"
    parts = [
        '<?xml version="1.0" encoding="UTF-8"?>',
        f'<gpx version="1.1" creator={quoteattr("possearch " + __version__)} '
        'xmlns="http://www.topografix.com/GPX/1/1">',
        f"<metadata><name>{escape(p.name)}</name><desc>{desc}</desc></metadata>",
    ]
    for n, (a, b) in enumerate(zip(lon, lat, strict=True)):
        parts.append(pt("wpt", a, b, 0.0 if n == 0 else p.altitude_m, "home" if n == 0 else str(n)))
    parts.append(f"<trk><name>{escape(p.name)}</name><trkseg>")
    for n, (a, b) in enumerate(zip(lon, lat, strict=True)):
        parts.append(pt("trkpt", a, b, 0.0 if n == 0 else p.altitude_m, None))
    parts.append("</trkseg></trk></gpx>")
    return "\n".join(parts) + "\n"


def stem(drone: int, n_drones: int) -> str:
    """``mission`` for one drone, ``mission-<i>`` in a fleet."""
    return "mission" if n_drones == 1 else f"mission-{drone}"


def write_flight_plans(out: Path, plans: list[FlightPlan]) -> list[str]:
    """The four files of every drone's plan into ``out``; returns their names. A plan of
    more waypoints than a ground station can take (:data:`MAX_WAYPOINTS`, home included) is
    refused in one line before any file is written."""
    from possearch.config.schema import MAX_WAYPOINTS

    for i, p in enumerate(plans):
        n = int(np.size(p.lon)) + 1
        if n > MAX_WAYPOINTS:
            raise ConfigError(
                "plan.max_chord_error_m", f"drone {i}'s plan has {n} waypoints, over the "
                f"{MAX_WAYPOINTS} a MAVLink mission holds", None,
                "a larger chord error or fewer steps",
            )  # fmt: skip
    written = []
    for i, p in enumerate(plans):
        base = stem(i, len(plans))
        texts = (json.dumps(qgc_plan(p), indent=2) + "\n", wpl_text(p), kml_text(p), gpx_text(p))
        for suffix, text in zip(SUFFIXES, texts, strict=True):
            atomic_write_text(out / f"{base}{suffix}", text)
            written.append(f"{base}{suffix}")
    return written
