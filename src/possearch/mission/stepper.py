"""One search mission as an object you step: the one owner of a mission's state (SPEC §1, §10.5).

:class:`Mission` holds the belief, every drone's pose and clock, the estimate tracker, the
paths and the step records, and offers the cycle of SPEC §1 one event at a time::

    m = Mission(scenario, "possibilistic", targets)
    while not m.done:
        m.begin_step()
        for i in range(m.n_drones):
            plan = m.plan(i)                       # predict, then the planner on the belief
            scans = [simulator.scan(rng, x, y, targets) for x, y, _ in m.scan_poses(i, plan)]
            m.apply(i, plan, scans)                # predict, update, record, per scan
        m.end_step()                               # estimates, OSPA, the fleet's row

The batch loop (:func:`possearch.mission.batch.run_mission`), a live mission fed from
outside (SPEC §11.4) and a learning environment drive this same object; none of them holds
mission state of its own.

**Time.** A drone's clock is its flight time since the start (s). The belief's time is the
latest event applied; before every decision and every scan the stepper calls the belief's
``predict(t0, t1)`` (SPEC §11.1) from the belief's time to the event's, never backwards: in a
fleet, drone i plans at its own clock, which may be earlier than a scan a lower-indexed drone
already made this step (sequential planning, SPEC §10.5), and the belief then stays at the
later time. For static targets ``predict`` is the identity.

The cost of a step depends on the sensing area and the number of estimates, never on the
number of cells: the information measure, the estimate set and the true-positive count are
all kept incrementally.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from typing import Protocol

import numpy as np
from numpy.typing import NDArray

from possearch.accounting import Accountant
from possearch.accounting_drift import DriftAccountant
from possearch.belief.base import GridBelief
from possearch.config.schema import Scenario
from possearch.errors import ConfigError
from possearch.methods import Method, check_tau_keys, make_belief, make_planner, parse_method
from possearch.mission.tracker import EstimateTracker, MovingTracker
from possearch.planning.base import Plan, Planner, PlanView
from possearch.planning.homing import return_action
from possearch.records import INT_COLUMNS, STEP_COLUMNS, MissionResult
from possearch.world.build import admissibility, world
from possearch.world.drift import Ensemble
from possearch.world.endurance import BLOCKED, HOME, RETURN, SEARCH, Homing
from possearch.world.motion import coordinated_turn

#: called after each step with ``(k, belief, poses)`` (figures, animation, history)
OnStep = Callable[[int, GridBelief, NDArray[np.float64]], None]


class Observation(Protocol):
    """One scan as the stepper applies it (a simulated :class:`~possearch.world.sensor.Scan`
    or one built from a live report): the sensing area (sorted active cells, their slant
    ranges), the sorted cells that hold a report, and, when the truth is known, which true
    targets this scan detected (``None`` otherwise)."""

    @property
    def fov_cells(self) -> NDArray[np.int64]: ...
    @property
    def fov_ranges(self) -> NDArray[np.float64]: ...
    @property
    def report_cells(self) -> NDArray[np.int64]: ...
    @property
    def detected(self) -> NDArray[np.bool_] | None: ...


def apply_searched(w, beliefs: Sequence[GridBelief]) -> int:
    """Update each belief with the report-free scans of the searches already flown
    (:attr:`possearch.world.build.World.searched_scans`), in file order; the number of
    scans that saw at least one active cell."""
    scans = w.searched_scans
    if not scans.size:
        return 0
    g = w.grid
    nothing = np.zeros(0, dtype=np.int64)
    n = 0
    for x, y, alt, factor in scans.tolist():
        # a sensor scaled in range: its Pd at r is this one's at r / factor (geo.searched)
        b0 = beliefs[0]
        cells, ranges = g.disk(x, y, b0.max_range_m * factor, alt)
        if not cells.size:
            continue
        n += 1
        seen = ranges if factor == 1.0 else ranges / factor
        for b in beliefs:
            b.update_reports(cells, seen, nothing)
    return n


class Mission:
    """The state of one mission and the events that change it (see the module's docstring).

    Parameters
    ----------
    scenario : the validated scenario
    method : ``BELIEF[:PLANNER]``
    targets : ``(count, 2)`` true positions for scoring (true positives, OSPA, detections);
        an empty array when the truth is unknown (a live mission)
    starts : ``(n_drones, 3)`` start poses (default: the configured ones, no jitter)
    steps : the most decision steps (default ``search.max_steps``)
    planner : overrides the method's planner; ``planner_rng`` is its stream
    stop_epsilon : stop when a step's information gain is below it (SPEC §4.4); default
        ``search.stop_epsilon``; 0 turns the rule off
    on_step : called after each step with ``(k, belief, poses)``
    """

    def __init__(
        self,
        scenario: Scenario,
        method: str | Method,
        targets: NDArray[np.float64] | Ensemble | None = None,
        starts: NDArray[np.float64] | None = None,
        steps: int | None = None,
        planner: Planner | None = None,
        planner_rng: np.random.Generator | None = None,
        stop_epsilon: float | None = None,
        on_step: OnStep | None = None,
        belief_rng: np.random.Generator | None = None,
        exclude: NDArray[np.int64] | None = None,
    ) -> None:
        m = method if isinstance(method, Method) else parse_method(method)
        check_tau_keys(scenario)
        w = world(scenario)
        self.scenario = scenario
        self.method = m
        self.grid = w.grid
        self.actions = w.actions
        self.speed = scenario.drone.speed_mps
        self.airspace = w.airspace
        self.max_steps = steps if steps is not None else scenario.search.max_steps
        self.belief = make_belief(scenario, m)
        self.planner = planner or make_planner(scenario, m)
        self.planner_rng = planner_rng if planner_rng is not None else np.random.default_rng(0)
        poses = w.start_poses() if starts is None else starts
        self.poses = np.array(poses, dtype=np.float64).reshape(-1, 3)
        self.starts = self.poses.copy()
        n = self.n_drones
        # the truth: positions (static targets) or sample paths read at any time (SPEC §12.2)
        self.truth: Ensemble | None = targets if isinstance(targets, Ensemble) else None
        if self.truth is not None:
            self.targets = self.truth.at(0.0)
        else:
            self.targets = (
                np.zeros((0, 2)) if targets is None else np.asarray(targets, dtype=np.float64)
            )
        fleet = scenario.fleet
        drift = w.drift
        # a drifting object (SPEC §12): the paths must cover the mission's last scan
        self.horizon_s = self.max_steps * float(np.max(self.actions.duration))
        if drift is not None:
            drift.check_horizon(self.horizon_s)
            if w.searched_scans.size:
                raise ConfigError(
                    "prior.searched_file",
                    "earlier searches are not applied to "
                    "a drifting object (their times are not modelled)",
                    scenario.prior.searched_file,
                    "no searched_file with [drift]",
                )
            rng = belief_rng if belief_rng is not None else np.random.default_rng(0)
            self.belief.draw(rng, self.horizon_s, exclude)  # type: ignore[attr-defined]
        # independent coordination: each drone plans on a map of its own scans (SPEC §10.5)
        self.own = (
            [self._own_copy(i) if drift is not None else make_belief(scenario, m)
             for i in range(n)]
            if fleet.coordination == "independent" and n > 1
            else None
        )  # fmt: skip
        # the searches already flown: their report-free scans, before the mission (§11.3)
        self.searched = apply_searched(w, [self.belief, *(self.own or [])])
        self.stop_epsilon = scenario.search.stop_epsilon if stop_epsilon is None else stop_epsilon
        self.on_step = on_step
        self.tracker: EstimateTracker | MovingTracker
        if drift is not None:
            self.tracker = MovingTracker(self.grid, self.truth, self.belief,
                                         scenario.ospa.cutoff_m, scenario.ospa.order)  # fmt: skip
        else:
            self.tracker = EstimateTracker(
                self.grid, self.targets, scenario.ospa.cutoff_m, scenario.ospa.order
            )
            self.tracker.reset_from(self.belief.estimate_mask)
        self.detected = np.zeros(self.targets.shape[0], dtype=bool)
        # per target: the step (0: not yet) and clock time (NaN) of its first detection
        self.detected_k = np.zeros(self.targets.shape[0], dtype=np.int64)
        self.detected_s = np.full(self.targets.shape[0], np.nan)
        # search theory's accounting of the path, over every drone's scans (SPEC §11.2)
        self.accountant: Accountant | DriftAccountant
        if drift is not None:
            initial = self.belief.initial  # type: ignore[attr-defined]
            self.accountant = DriftAccountant.for_world(w, initial, self.belief.assumed_curve)
            self.accountant.last_steps = self.max_steps
            self.accountant.BOUND_EVERY = scenario.drift.bound_every  # type: ignore[union-attr]
        else:
            self.accountant = Accountant.for_world(w, self.belief.assumed_curve)
        # a moving truth's positions at the start and at each step's time (SPEC §12.6)
        self.truth_track: list[NDArray[np.float64]] = []
        self.truth_times: list[float] = []
        if self.truth is not None:
            self.truth_track.append(self.truth.at(0.0))
            self.truth_times.append(0.0)
        self.records: list[tuple] = []  # one tuple per drone per step, in STEP_COLUMNS order
        self.paths: list[list[tuple[float, float]]] = [
            [(float(x), float(y))] for x, y, _ in self.poses
        ]
        self.clock = [0.0] * n  # each drone's flight time, s
        self.time = 0.0  # the belief's time: the latest event applied, s
        self.k = 0  # the step in progress (or the last one finished)
        self.stopped = False
        self._rows: list[tuple] = []
        # the scan poses last asked for: (drone, action, pose) and the poses (a step asks
        # twice: the caller, for its scans, then apply)
        self._poses_memo: tuple[tuple, list[tuple[float, float, float]]] | None = None
        self._info_before = self.belief.information
        pl = scenario.planner
        self._reach = pl.reach_steps if admissibility(scenario) == "reachable" else 0
        # endurance and the return home (SPEC §11.3): each drone's phase, home and homing
        d = scenario.drone
        self.phase = [SEARCH] * n
        self.phase_records: list[int] = []  # the phase of each record row
        self._row_phases: list[int] = []
        self.time_home: list[float | None] = [None] * n
        self.endurance = d.endurance_s
        self.homing: list[Homing] | None = None
        if d.endurance_s is not None:
            home = w.home_xy
            self.homing = [
                Homing(self.grid, home if home is not None else (float(x), float(y)),
                       self.actions, self.speed, self.airspace)
                for x, y, _ in self.starts
            ]  # fmt: skip
            self.budget = float(d.endurance_s) - float(d.reserve_s)

    # -- the state ------------------------------------------------------------------------------
    def _own_copy(self, drone: int) -> GridBelief:
        """Drone ``drone``'s own particle belief (independent coordination): the fleet's
        ensemble, with a random stream of its own spawned from the fleet belief's."""
        b = self.belief.copy()
        b.rng = self.belief.rng.spawn(1)[0]  # type: ignore[attr-defined]
        return b

    @property
    def n_drones(self) -> int:
        return int(self.poses.shape[0])

    @property
    def done(self) -> bool:
        """The stopping rule fired or the last step is finished."""
        return self.stopped or (self.k >= self.max_steps and not self._rows)

    def predict(self, t: float) -> None:
        """Bring the belief (and the drones' own maps) to time ``t`` (SPEC §11.1); a time
        before the belief's leaves it where it is."""
        if t > self.time:
            changed = self.belief.predict(self.time, t)
            if changed is not None:  # estimates that moved, appeared or vanished
                self.tracker.apply(*changed)
            if self.own is not None:
                for b in self.own:
                    b.predict(self.time, t)
            self.time = t

    def truth_at(self, t: float) -> NDArray[np.float64]:
        """The true objects' positions at time ``t`` (static targets: where they are)."""
        return self.targets if self.truth is None else self.truth.at(t)

    def view(self, drone: int) -> PlanView:
        """What drone ``drone``'s planner sees now (read-only poses, the shared belief)."""
        view_poses = self.poses.copy()
        view_poses.setflags(write=False)
        s = self.scenario
        return PlanView(
            self.grid,
            view_poses,
            drone,
            self.speed,
            self.actions,
            self.belief if self.own is None else self.own[drone],
            s.search.tie_tolerance,
            s.fleet.min_separation_m,
            self._reach,
            self.airspace,
            None if self.homing is None else self.homing[drone].bound_s,
            math.inf if self.homing is None else self.budget - self.clock[drone],
            self.clock[drone],
        )

    # -- the events -----------------------------------------------------------------------------
    def at_home(self, drone: int) -> bool:
        """The drone takes no more actions (SPEC §11.3): it has flown home, or no action from
        its pose keeps clear of the no-fly zones (phase ``blocked``: it holds where it is and
        its mission stops, ``airspace_blocked`` in the summary; it never crosses a zone). Its
        rows go on to the last step as :meth:`hold` rows (no time passing), so that every run
        of an experiment has the same steps."""
        if self.phase[drone] in (SEARCH, RETURN) and self.airspace is not None:
            x, y, th = self.poses[drone].tolist()
            if not self.airspace.clear(x, y, th).any():
                self.phase[drone] = BLOCKED
        return self.phase[drone] in (HOME, BLOCKED)

    @property
    def airspace_blocked(self) -> bool:
        """Some drone was held because no action kept clear of the no-fly zones."""
        return BLOCKED in self.phase

    def begin_step(self) -> int:
        """Start decision step ``k + 1``; returns it."""
        self.k += 1
        self._rows = []
        self._row_phases = []
        self._info_before = self.belief.information
        return self.k

    def plan(self, drone: int) -> Plan:
        """Drone ``drone``'s planner on the belief as it is now (the planner's stream
        advances), after predicting to the drone's clock."""
        self.predict(self.clock[drone])
        plan = self.return_plan(drone)
        if plan is None:
            plan = self.planner.plan(self.view(drone), self.planner_rng)
        return self.clear_of_zones(drone, plan)

    def clear_of_zones(self, drone: int, plan: Plan) -> Plan:
        """The safety gate every action passes before it is flown (SPEC §11.3): an action
        whose flyable polyline meets a no-fly zone (grown by ``plan.max_chord_error_m``) is
        replaced by the clear action whose end pose is nearest the centre of S (nearest home
        on the way home); :meth:`at_home` holds a drone that has none. The planners keep to
        the zones already; this holds for every fallback and any planner from outside."""
        if self.airspace is None:
            return plan
        x, y, th = self.poses[drone].tolist()
        clear = self.airspace.clear(x, y, th)
        if clear[plan.action]:
            return plan
        if not clear.any():
            raise RuntimeError(f"drone {drone}: no action clear of the zones (see at_home)")
        ex, ey, _ = self.actions.end_poses(x, y, th, self.speed)
        if self.phase[drone] == RETURN and self.homing is not None:
            d = self.homing[drone].distance(ex, ey)
        else:
            cx, cy = self.grid.centre
            d = np.hypot(ex - cx, ey - cy)
        return Plan(int(np.argmin(np.where(clear, d, np.inf))), plan.evaluations)

    def return_plan(self, drone: int) -> Plan | None:
        """With endurance (SPEC §11.3): the return policy's action when drone ``drone`` is on
        its way home, or must turn home now (no search action leaves time to fly home; its
        phase becomes ``return``); None while it searches."""
        if self.homing is None:
            return None
        homing = self.homing[drone]
        x, y, th = self.poses[drone].tolist()
        if self.phase[drone] == SEARCH:
            ex, ey, _ = self.actions.end_poses(x, y, th, self.speed)
            left = self.budget - self.clock[drone]
            fits = self.actions.duration + homing.bound_s(ex, ey) <= left
            if self.airspace is not None:
                fits &= self.airspace.clear(x, y, th)
            if not fits.any():  # no search action leaves time to fly home: go home
                self.phase[drone] = RETURN
        if self.phase[drone] == RETURN:
            return Plan(return_action(homing, self.grid, x, y, th), 0)
        return None

    def scan_poses(self, drone: int, plan: Plan | int) -> list[tuple[float, float, float]]:
        """The poses ``(x, y, heading)`` at which the action's scans are made (SPEC §5)."""
        a = plan.action if isinstance(plan, Plan) else int(plan)
        x, y, th = self.poses[drone].tolist()
        key = (drone, a, x, y, th)
        memo = self._poses_memo
        if memo is not None and memo[0] == key:
            return list(memo[1])
        actions = self.actions
        if actions.scan_interval_s <= 0.0:
            ex, ey, eth = actions.end_poses(x, y, th, self.speed)
            poses = [(float(ex[a]), float(ey[a]), float(eth[a]))]
        else:
            duration = float(actions.duration[a])
            omega = float(actions.omega[a])
            sx, sy, sth = coordinated_turn(
                x, y, th, self.speed, omega, actions.scan_times(duration)
            )
            poses = [(float(px), float(py), float(pt))
                     for px, py, pt in zip(sx, sy, sth, strict=True)]  # fmt: skip
        self._poses_memo = (key, poses)
        return list(poses)

    def scan_times(self, drone: int, plan: Plan | int) -> list[float]:
        """The clock times (s) of the action's scans."""
        a = plan.action if isinstance(plan, Plan) else int(plan)
        duration = float(self.actions.duration[a])
        t0 = self.clock[drone]
        if self.actions.scan_interval_s <= 0.0:
            return [t0 + duration]
        return [t0 + float(t) for t in self.actions.scan_times(duration)]

    def apply(self, drone: int, plan: Plan | int, scans: Sequence[Observation]) -> None:
        """Fly the action of ``plan`` with drone ``drone``: each of its scans (one per pose of
        :meth:`scan_poses`, in order) updates the belief after a predict to its time; the
        drone ends at the last scan pose and its row of this step is recorded."""
        a = plan.action if isinstance(plan, Plan) else int(plan)
        evaluations = plan.evaluations if isinstance(plan, Plan) else 0
        poses = self.scan_poses(drone, a)
        if len(scans) != len(poses):
            raise ValueError(f"{len(scans)} scans for an action with {len(poses)} scan poses")
        times = self.scan_times(drone, a)
        n_reports = 0
        for (px, py, _), t, scan in zip(poses, times, scans, strict=True):
            n_reports += self.observe(drone, t, px, py, scan)
        end_x, end_y, end_th = poses[-1]
        self.poses[drone] = (end_x, end_y, end_th)
        self.clock[drone] += float(self.actions.duration[a])
        self.record(drone, a, evaluations, n_reports)

    def observe(self, drone: int, t: float, x: float, y: float, scan: Observation) -> int:
        """One scan of drone ``drone`` made at ``(x, y)`` at time ``t``: predict to ``t``,
        the first detections, the accounting, the belief's update and the estimates, the
        drone's own map (independent fleets), the path. The drone's pose and clock are the
        caller's (:meth:`apply` moves it along the action; a live mission to the pose it was
        told). Returns the number of cells that hold a report."""
        self.predict(t)
        if scan.detected is not None and self.detected.size and scan.detected.any():
            new = scan.detected & ~self.detected
            if new.any():
                self.detected_k[new] = self.k
                self.detected_s[new] = t
            self.detected |= scan.detected
        pose: tuple[float, float] | None = None
        if isinstance(self.accountant, DriftAccountant):
            self.accountant.scan(scan.fov_cells, scan.fov_ranges, x, y, t)
            pose = (x, y)
        else:
            self.accountant.scan(scan.fov_cells, scan.fov_ranges, x, y)
        # a belief of moving targets reads each particle's own range from the pose
        extra = (pose,) if pose is not None else ()
        flipped, now = self.belief.update_reports(
            scan.fov_cells, scan.fov_ranges, scan.report_cells, *extra
        )
        self.tracker.apply(flipped, now)
        if self.own is not None:
            self.own[drone].update_reports(
                scan.fov_cells, scan.fov_ranges, scan.report_cells, *extra
            )
        self.paths[drone].append((x, y))
        return int(scan.report_cells.size)

    def record(self, drone: int, action: int | None, evaluations: int, n_reports: int) -> None:
        """The row of drone ``drone`` in this step, at its pose and clock now: the action
        it flew (``None``: none, a live drone that scanned without a plan), how many
        candidates its planner scored, the reports of its scans. A drone on its way home
        is home once it ends within one turn radius of it (SPEC §11.3)."""
        end_x, end_y, end_th = self.poses[drone].tolist()
        heading = (end_th + math.pi) % (2.0 * math.pi) - math.pi
        omega = 0.0 if action is None else float(self.actions.omega[action])
        duration = 0.0 if action is None else float(self.actions.duration[action])
        row = (self.k, drone, self.clock[drone], end_x, end_y, heading, omega, duration,
               n_reports, evaluations)  # fmt: skip
        self._rows.append(row)
        self._row_phases.append(self.phase[drone])
        if self.phase[drone] == RETURN and self.homing is not None:
            if self.homing[drone].arrived(end_x, end_y):
                self.phase[drone] = HOME
                self.time_home[drone] = self.clock[drone]

    def hold(self, drone: int) -> None:
        """A step of a drone that is home already (or held by the zones): its row repeats
        its pose, no action."""
        x, y, th = self.poses[drone].tolist()
        heading = (th + math.pi) % (2.0 * math.pi) - math.pi
        self._rows.append((self.k, drone, self.clock[drone], x, y, heading, 0.0, 0.0, 0, 0))
        self._row_phases.append(self.phase[drone])

    def end_step(self) -> bool:
        """Finish the step: the fleet's estimates, counts, information, OSPA and the
        accounting of SPEC §11.2, once after
        every drone (SPEC §10.5); ``on_step``; the stopping rule. Returns whether the
        mission is over."""
        t = self.tracker
        if isinstance(t, MovingTracker):
            t.at(self.time)
        if self.truth is not None:
            self.truth_track.append(self.truth.at(self.time))
            self.truth_times.append(self.time)
        n_est = len(t.cells)
        fleet_row = (
            n_est,
            t.tp,
            n_est - t.tp,
            int(np.count_nonzero(self.detected)),
            self.belief.information,
            t.ospa,
            self.belief.impossible,
            max(self.clock),
            *self.accountant.row(),
        )
        # in drone order (a live mission may record them in another; the batch loop does not)
        order = sorted(range(len(self._rows)), key=lambda i: self._rows[i][1])
        self.records.extend(self._rows[i] + fleet_row for i in order)
        self.phase_records.extend(self._row_phases[i] for i in order)
        self._rows = []
        self._row_phases = []
        if self.on_step is not None:
            self.on_step(self.k, self.belief, self.poses.copy())
        eps = self.stop_epsilon
        if eps > 0 and self._info_before - self.belief.information < eps:
            self.stopped = True
        return self.done

    # -- what it produced -----------------------------------------------------------------------
    def result(self) -> MissionResult:
        """The mission so far as a :class:`~possearch.records.MissionResult`."""
        records = self.records
        by_column = list(zip(*records, strict=True)) if records else [()] * len(STEP_COLUMNS)
        columns = {
            c: np.asarray(v, dtype=np.int64 if c in INT_COLUMNS else np.float64)
            for c, v in zip(STEP_COLUMNS, by_column, strict=True)
        }
        return MissionResult(self.method.name, columns, self.targets, self.starts, self.belief,
                             self.grid, [np.asarray(p) for p in self.paths],
                             self.detected_k.copy(), self.detected_s.copy(),
                             np.asarray(self.phase_records, dtype=np.int64),
                             list(self.time_home), self._track(),
                             np.asarray(self.truth_times))  # fmt: skip

    def _track(self) -> NDArray[np.float64]:
        if not self.truth_track:
            return np.zeros((0, 0, 2))
        return np.stack(self.truth_track)
