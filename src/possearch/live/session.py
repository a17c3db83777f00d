"""A mission driven from outside (SPEC §11.4): the live protocol's messages applied to the
one stepper, :class:`~possearch.mission.stepper.Mission`.

:class:`LiveMission` holds no science: a ``scan`` becomes one :meth:`Mission.observe` with
the sensing area of the told pose and the cells of the told reports (§2.3), a ``plan`` one
:meth:`Mission.plan`. What it adds is the bookkeeping that turns a stream of events into the
stepper's decision steps, so that ``steps.csv`` reads as a batch run's:

- a drone's ``plan`` opens its action; the action's row is recorded when its last scan
  arrives (the action's scan count, SPEC §5), or when the drone plans again before that;
- decision step k ends when every drone has its row in it (a drone home holds, §11.3), or
  when a drone that already has a row in step k asks for another plan (the others then get
  a row where they are, with no action);
- the fleet's columns (estimates, information, OSPA, accounting) are taken when a step ends,
  as in the batch loop.

**Time** is per drone: each drone's ``t`` never goes back. The stepper's belief time is the
latest event (``predict`` never runs backwards, §11.1). SPEC §11.4 asks for one clock over
all messages; a fleet's sequential planning (§10.5) interleaves the drones' clocks (drone 1
plans at its own clock, earlier than the scan drone 0 made in the same step), so one global
order would refuse the batch run's own sequence. For static targets this is exact.

**Headings** come as ``heading_deg`` (SPEC §11.4) or ``heading_rad``; the simulator sends
radians, so that no degree conversion stands between it and the batch run's numbers.

**Reports** (§2.3): each is assigned to the active cell holding it; a report outside S or in
an inactive cell is dropped, one in S but outside the sensing area is kept as the simulator
keeps it (the update ignores it); both are counted in the reply. A report farther from the
drone than the sensor can explain (``max_range`` plus eight range-noise sigmas plus a cell
diagonal: a wrong frame or unit) is an error and the scan is not applied.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from possearch.config.schema import Scenario
from possearch.live.protocol import Message, ProtocolError
from possearch.methods import parse_method
from possearch.mission.stepper import Mission
from possearch.planning.base import Plan
from possearch.records import presence_layers
from possearch.seeding import streams
from possearch.world.build import world
from possearch.world.endurance import PHASES
from possearch.world.flight import action_points
from possearch.world.sensor import Scan, Simulator


@dataclass
class OpenAction:
    """A drone's planned action whose scans are still coming."""

    action: int
    evaluations: int
    poses: list[tuple[float, float, float]]  # the predicted scan poses, last = end pose
    received: int = 0
    n_reports: int = 0


@dataclass
class LiveMission:
    """The state of a live mission and the messages that change it.

    ``handle(message)`` applies one checked :class:`~possearch.live.protocol.Message` and
    returns its reply, or raises :class:`ProtocolError` having changed nothing.
    ``on_step`` is called after each decision step (the outputs).
    """

    scenario: Scenario
    method: str
    seed: int = 0
    on_step: Any = None
    mission: Mission = field(init=False)

    def __post_init__(self) -> None:
        self.method = parse_method(self.method).name
        w = world(self.scenario)
        self.world = w
        self.grid = w.grid
        self.sensing = Simulator(w.grid, w.truth)  # the sensing area only, never the truth
        s = self.scenario.sensor
        self.reach_m = (
            w.truth.max_range_m + 8.0 * s.sigma_range_m + math.hypot(w.grid.cell_m, w.grid.cell_m)
        )
        self.mission = self._new_mission(np.zeros((0, 2)))
        n = self.mission.n_drones
        self.last_t = [0.0] * n
        self.open: list[OpenAction | None] = [None] * n
        self.closed: set[int] = set()  # drones with a row in the step in progress
        self.in_step = False
        self.started = False  # a pose, scan or plan applied: the truth can no longer be told
        self.moved = [False] * n  # a drone told its pose: the first one is its start
        self.unplanned = [0] * n  # reports of scans made without a plan, for the next row
        self.scans = 0

    def _new_mission(self, targets: np.ndarray) -> Mission:
        return Mission(
            self.scenario,
            self.method,
            targets,
            None,
            None,
            planner_rng=streams(self.seed, 0, self.method).planner,
            stop_epsilon=0.0,
            on_step=self.on_step,
            # a particle belief draws its paths from run 0's belief stream (SPEC §12.3)
            belief_rng=streams(self.seed, 0, self.method).belief,
        )

    # -- what it answers ------------------------------------------------------------------------
    @property
    def n_drones(self) -> int:
        return self.mission.n_drones

    @property
    def done(self) -> bool:
        """Every decision step is flown (``search.max_steps``)."""
        m = self.mission
        return not self.in_step and m.k >= m.max_steps

    def handle(self, msg: Message) -> dict[str, Any]:
        """Apply ``msg``; its reply (without the id)."""
        if msg.type in ("pose", "scan", "plan") and msg.drone >= self.n_drones:
            raise ProtocolError(
                f"drone: no drone {msg.drone} (the mission has {self.n_drones}: "
                f"0..{self.n_drones - 1})"
            )
        if msg.type == "pose":
            return self._pose(msg)
        if msg.type == "scan":
            return self._scan(msg)
        if msg.type == "plan":
            return self._plan(msg.drone)
        if msg.type == "truth":
            return self._truth(msg)
        if msg.type == "state":
            return self.state()
        raise ProtocolError(f"type: {msg.type!r} is not a mission input")

    # -- positions ------------------------------------------------------------------------------
    def _local(self, frame: str, x: float, y: float) -> tuple[float, float]:
        if frame == "m":
            return x, y
        geo = self.world.placement
        if geo is None:
            raise ProtocolError("lon / lat: the area is not on the Earth; give x_m / y_m")
        lx, ly = geo.to_local([x], [y])
        return float(lx[0]), float(ly[0])

    def _pose_of(self, msg: Message, planned: tuple | None = None) -> tuple[float, float, float]:
        """The message's pose in metres, checked: inside S (or, outside, the pose the drone's
        open action predicts: the fallback of SPEC §5 may leave S) and not earlier than the
        drone's last time."""
        x, y = self._local(msg.frame, float(msg.x), float(msg.y))  # type: ignore[arg-type]
        g = self.grid
        if msg.frame != "m":  # within the rounding of 1e-7 degrees of the edge: on the edge
            x = _onto(x, g.width_m)
            y = _onto(y, g.height_m)
        on_plan = planned is not None and math.hypot(x - planned[0], y - planned[1]) <= 1.0
        if not on_plan and not bool(g.contains(np.array([x]), np.array([y]))[0]):
            raise ProtocolError(
                f"position ({x:.1f}, {y:.1f}) m: outside the area S "
                f"(0..{g.width_m:g} x 0..{g.height_m:g} m)"
            )
        if msg.t < self.last_t[msg.drone]:  # type: ignore[operator]
            raise ProtocolError(
                f"t: {msg.t!r} is earlier than drone {msg.drone}'s last time "
                f"{self.last_t[msg.drone]!r}"
            )
        return x, y, float(msg.heading)  # type: ignore[arg-type]

    def _move(self, d: int, t: float, x: float, y: float, th: float) -> None:
        """The drone is at ``(x, y, th)`` at ``t``; a pose told before the drone did anything
        else is its start."""
        m = self.mission
        m.poses[d] = (x, y, th)
        m.clock[d] = t
        self.last_t[d] = t
        if not self.moved[d]:
            m.starts[d] = (x, y, th)
            m.paths[d][0] = (x, y)
            self.moved[d] = True

    # -- the inputs -----------------------------------------------------------------------------
    def _truth(self, msg: Message) -> dict[str, Any]:
        if self.started:
            raise ProtocolError("truth: only before the first pose, scan or plan")
        targets = np.asarray(msg.targets, dtype=np.float64).reshape(-1, 2)
        if targets.size and not bool(self.grid.contains(targets[:, 0], targets[:, 1]).all()):
            raise ProtocolError("truth: a target outside the area S")
        self.mission = self._new_mission(targets)
        return {"type": "ok", "targets": int(targets.shape[0])}

    def _pose(self, msg: Message) -> dict[str, Any]:
        x, y, th = self._pose_of(msg)
        self.mission.predict(float(msg.t))  # type: ignore[arg-type]
        self._move(msg.drone, float(msg.t), x, y, th)  # type: ignore[arg-type]
        self.started = True
        return {"type": "ok"}

    def _scan(self, msg: Message) -> dict[str, Any]:
        if self.done:
            m = self.mission
            raise ProtocolError(
                f"scan: the mission is over (its {m.max_steps} steps are flown; raise "
                "search.max_steps for a longer one)"
            )
        d = msg.drone
        op = self.open[d]
        planned = op.poses[op.received] if op is not None and op.received < len(op.poses) else None
        x, y, th = self._pose_of(msg, planned)
        t = float(msg.t)  # type: ignore[arg-type]
        reports = np.asarray(msg.reports, dtype=np.float64).reshape(-1, 2)
        if msg.frame == "lonlat" and reports.size:
            geo = self.world.placement
            if geo is None:
                raise ProtocolError("lon / lat: the area is not on the Earth; give x_m / y_m")
            rx, ry = geo.to_local(reports[:, 0], reports[:, 1])
            reports = np.column_stack([rx, ry])
        if reports.size:
            far = np.hypot(reports[:, 0] - x, reports[:, 1] - y) > self.reach_m
            if far.any():
                i = int(np.argmax(far))
                raise ProtocolError(
                    f"reports[{i}]: {math.hypot(reports[i, 0] - x, reports[i, 1] - y):.0f} m "
                    f"from the drone, beyond the sensor's reach ({self.reach_m:.0f} m; a wrong "
                    "frame or unit?)"
                )
        detected = None
        n_targets = self.mission.targets.shape[0]
        if msg.detected is not None:
            if not n_targets:
                raise ProtocolError("detected: no truth was told (a simulator's field)")
            if any(i >= n_targets for i in msg.detected):
                raise ProtocolError(f"detected: a target index >= {n_targets}")
            detected = np.zeros(n_targets, dtype=bool)
            detected[msg.detected] = True
        elif n_targets:
            detected = np.zeros(n_targets, dtype=bool)
        # -- checked: apply -------------------------------------------------------------------
        cells_all = self.grid.active_cell_of(reports[:, 0], reports[:, 1])
        kept = cells_all[cells_all >= 0]
        report_cells = np.unique(kept)
        fov_cells, fov_ranges = self.sensing.sensing_area(x, y)
        outside = int(np.count_nonzero(~np.isin(report_cells, fov_cells)))
        self.started = True
        if not self.in_step:
            self._begin()
        m = self.mission
        self.moved[d] = True
        scan = Scan(fov_cells, fov_ranges, report_cells, detected)  # type: ignore[arg-type]
        n = m.observe(d, t, x, y, scan)
        self._move(d, t, x, y, th)
        self.scans += 1
        reply = {
            "type": "ok",
            "step": m.k,
            "cells": int(fov_cells.size),
            "report_cells": int(report_cells.size),
            "dropped": int(cells_all.size - kept.size),
            "outside_sensing_area": outside,
        }
        if op is None:
            self.unplanned[d] += n
            return reply
        op.received += 1
        op.n_reports += n
        if op.received == len(op.poses):
            self._close(d)
            if len(self.closed) == self.n_drones:
                self._end()
        reply["step"] = m.k
        return reply

    def _plan(self, d: int) -> dict[str, Any]:
        if self.done:
            return self._done_reply(d, "the mission's last step is flown")
        m = self.mission
        self.started = True
        self.moved[d] = True
        if self.open[d] is not None:
            self._close(d)  # a new plan before the action's last scan: the row ends here
        if d in self.closed:
            self._end()
            if self.done:
                return self._done_reply(d, "the mission's last step is flown")
        if not self.in_step:
            self._begin()
        if m.at_home(d):
            m.hold(d)
            self.closed.add(d)
            why = (
                "home"
                if PHASES[m.phase[d]] == "home"
                else ("blocked: no action from its pose keeps clear of the no-fly zones")
            )
            reply = self._done_reply(d, why)
            if len(self.closed) == self.n_drones:
                self._end()
            return reply
        plan = m.plan(d)
        poses = m.scan_poses(d, plan)
        self.open[d] = OpenAction(plan.action, plan.evaluations, poses)
        return self._action_reply(d, plan, poses)

    # -- steps ----------------------------------------------------------------------------------
    def _begin(self) -> None:
        self.mission.begin_step()
        self.in_step = True
        self.closed = set()

    def _close(self, d: int) -> None:
        op = self.open[d]
        assert op is not None
        self.mission.record(d, op.action, op.evaluations, op.n_reports + self.unplanned[d])
        self.unplanned[d] = 0
        self.open[d] = None
        self.closed.add(d)

    def _end(self) -> None:
        m = self.mission
        for d in range(self.n_drones):
            if self.open[d] is not None:
                self._close(d)
            elif d not in self.closed:
                if m.at_home(d):
                    m.hold(d)
                else:
                    m.record(d, None, 0, self.unplanned[d])
                    self.unplanned[d] = 0
        m.end_step()
        self.in_step = False
        self.closed = set()

    # -- replies --------------------------------------------------------------------------------
    def _xy(self, x: float, y: float) -> dict[str, float]:
        out = {"x_m": x, "y_m": y}
        geo = self.world.placement
        if geo is not None:
            lon, lat = geo.to_lonlat([x], [y])
            out |= {"lon": float(lon[0]), "lat": float(lat[0])}
        return out

    def _done_reply(self, d: int, reason: str) -> dict[str, Any]:
        return {"type": "done", "drone": d, "reason": reason, "step": self.mission.k}

    def _action_reply(self, d: int, plan: Plan, poses: list) -> dict[str, Any]:
        m = self.mission
        a = plan.action
        om = float(m.actions.omega[a])
        du = float(m.actions.duration[a])
        x, y, th = m.poses[d].tolist()
        t0 = m.clock[d]
        pts, ths, times, scan = action_points(
            x,
            y,
            th,
            m.speed,
            om,
            du,
            m.actions.scan_times(du),
            self.scenario.plan.max_chord_error_m,
        )
        times_s = m.scan_times(d, a)
        ex, ey, eth = poses[-1]
        return {
            "type": "action",
            "drone": d,
            "step": m.k,
            "action": a,
            "turn_rate_deg_s": math.degrees(om),
            "duration_s": du,
            "evaluations": plan.evaluations,
            "phase": PHASES[m.phase[d]],
            "end": self._xy(ex, ey)
            | {"heading_deg": math.degrees(eth), "heading_rad": eth, "t": t0 + du},
            "scans": [
                self._xy(px, py) | {"heading_deg": math.degrees(pth), "heading_rad": pth, "t": st}
                for (px, py, pth), st in zip(poses, times_s, strict=True)
            ],
            "waypoints": [
                self._xy(float(p[0]), float(p[1])) | {"t": t0 + float(ts), "scan": bool(sc)}
                for p, ts, sc in zip(pts, times, scan, strict=True)
            ],
        }

    def state(self) -> dict[str, Any]:
        """The ``state`` reply: time, step, estimates with each layer, information, the
        probability of success interval, the scans counted, every drone's pose."""
        m = self.mission
        b = m.belief
        cells = np.flatnonzero(b.estimate_mask & self.grid.active)
        layers = presence_layers(b.maps())
        xy = self.grid.centres[cells]
        estimates = []
        for i, c in enumerate(cells.tolist()):
            e: dict[str, Any] = {"cell": c} | self._xy(float(xy[i, 0]), float(xy[i, 1]))
            for name, v in layers.items():
                e[name] = float(v[c])
            estimates.append(e)
        acc = m.accountant.row()
        return {
            "type": "state",
            "t": m.time,
            "step": m.k,
            "steps_done": m.k - (1 if self.in_step else 0),
            "done": self.done,
            "method": self.method,
            "information": b.information,
            "measure": "H" if "P" in layers else "G",
            "pos": acc[0] if m.targets.size else None,
            "pos_lo": acc[1],
            "pos_hi": acc[2],
            "scans": self.scans,
            "estimates": estimates,
            "ospa_m": m.tracker.ospa if m.targets.size else None,
            "drones": [
                self._xy(float(p[0]), float(p[1]))
                | {
                    "drone": i,
                    "heading_deg": math.degrees(float(p[2])),
                    "heading_rad": float(p[2]),
                    "t": m.clock[i],
                    "phase": PHASES[m.phase[i]],
                }
                for i, p in enumerate(m.poses)
            ],
        }


#: a lon / lat pose this close outside the rectangle (m) is taken as on its edge: MAVLink's
#: 1e-7 degrees are 1.1 cm, and a start on the edge comes back a hair outside
EDGE_TOLERANCE_M = 0.05


def _onto(v: float, hi: float) -> float:
    """``v`` moved onto ``[0, hi]`` when within :data:`EDGE_TOLERANCE_M` outside it."""
    if -EDGE_TOLERANCE_M <= v < 0.0:
        return 0.0
    if hi < v <= hi + EDGE_TOLERANCE_M:
        return hi
    return v
