"""Coordinated-turn motion and the action set (SPEC §5)."""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property

import numpy as np
from numpy.typing import NDArray


def coordinated_turn(
    x: NDArray[np.float64] | float,
    y: NDArray[np.float64] | float,
    theta: NDArray[np.float64] | float,
    speed: float,
    omega: NDArray[np.float64] | float,
    duration: NDArray[np.float64] | float,
) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
    """Pose after a turn at rate ``omega`` (rad/s) for ``duration`` (s) at ``speed`` (m/s).

    ``theta' = theta + omega T``, ``x' = x + (v/omega)(sin theta' - sin theta)``,
    ``y' = y - (v/omega)(cos theta' - cos theta)`` (SPEC §5), written in the equivalent
    form ``x' = x + v T cos(theta + omega T/2) sinc(omega T/2)`` (and ``sin`` for y), which
    is exact, has no division, and tends continuously to the straight line as omega -> 0.
    Broadcasts over arrays.
    """
    half = 0.5 * np.asarray(omega, dtype=np.float64) * duration
    chord = speed * np.asarray(duration, dtype=np.float64) * np.sinc(half / np.pi)
    mid = np.asarray(theta, dtype=np.float64) + half
    return (
        np.asarray(x, dtype=np.float64) + chord * np.cos(mid),
        np.asarray(y, dtype=np.float64) + chord * np.sin(mid),
        np.asarray(theta, dtype=np.float64) + 2.0 * half,
    )


@dataclass(frozen=True)
class ActionSet:
    """The Cartesian product of turn rates (rad/s) and durations (s), in SPEC §5 order.

    Action ``i`` is ``(turn_rates[i // n_d], durations[i % n_d])``: turn rates as listed,
    then durations as listed. That order is the tie-break order of the planner.

    ``scan_interval_s = 0`` means one scan at the end of each action (the default);
    otherwise a scan every ``scan_interval_s`` along the manoeuvre and always one at its end.
    """

    turn_rates: tuple[float, ...]
    durations: tuple[float, ...]
    scan_interval_s: float = 0.0

    @cached_property
    def omega(self) -> NDArray[np.float64]:
        """Turn rate of each action (rad/s), read-only."""
        w = np.repeat(np.asarray(self.turn_rates, dtype=np.float64), len(self.durations))
        w.flags.writeable = False
        return w

    @cached_property
    def duration(self) -> NDArray[np.float64]:
        """Duration of each action (s), read-only."""
        t = np.tile(np.asarray(self.durations, dtype=np.float64), len(self.turn_rates))
        t.flags.writeable = False
        return t

    def __len__(self) -> int:
        return len(self.turn_rates) * len(self.durations)

    def scan_times(self, duration: float) -> NDArray[np.float64]:
        """Times (s from the start of the action) of its scans; the last is ``duration``."""
        if self.scan_interval_s <= 0.0:
            return np.array([duration])
        n = int(np.floor(duration / self.scan_interval_s + 1e-9))
        t = np.arange(1, n + 1, dtype=np.float64) * self.scan_interval_s
        t = t[t < duration - 1e-9]
        return np.append(t, duration)

    def scan_poses(
        self, x: float, y: float, theta: float, speed: float
    ) -> list[tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]]:
        """Scan poses of every action: one ``(xs, ys, thetas)`` per action, last = end pose."""
        out = []
        for om, du in zip(self.omega, self.duration, strict=True):
            t = self.scan_times(float(du))
            out.append(coordinated_turn(x, y, theta, speed, om, t))
        return out

    def end_poses(
        self, x: float, y: float, theta: float, speed: float
    ) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
        """End pose of every action, arrays of shape ``(len(self),)``.

        The same operations as :func:`coordinated_turn`, with the pose-independent half
        angle and chord of each action computed once per speed. The last pose's answer is
        kept: a step asks for it three times (the planner, the simulator's scan poses, the
        stepper's move); callers must not write into the arrays.
        """
        key = (x, y, theta, speed)
        last = self.__dict__.get("_last_end")
        if last is not None and last[0] == key:
            return last[1]  # type: ignore[no-any-return]
        half, chord = self.turn_constants(float(speed))
        mid = theta + half
        out = (x + chord * np.cos(mid), y + chord * np.sin(mid), theta + 2.0 * half)
        self.__dict__["_last_end"] = (key, out)
        return out

    def orbit_radii(self, speed: float) -> tuple[float, float]:
        """Radii of the tightest left and right turns, ``v / |omega|`` (inf without one)."""
        left = max((w for w in self.turn_rates if w > 0), default=0.0)
        right = -min((w for w in self.turn_rates if w < 0), default=0.0)
        return (speed / left if left > 0 else np.inf, speed / right if right > 0 else np.inf)

    def turn_constants(self, speed: float) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """Each action's half turn angle ``omega T / 2`` and chord ``v T sinc(omega T / 2)``."""
        cache = self.__dict__.setdefault("_constants", {})
        if speed not in cache:
            half = 0.5 * self.omega * self.duration
            cache[speed] = (half, speed * self.duration * np.sinc(half / np.pi))
        return cache[speed]
