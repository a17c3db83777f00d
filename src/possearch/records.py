"""What a mission and a run produce: step columns, poses, mission results, run records.

A leaf module: everyone may import it, it imports nothing of possearch.

Step records have one row per drone per decision step (SPEC §10.5). The per-drone columns
(pose, action, reports, planner cost) describe that drone; the fleet columns (estimates,
counts, information, OSPA) are computed once per step, after every drone has scanned, and
repeat in each drone's row of that step, so any one drone's rows carry the fleet's curve.
"""

from __future__ import annotations

import zlib
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

#: columns that describe one drone in one step
DRONE_COLUMNS: tuple[str, ...] = (
    "time_s",
    "x_m",
    "y_m",
    "heading_rad",
    "turn_rate_rad_s",
    "duration_s",
    "n_reports",
    "planner_evaluations",
)
#: columns computed once per step for the whole fleet (SPEC §6); ``elapsed_s`` is the
#: fleet's clock: the largest of the drones' flight times after the step
FLEET_COLUMNS: tuple[str, ...] = (
    "n_estimates",
    "true_positives",
    "false_positives",
    "targets_detected",
    "information",
    "ospa_m",
    "impossible",
    "elapsed_s",
    # search theory's accounting (SPEC §11.2; possearch.accounting.ACCOUNT_COLUMNS)
    "pos",
    "pos_lo",
    "pos_hi",
    "pos_assumed",
    "effort",
    "effort_available",
    "pos_bound",
    "efficiency",
)
#: per-step columns, in output order
STEP_COLUMNS: tuple[str, ...] = ("k", "drone", *DRONE_COLUMNS, *FLEET_COLUMNS)
INT_COLUMNS = frozenset(
    {
        "k",
        "drone",
        "n_reports",
        "planner_evaluations",
        "n_estimates",
        "true_positives",
        "false_positives",
        "targets_detected",
        "impossible",
    }
)


@dataclass(frozen=True)
class Pose:
    """A drone's position (metres) and heading (radians, counter-clockwise from east)."""

    x: float
    y: float
    theta: float


def presence_layers(maps: dict[str, NDArray[np.float64]]) -> dict[str, NDArray[np.float64]]:
    """The map layers a user reads and the exports hold: the threat map ``P`` (Bayes), or
    the necessity ``1 - Pi0`` and the possibility ``Pi1`` of presence (possibilistic)."""
    if "P" in maps:
        return {"P": maps["P"]}
    return {"necessity": 1.0 - maps["Pi0"], "possibility": maps["Pi1"]}


@dataclass
class MissionResult:
    """What one mission produced.

    ``columns`` maps each of :data:`STEP_COLUMNS` to an array with one entry per drone per
    step (rows ordered by step, then drone); ``starts`` is ``(n_drones, 3)``
    ``(x, y, heading)``; ``paths[i]`` is drone i's positions ``(n_points, 2)`` from its
    start through every scan pose.
    """

    method: str
    columns: dict[str, NDArray]
    targets: NDArray[np.float64]
    starts: NDArray[np.float64]
    belief: Any
    grid: Any
    paths: list[NDArray[np.float64]] = field(default_factory=list)
    #: per true target: the step of its first detection (0: never) and its clock time (NaN)
    detected_k: NDArray[np.int64] = field(default_factory=lambda: np.zeros(0, np.int64))
    detected_s: NDArray[np.float64] = field(default_factory=lambda: np.zeros(0))
    #: per row: the drone's phase (0 search, 1 return, 2 home; SPEC §11.3); per drone: the
    #: flight time at which it was home (None: not home, or no endurance)
    phase: NDArray[np.int64] = field(default_factory=lambda: np.zeros(0, np.int64))
    time_home_s: list[float | None] = field(default_factory=list)
    #: objects that drift (SPEC §12.6): each object's position at the start and at each
    #: step's time, ``(n_steps + 1, n_objects, 2)``; empty for static targets
    truth_track: NDArray[np.float64] = field(default_factory=lambda: np.zeros((0, 0, 2)))
    #: the step's time of each row of ``truth_track`` (s)
    truth_times: NDArray[np.float64] = field(default_factory=lambda: np.zeros(0))

    @property
    def n_drones(self) -> int:
        return int(self.starts.shape[0])

    @property
    def n_steps(self) -> int:
        return int(self.columns["k"].size) // max(1, self.n_drones)

    @property
    def start(self) -> Pose:
        """The first drone's start pose."""
        x, y, th = (float(v) for v in self.starts[0])
        return Pose(x, y, th)

    @property
    def path(self) -> NDArray[np.float64]:
        """The first drone's path."""
        return self.paths[0]

    def fleet(self, column: str) -> NDArray:
        """One value per step of a column (drone 0's rows; fleet columns are per step)."""
        return self.columns[column][self.columns["drone"] == 0]

    def final(self) -> dict[str, float | int]:
        """The last step's fleet values (and drone 0's own columns)."""
        if not self.n_steps:
            return {}
        last = np.nonzero(self.columns["drone"] == 0)[0][-1]
        return {c: _scalar(self.columns[c][last]) for c in STEP_COLUMNS}


def _scalar(v: object) -> float | int:
    return int(v) if isinstance(v, np.integer) else float(v)  # type: ignore[arg-type]


@dataclass
class RunRecord:
    """One finished mission, as an executor hands it back to the client."""

    method: str
    run: int
    seed: int
    starts: list[list[float]]
    targets: list[list[float]]
    columns: dict[str, list]
    point: int = 0  # the sweep point (0 in an experiment)
    #: per target: the step of its first detection (0: never)
    detected: list[int] = field(default_factory=list)
    #: geographic areas: the final map layers, float32 ``(layers, n_cells)``, zlib-compressed
    maps: bytes | None = None
    #: the final estimates: ``(cell, x_m, y_m, presence)`` per estimate cell, by cell
    estimates: list[tuple[int, float, float, float]] = field(default_factory=list)

    @property
    def n_rows(self) -> int:
        return len(self.columns["k"])

    @property
    def n_steps(self) -> int:
        return self.n_rows // max(1, len(self.starts))


@dataclass(frozen=True)
class Task:
    """The unit of work of an experiment or sweep: one (method, run) of one scenario (the
    sweep's point ``point``) and seed."""

    method: str
    run: int
    seed: int
    steps: int
    point: int = 0


@dataclass
class TaskFailure:
    """A task that failed deterministically (reported with its identity, not retried)."""

    method: str
    run: int
    seed: int
    message: str
    point: int = 0


def pack_layers(layers: dict[str, NDArray[np.float64]]) -> bytes:
    """Final map layers as stored with a run: float32 rows in layer order, zlib."""
    return zlib.compress(np.stack(list(layers.values())).astype("<f4").tobytes(), 6)


def unpack_layers(blob: bytes, n_cells: int) -> NDArray[np.float32]:
    return np.frombuffer(zlib.decompress(blob), dtype="<f4").reshape(-1, n_cells)


def record_from_result(
    res: MissionResult, run: int, seed: int, point: int = 0, maps: bool = False
) -> RunRecord:
    """The storable form of a mission result (``maps``: with its final layers)."""
    return RunRecord(
        method=res.method,
        run=run,
        seed=seed,
        starts=res.starts.tolist(),
        targets=res.targets.tolist(),
        columns={c: res.columns[c].tolist() for c in STEP_COLUMNS},
        point=point,
        detected=res.detected_k.tolist(),
        maps=pack_layers(presence_layers(res.belief.maps())) if maps else None,
        estimates=final_estimates(res),
    )


def estimate_cells(res: MissionResult) -> NDArray[np.int64]:
    """The cells of the final estimate set (SPEC §6: active cells whose presence exceeds
    tau), in cell order."""
    return np.flatnonzero(res.belief.estimate_mask & res.grid.active).astype(np.int64)


def final_estimates(res: MissionResult) -> list[tuple[int, float, float, float]]:
    """``(cell, x_m, y_m, presence)`` of each final estimate, in cell order."""
    cells = estimate_cells(res)
    xy = res.grid.centres[cells]
    presence = res.belief.presence_map()[cells]
    return [(int(c), float(x), float(y), float(v))
            for c, (x, y), v in zip(cells, xy, presence, strict=True)]  # fmt: skip
