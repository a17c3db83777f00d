"""A straightforward NumPy implementation of one search mission: the baseline of issue 6.

It recomputes over the whole map for every candidate action (a copy of the maps, the
distances of every cell, the hypothesised update of every cell in range, the information
of every cell), and recomputes estimates and OSPA from the whole map at every step. It
shares only the simulator (targets, scans, random streams) and the scenario with
possearch, so that for a fixed seed it must fly the same mission: it doubles as a test
oracle for the fast code (tests/test_naive_oracle.py).
"""

from __future__ import annotations

import math

import numpy as np
from scipy.optimize import linear_sum_assignment
from scipy.special import ndtr

from possearch.config.scenario import Scenario
from possearch.methods import tau_for
from possearch.mission import place_targets, start_pose
from possearch.reference.sensor import simulate_scan
from possearch.seeding import streams
from possearch.world.build import world  # noqa: E402


def _pd(sc: Scenario, which: str, r: np.ndarray) -> np.ndarray:
    def g(c):
        return ndtr((c.mu_m - r) / c.sigma_m)

    a, b = g(sc.sensor.pd_a), g(sc.sensor.pd_b)
    return {
        "true": g(sc.sensor.pd_true),
        "lo": np.minimum(a, b),
        "hi": np.maximum(a, b),
        "mid": 0.5 * (np.minimum(a, b) + np.maximum(a, b)),
    }[which]


def _h(p):
    with np.errstate(divide="ignore", invalid="ignore"):
        t = -(p * np.log2(p) + (1 - p) * np.log2(1 - p))
    return np.nan_to_num(t, nan=0.0)


class NaiveMission:
    def __init__(self, sc: Scenario, method: str):
        self.sc = sc
        self.method = method
        g = world(sc).grid
        self.centres = g.centres
        self.n = g.n_cells
        self.F = sc.sensor.false_alarm
        self.combined = sc.sensor.detection_model == "combined"
        if method == "possibilistic":
            self.pi1 = np.ones(self.n)
            self.pi0 = np.ones(self.n)
        else:
            self.P = np.full(self.n, 0.5)
            self.which = method.split("-", 1)[1]

    # whole-map helpers -------------------------------------------------------------
    def _ranges(self, x, y):
        return np.sqrt((self.centres[:, 0] - x) ** 2 + (self.centres[:, 1] - y) ** 2)

    def _info(self, state):
        if self.method == "possibilistic":
            pi1, pi0 = state
            return 1 - np.mean(np.abs(pi1 - pi0))
        return np.mean(_h(state))

    def _cell(self, d):
        return d + self.F * (1 - d) if self.combined else d

    def _updated(self, state, r, report, inside):
        F = self.F
        if self.method == "possibilistic":
            pi1, pi0 = state
            lo = self._cell(_pd(self.sc, "lo", r))
            hi = self._cell(_pd(self.sc, "hi", r))
            m = np.maximum(1 - lo, hi)
            d1, d0 = hi / m, (1 - lo) / m
            f1, f0 = F / max(1 - F, F), (1 - F) / max(1 - F, F)
            a1 = np.where(report, d1, d0) * pi1
            a0 = np.where(report, f1, f0) * pi0
            mm = np.maximum(a1, a0)
            ok = inside & (mm > 0)
            safe = np.where(ok, mm, 1.0)
            return (np.where(ok, a1 / safe, pi1), np.where(ok, a0 / safe, pi0))
        p = state
        d = self._cell(_pd(self.sc, self.which, r))
        num = np.where(report, d * p, (1 - d) * p)
        den = num + np.where(report, F * (1 - p), (1 - F) * (1 - p))
        ok = inside & (den > 0)
        return np.where(ok, num / np.where(ok, den, 1.0), p)

    def _expected_info(self, state, r, inside):
        if self.method == "possibilistic":
            rep = inside & ((state[0] - state[1]) > self.sc.search.zeta)
            return self._info(self._updated(state, r, rep, inside))
        if self.sc.search.bayes_reward == "single":
            rep = inside & (state > self.sc.search.zeta)
            return self._info(self._updated(state, r, rep, inside))
        p = state
        d = self._cell(_pd(self.sc, self.which, r))
        q = d * p + self.F * (1 - p)
        yes = self._updated(p, r, np.ones(self.n, bool), inside)
        no = self._updated(p, r, np.zeros(self.n, bool), inside)
        e = np.where(inside, q * _h(yes) + (1 - q) * _h(no), _h(p))
        return float(np.mean(e))

    # the mission ------------------------------------------------------------------
    def run(self, seed: int, run: int = 0, steps: int | None = None) -> dict[str, list]:
        sc = self.sc
        g = world(sc).grid
        s = streams(seed, run, self.method)
        rt, rs, rj = s.targets, s.sensing, s.jitter
        targets = place_targets(rt, sc)
        pose = start_pose(sc, rj)
        x, y, th = pose.x, pose.y, pose.theta
        v = sc.drone.speed_mps
        R = sc.sensor.max_range_m
        rates = [math.radians(w) for w in sc.drone.turn_rates_deg_s]
        actions = [(w, t) for w in rates for t in sc.drone.durations_s]
        tcells = set(g.cell_of(targets[:, 0], targets[:, 1]).tolist())
        detected = np.zeros(len(targets), bool)
        out: dict[str, list] = {
            k: []
            for k in (
                "x_m",
                "y_m",
                "turn_rate_rad_s",
                "duration_s",
                "n_estimates",
                "true_positives",
                "information",
                "ospa_m",
            )
        }
        state = (self.pi1, self.pi0) if self.method == "possibilistic" else self.P
        for _ in range(steps or sc.search.max_steps):
            before = self._info(state)
            rewards, admissible, ends = [], [], []
            for w, t in actions:
                if w == 0.0:
                    ex, ey = x + v * t * math.cos(th), y + v * t * math.sin(th)
                else:
                    th1 = th + w * t
                    ex = x + v / w * (math.sin(th1) - math.sin(th))
                    ey = y - v / w * (math.cos(th1) - math.cos(th))
                ends.append((ex, ey, th + w * t))
                ok = 0 <= ex <= g.width_m and 0 <= ey <= g.height_m
                admissible.append(ok)
                r = self._ranges(ex, ey)
                rewards.append(before - self._expected_info(state, r, r <= R) if ok else -np.inf)
            rewards = np.array(rewards)
            if any(admissible):
                best = rewards.max()
                a = int(np.argmax(rewards >= best - 1e-9 * abs(best)))
            else:
                cx, cy = g.centre
                a = int(np.argmin([math.hypot(e[0] - cx, e[1] - cy) for e in ends]))
            x, y, th = ends[a]
            scan = simulate_scan(rs, g, x, y, targets, world(sc).truth)
            detected |= scan.detected
            r = self._ranges(x, y)
            report = np.zeros(self.n, bool)
            report[scan.report_cells] = True
            state = self._updated(state, r, report, r <= R)
            if self.method == "possibilistic":
                presence = state[0] - state[1]
            else:
                presence = state
            est = np.nonzero(presence > tau_for(sc, self.method))[0]
            out["turn_rate_rad_s"].append(actions[a][0])
            out["duration_s"].append(actions[a][1])
            out["x_m"].append(x)
            out["y_m"].append(y)
            out["n_estimates"].append(est.size)
            out["true_positives"].append(len(set(est.tolist()) & tcells))
            out["information"].append(self._info(state))
            out["ospa_m"].append(_ospa(self.centres[est], targets, sc.ospa.cutoff_m, sc.ospa.order))
        return out


def _ospa(x, y, c, p):
    m, n = len(x), len(y)
    if m == 0 and n == 0:
        return 0.0
    if m == 0 or n == 0:
        return c
    d = np.minimum(c, np.linalg.norm(x[:, None, :] - y[None, :, :], axis=2)) ** p
    r, k = linear_sum_assignment(d)
    return float(((d[r, k].sum() + c**p * abs(m - n)) / max(m, n)) ** (1 / p))


def naive_mission(sc: Scenario, method: str, seed: int, run: int = 0, steps: int | None = None):
    return NaiveMission(sc, method).run(seed, run, steps)
