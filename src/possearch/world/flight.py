"""Flyable paths: a drone's coordinated-turn arcs as waypoints an autopilot can fly (SPEC §11.3).

An autopilot flies straight legs between waypoints. Each action of SPEC §5 is an arc of a
circle of radius ``R = v / |omega|`` (a straight leg when ``omega = 0``); a chord spanning the
turn angle ``phi`` lies at most ``R (1 - cos(phi / 2))`` from its arc (the sagitta), so the
arc between two consecutive scan poses is cut into the fewest equal-time chords whose sagitta
is within ``max_chord_error_m``. The waypoints are every scan pose plus those intermediate
points; airspace tests (SPEC §11.3) apply to that polyline.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from possearch.world.motion import ActionSet, coordinated_turn

#: the most chords one arc may be cut into (a 1 mm tolerance on a 100 km orbit needs ~7 000)
MAX_CHORDS_PER_ARC = 100_000


def waypoints_bound(actions: ActionSet, speed: float, max_error_m: float, steps: int) -> int:
    """The most waypoints of one drone's plan over ``steps`` actions, home included: one
    more than ``steps`` times the most chords any action is cut into."""
    most = 0
    for om, du in zip(actions.omega.tolist(), actions.duration.tolist(), strict=True):
        t0, n = 0.0, 0
        for ts in actions.scan_times(du).tolist():
            n += chord_count(om, ts - t0, speed, max_error_m)
            t0 = ts
        most = max(most, n)
    return 1 + steps * most


def chord_count(omega: float, duration: float, speed: float, max_error_m: float) -> int:
    """The fewest equal-time chords of an arc whose sagitta is within ``max_error_m``.

    A chord of turn angle ``phi`` on a circle of radius ``R`` deviates from its arc by
    ``R (1 - cos(phi / 2))``; it is within ``e`` when ``phi <= 2 acos(1 - e / R)`` (any angle
    when ``e >= 2 R``: no point of the circle is further than ``2 R`` from a chord).
    """
    angle = abs(omega) * duration
    if angle == 0.0 or duration <= 0.0:
        return 1
    radius = speed / abs(omega)
    if max_error_m >= 2.0 * radius:
        return max(1, math.ceil(angle / (2.0 * math.pi) - 1e-12))  # a chord per full turn
    limit = 2.0 * math.acos(1.0 - max_error_m / radius)
    return min(MAX_CHORDS_PER_ARC, max(1, math.ceil(angle / limit - 1e-12)))


def sagitta(omega: float, chord_time: float, speed: float) -> float:
    """The largest distance between an arc of ``chord_time`` seconds and its chord (m)."""
    if omega == 0.0:
        return 0.0
    radius = speed / abs(omega)
    return radius * (1.0 - math.cos(min(abs(omega) * chord_time, 2.0 * math.pi) / 2.0))


@dataclass(frozen=True)
class FlyablePath:
    """One drone's waypoints: ``xy`` ``(n, 2)`` metres, ``heading`` (rad, counter-clockwise
    from east), ``time_s`` since the start, ``scan`` (True at a scan pose), ``step`` (the
    decision step flying to the point; 0 for the start)."""

    xy: NDArray[np.float64]
    heading: NDArray[np.float64]
    time_s: NDArray[np.float64]
    scan: NDArray[np.bool_]
    step: NDArray[np.int64]

    def __len__(self) -> int:
        return int(self.xy.shape[0])

    @property
    def length_m(self) -> float:
        """The polyline's length (a little shorter than the arcs it replaces)."""
        return float(np.hypot(*np.diff(self.xy, axis=0).T).sum()) if len(self) > 1 else 0.0


Points = tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64], NDArray[np.bool_]]


def action_points(
    x: float, y: float, theta: float, speed: float, omega: float, duration: float,
    scan_times: NDArray[np.float64], max_error_m: float,
) -> Points:  # fmt: skip
    """The waypoints of one action flown from ``(x, y, theta)``, the start pose excluded:
    ``(xy (n, 2), thetas, times, scan flags)``; the last is the end pose."""
    times: list[float] = []
    scan: list[bool] = []
    t0 = 0.0
    for ts in scan_times.tolist():
        n = chord_count(omega, ts - t0, speed, max_error_m)
        times += [t0 + (ts - t0) * i / n for i in range(1, n)]
        scan += [False] * (n - 1)
        times.append(ts)
        scan.append(True)
        t0 = ts
    t = np.asarray(times)
    xs, ys, ths = coordinated_turn(x, y, theta, speed, omega, t)
    return np.column_stack([xs, ys]), ths, t, np.asarray(scan)


def flyable_path(
    start: NDArray[np.float64] | tuple[float, float, float],
    turn_rates: NDArray[np.float64],
    durations: NDArray[np.float64],
    speed: float,
    actions: ActionSet,
    max_error_m: float,
    ends: NDArray[np.float64] | None = None,
) -> FlyablePath:
    """The flyable polyline of the actions ``(turn_rates[k], durations[k])`` flown in order
    from ``start`` ``(x, y, heading)``.

    ``ends`` (optional, ``(n_steps, 3)``): the end pose each step recorded; each arc then
    starts at the previous recorded pose, so the polyline's scan poses are the mission's
    own (no drift from re-integrating the arcs).
    """
    x, y, th = (float(v) for v in start)
    xy = [np.array([[x, y]])]
    head = [np.array([th])]
    time = [np.array([0.0])]
    scans = [np.array([False])]
    step = [np.array([0], dtype=np.int64)]
    clock = 0.0
    for k, (om, du) in enumerate(zip(np.asarray(turn_rates), np.asarray(durations), strict=True)):
        om, du = float(om), float(du)
        pts, ths, t, sc = action_points(x, y, th, speed, om, du, actions.scan_times(du),
                                        max_error_m)  # fmt: skip
        p = pts.copy()
        if ends is not None:  # the recorded end pose, exactly
            p[-1] = ends[k, :2]
            ths = ths.copy()
            ths[-1] = ends[k, 2]
        xy.append(p)
        head.append(ths)
        time.append(clock + t)
        scans.append(sc)
        step.append(np.full(p.shape[0], k + 1, dtype=np.int64))
        x, y, th = float(p[-1, 0]), float(p[-1, 1]), float(ths[-1])
        clock += du
    return FlyablePath(np.concatenate(xy), np.concatenate(head), np.concatenate(time),
                       np.concatenate(scans), np.concatenate(step))  # fmt: skip
