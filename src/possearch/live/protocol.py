"""The live protocol's messages (SPEC §11.4): one JSON object per line, checked in full
before anything is applied.

:func:`parse` turns one line into a :class:`Message` or raises :class:`ProtocolError` with
the one-line reason the error reply carries. Nothing here knows the mission's state; the
checks that need it (a time earlier than the drone's last, a pose outside S, a report
beyond the sensor's reach) are :class:`possearch.live.session.LiveMission`'s.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass, field
from typing import Any

#: the longest line accepted, bytes (``--max-line-bytes``); a scan of every cell of a
#: 1 000 x 1 000 grid as reports is about 30 MB, a real detector's a few kB
MAX_LINE_BYTES = 1 << 20
#: the most reports one scan may carry
MAX_REPORTS = 100_000

#: the fields each message type takes (SPEC §11.4; ``truth`` and a scan's ``detected`` are
#: the simulator's scoring fields, ``upload`` the MAVLink bridge's)
FIELDS: dict[str, frozenset[str]] = {
    "pose": frozenset(
        {"type", "id", "t", "drone", "x_m", "y_m", "lon", "lat", "heading_deg", "heading_rad"}
    ),
    "scan": frozenset(
        {
            "type",
            "id",
            "t",
            "drone",
            "x_m",
            "y_m",
            "lon",
            "lat",
            "heading_deg",
            "heading_rad",
            "reports",
            "detected",
        }
    ),
    "plan": frozenset({"type", "id", "drone"}),
    "state": frozenset({"type", "id"}),
    "truth": frozenset({"type", "id", "targets"}),
    "end": frozenset({"type", "id"}),
    "upload": frozenset({"type", "id"}),
}

#: the inputs that change the mission's state: journaled, answered from the journal when
#: their id comes again
INPUTS = frozenset({"pose", "scan", "plan", "truth"})


class ProtocolError(Exception):
    """A line that cannot be applied; ``str()`` is the error reply's message."""

    def __init__(self, message: str, id: Any = None) -> None:
        super().__init__(" ".join(message.split()))
        self.id = id


@dataclass
class Message:
    """One checked message. ``frame`` is ``"m"`` (``x_m``, ``y_m``) or ``"lonlat"``; ``x``,
    ``y`` the position in that frame; ``reports`` pairs in the same frame."""

    type: str
    id: Any = None
    t: float | None = None
    drone: int = 0
    frame: str = "m"
    x: float | None = None
    y: float | None = None
    heading: float | None = None  # radians, counter-clockwise from east
    reports: list[tuple[float, float]] = field(default_factory=list)
    detected: list[int] | None = None
    targets: list[tuple[float, float]] = field(default_factory=list)


def _no_constant(name: str) -> None:
    raise ProtocolError(f"non-finite number {name} (JSON allows none)")


def _unique(pairs: list[tuple[str, Any]]) -> dict[str, Any]:
    out: dict[str, Any] = {}
    for k, v in pairs:
        if k in out:
            raise ProtocolError(f"field {k!r} given twice")
        out[k] = v
    return out


def _show(v: Any) -> str:
    text = json.dumps(v) if not isinstance(v, float) else repr(v)
    return text if len(text) <= 60 else text[:57] + "..."


def _number(obj: dict[str, Any], key: str, required: bool = True) -> float | None:
    if key not in obj:
        if required:
            raise ProtocolError(f"missing field {key!r}")
        return None
    v = obj[key]
    if isinstance(v, bool) or not isinstance(v, int | float):
        raise ProtocolError(f"{key}: not a number (got {_show(v)})")
    try:
        f = float(v)
    except OverflowError:
        raise ProtocolError(f"{key}: too large (got {_show(v)})") from None
    if not math.isfinite(f):
        raise ProtocolError(f"{key}: not finite (got {_show(v)})")
    return f


def _drone(obj: dict[str, Any]) -> int:
    v = obj.get("drone", 0)
    if isinstance(v, bool) or not isinstance(v, int) or v < 0:
        raise ProtocolError(f"drone: not a drone index >= 0 (got {_show(v)})")
    return int(v)


def _pairs(obj: dict[str, Any], key: str, limit: int) -> list[tuple[float, float]]:
    v = obj[key]
    if not isinstance(v, list):
        raise ProtocolError(f"{key}: not a list of [x, y] pairs (got {_show(v)})")
    if len(v) > limit:
        raise ProtocolError(f"{key}: {len(v)} entries, over the limit of {limit}")
    out = []
    for i, p in enumerate(v):
        if not isinstance(p, list) or len(p) != 2:
            raise ProtocolError(f"{key}[{i}]: not an [x, y] pair (got {_show(p)})")
        a = _number({f"{key}[{i}][0]": p[0]}, f"{key}[{i}][0]")
        b = _number({f"{key}[{i}][1]": p[1]}, f"{key}[{i}][1]")
        out.append((float(a), float(b)))  # type: ignore[arg-type]
    return out


def _position(obj: dict[str, Any], m: Message) -> None:
    metres = "x_m" in obj or "y_m" in obj
    geo = "lon" in obj or "lat" in obj
    if metres and geo:
        raise ProtocolError("a message uses one frame: x_m / y_m or lon / lat, not both")
    if geo:
        m.frame = "lonlat"
        m.x, m.y = _number(obj, "lon"), _number(obj, "lat")
        if not (-180.0 <= m.x <= 180.0 and -90.0 <= m.y <= 90.0):  # type: ignore[operator]
            raise ProtocolError(f"lon, lat: not a position on the Earth (got {m.x}, {m.y})")
    else:
        m.x, m.y = _number(obj, "x_m"), _number(obj, "y_m")
    if ("heading_deg" in obj) == ("heading_rad" in obj):
        raise ProtocolError("give the heading once: heading_deg (or heading_rad)")
    if "heading_deg" in obj:
        m.heading = math.radians(_number(obj, "heading_deg"))  # type: ignore[arg-type]
    else:  # exact for a program that works in radians (the simulator)
        m.heading = _number(obj, "heading_rad")


def parse(line: bytes | str, max_bytes: int = MAX_LINE_BYTES) -> Message:
    """One line as a :class:`Message`; :class:`ProtocolError` with the reason if it is
    not one (too long, not JSON, not an object, an unknown type or field, a missing or
    bad field, a non-finite number)."""
    if len(line) > max_bytes:
        raise ProtocolError(f"line of {len(line)} bytes, over the limit of {max_bytes}")
    if isinstance(line, bytes):
        try:
            text = line.decode("utf-8")
        except UnicodeDecodeError as exc:
            raise ProtocolError(f"not UTF-8 text (byte {exc.start})") from None
    else:
        text = line
    try:
        obj = json.loads(text, parse_constant=_no_constant, object_pairs_hook=_unique)
    except ProtocolError:
        raise
    except RecursionError:
        raise ProtocolError("not JSON (nested too deeply)") from None
    except ValueError as exc:
        raise ProtocolError(f"not JSON ({exc})") from None
    if not isinstance(obj, dict):
        raise ProtocolError(f"not a JSON object (got {_show(obj)})")
    mid = obj.get("id")
    if mid is not None and (isinstance(mid, bool) or not isinstance(mid, str | int)):
        raise ProtocolError(f"id: not a string or an integer (got {_show(mid)})")
    if isinstance(mid, str) and len(mid) > 200:
        raise ProtocolError(f"id: longer than 200 characters ({len(mid)})")
    try:
        return _message(obj, mid)
    except ProtocolError as exc:
        exc.id = mid
        raise


def _message(obj: dict[str, Any], mid: Any) -> Message:
    kind = obj.get("type")
    if not isinstance(kind, str) or kind not in FIELDS:
        known = ", ".join(sorted(FIELDS))
        raise ProtocolError(f"type: unknown message type (got {_show(kind)}; expected {known})")
    unknown = sorted(set(obj) - FIELDS[kind])
    if unknown:
        raise ProtocolError(f"{kind}: unknown field {unknown[0]!r}")
    m = Message(kind, mid)
    if kind in ("pose", "scan"):
        m.t = _number(obj, "t")
        if m.t < 0.0:  # type: ignore[operator]
            raise ProtocolError(f"t: before the mission's start (got {m.t})")
        m.drone = _drone(obj)
        _position(obj, m)
    if kind == "scan":
        if "reports" not in obj:
            raise ProtocolError("missing field 'reports' (an empty list: nothing seen)")
        m.reports = _pairs(obj, "reports", MAX_REPORTS)
        if "detected" in obj:
            d = obj["detected"]
            if not isinstance(d, list) or not all(
                isinstance(i, int) and not isinstance(i, bool) and i >= 0 for i in d
            ):
                raise ProtocolError(f"detected: not a list of target indices (got {_show(d)})")
            m.detected = [int(i) for i in d]
    if kind == "plan":
        m.drone = _drone(obj)
    if kind == "truth":
        if "targets" not in obj:
            raise ProtocolError("missing field 'targets'")
        m.targets = _pairs(obj, "targets", MAX_REPORTS)
    return m


def dumps(reply: dict[str, Any]) -> str:
    """A reply as one JSON line (no NaN: a NaN value is written as null)."""
    return json.dumps(_finite(reply), separators=(",", ":"), allow_nan=False) + "\n"


def _finite(v: Any) -> Any:
    if isinstance(v, float):
        return v if math.isfinite(v) else None
    if isinstance(v, dict):
        return {k: _finite(x) for k, x in v.items()}
    if isinstance(v, list | tuple):
        return [_finite(x) for x in v]
    return v
