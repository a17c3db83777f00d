"""Issue 35's speed figures for objects that drift, measured side by side in one process.

    python benchmarks/drift.py [--repeats 5] [--particles 1000 5000 20000 100000]

- **decision**: one greedy decision of ``bayes-drift`` (5 000 particles, the drift-piw preset,
  the belief read at each action's scan time) against one of ``possibilistic`` on the paper
  grid (the paper preset), as the median of ``--repeats`` x 20 decisions each, alternated
  (the same view again: the ensemble's reads are kept); and **in missions**: the planner's
  mean time per decision over whole missions of each (seeds 1-5; each decision reads the
  ensemble at its scan times as a mission does), alternated; goal: at most 2x;
- **issue 36**: a greedy ``possibilistic-drift`` decision (a bank of 9 members of 5 000
  particles, the box of the drift-robust study) against a ``bayes-drift`` one (5 000), the
  drone on the ensemble's mean at the start, and over whole missions of both on the box;
  goal: at most 3x; and Brown's bound for 5 000 particles x 200 periods (goal: <= 1 s);
- **scaling**: a bayes-drift decision and a scan's update for 1 000 to 100 000 particles
  (linear in the particles is the goal): time per particle;
- **set-up**: drawing 5 000 sample paths of the built-in model, and reading the committed
  OpenDrift file (2 000 trajectories x 21 times; the first read includes netCDF4's import);
  goal: under 0.5 s for 5 000 particles;
- **memory**: the arrays a 100 000-particle mission holds (the paths, the weights, the
  positions and cells at the belief's time, the initial ensemble kept for the accounting),
  counted from the arrays themselves, and the peak resident size of a 200-step mission.
"""

from __future__ import annotations

import argparse
import resource
import statistics
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT / "src"))


def view_of(m, drone=0):
    return m.view(drone)


def decision_time(sc, method: str, n: int, near: bool = False) -> float:
    """One decision's time; ``near``: the drone put on the ensemble's weighted mean (a
    decision while searching, not in transit)."""
    from possearch.mission.stepper import Mission

    m = Mission(sc, method, None)
    if near:
        x, y = m.belief.weighted_mean(0.0)
        m.poses[0, :2] = (x, y)
    m.begin_step()
    view = m.view(0)
    planner = m.planner
    rng = np.random.default_rng(0)
    planner.plan(view, rng)  # compiled and warm
    t0 = time.perf_counter()
    for _ in range(n):
        planner.plan(view, rng)
    return (time.perf_counter() - t0) / n


def in_missions(sc, method: str, seeds=range(1, 6)) -> float:
    """The planner's mean time per decision over whole missions (the method's planner class
    timed around its ``plan``)."""
    from possearch.mission.batch import fly
    from possearch.mission.stepper import Mission

    fly(sc, method, 0, 0, 20)  # compiled and warm
    cls = type(Mission(sc, method, None).planner)
    orig = cls.plan
    spent: list[float] = []

    def plan(self, view, rng):
        t = time.perf_counter()
        out = orig(self, view, rng)
        spent.append(time.perf_counter() - t)
        return out

    cls.plan = plan  # type: ignore[method-assign]
    try:
        for s in seeds:
            fly(sc, method, s, 0)
    finally:
        cls.plan = orig  # type: ignore[method-assign]
    return statistics.mean(spent)


def with_particles(sc, n: int):
    from possearch.config.scenario import from_dict

    d = sc.to_dict()
    d["drift"]["particles"] = n
    return from_dict(d)


def bound_time(sc) -> None:
    """One solve of the moving-object bound over a 200-step mission's scans (5 000 particles)
    from cold (the kernel warm): the default sweeps, and 40."""
    from possearch.accounting_drift import DriftAccountant, brown_bound
    from possearch.mission.batch import fly

    seen = {}
    original = DriftAccountant.row

    def row(self):
        seen["acc"] = self
        return original(self)

    DriftAccountant.row = row  # type: ignore[method-assign]
    try:
        from possearch.config.scenario import from_dict

        d = sc.to_dict()
        d["drift"]["bound_every"] = 0
        fly(from_dict(d), "bayes-drift", 1, 0)
    finally:
        DriftAccountant.row = original  # type: ignore[method-assign]
    mb = seen["acc"].moving
    cells, z = np.stack(mb.cells), np.asarray(mb.z)
    brown_bound(cells[:2, :10], mb.p[:10], z[:2], np.zeros((2, 10)), seen["acc"].grid.n_cells,
                1, 0.0)  # compiled (or loaded) before the clock starts  # fmt: skip
    for passes in (mb.PASSES, 40):
        f = np.zeros(cells.shape)
        t0 = time.perf_counter()
        value, upper = brown_bound(cells, mb.p, z, f, seen["acc"].grid.n_cells, passes, 0.0)
        dt = time.perf_counter() - t0
        print(f"bound: {cells.shape[1]} particles x {cells.shape[0]} periods, {passes} sweeps: "
              f"{dt:.3f} s (goal <= 1 s); value {value:.4f}, bound {upper:.4f} (gap "
              f"{(upper - value) / upper:.2%})")  # fmt: skip


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--particles", type=int, nargs="+", default=[1000, 5000, 20_000, 100_000])
    args = ap.parse_args()
    from possearch.config.load import load_config

    paper = load_config("paper")
    drift = load_config("drift-piw")
    # -- decision, alternated
    a, c, b = [], [], []
    for _ in range(args.repeats):
        a.append(decision_time(drift, "bayes-drift", 20, near=True))
        c.append(decision_time(drift, "bayes-drift", 20))
        b.append(decision_time(paper, "possibilistic", 20))
    da, dc, db = statistics.median(a), statistics.median(c), statistics.median(b)
    print(f"decision: bayes-drift (5000 particles) {da * 1e3:.3f} ms searching, {dc * 1e3:.3f} "
          f"ms in transit; possibilistic (paper) {db * 1e3:.3f} ms: ratios {da / db:.2f} and "
          f"{dc / db:.2f} (goal <= 2)")  # fmt: skip
    ma, mb = [], []
    for _ in range(max(1, args.repeats // 2)):
        ma.append(in_missions(drift, "bayes-drift"))
        mb.append(in_missions(paper, "possibilistic"))
    da, db = statistics.median(ma), statistics.median(mb)
    print(f"decision in missions (mean over 5 whole missions each): bayes-drift "
          f"{da * 1e3:.3f} ms, possibilistic (paper) {db * 1e3:.3f} ms: ratio {da / db:.2f} "
          "(goal <= 2)")  # fmt: skip
    # -- issue 36: possibilistic-drift with a bank of 9 members of 5 000 particles
    from possearch.config.load import load_config as _lc

    box = ["drift.current_lo_ms=[0.09,-0.06]", "drift.current_hi_ms=[0.41,0.26]",
           "drift.downwind_slope_lo=-1.74", "drift.downwind_slope_hi=3.66"]  # fmt: skip
    boxed = _lc("drift-piw", None, box)
    p_, q_ = [], []
    for _ in range(args.repeats):
        p_.append(decision_time(boxed, "possibilistic-drift", 10, near=True))
        q_.append(decision_time(drift, "bayes-drift", 10, near=True))
    dp, dq = statistics.median(p_), statistics.median(q_)
    print(f"decision: possibilistic-drift (9 x 5000) {dp * 1e3:.3f} ms, bayes-drift (5000) "
          f"{dq * 1e3:.3f} ms, searching: ratio {dp / dq:.2f} (goal <= 3)")  # fmt: skip
    p_, q_ = [], []
    for _ in range(max(1, args.repeats // 2)):
        p_.append(in_missions(boxed, "possibilistic-drift", range(1, 3)))
        q_.append(in_missions(boxed, "bayes-drift", range(1, 3)))
    dp, dq = statistics.median(p_), statistics.median(q_)
    print(f"decision in missions (the box; seeds 1-2): possibilistic-drift {dp * 1e3:.3f} ms, "
          f"bayes-drift {dq * 1e3:.3f} ms: ratio {dp / dq:.2f} (goal <= 3)")  # fmt: skip
    bound_time(drift)
    # -- scaling
    from possearch.mission.stepper import Mission
    from possearch.world.build import world
    from possearch.world.sensor import Simulator

    print("particles, decision ms, per particle ns, update ms, per particle ns")
    for n in args.particles:
        sc = with_particles(drift, n)
        dt = statistics.median(decision_time(sc, "bayes-drift", 5, True) for _ in range(3))
        m = Mission(sc, "bayes-drift", None)
        b0 = m.belief
        sim = Simulator(m.grid, world(sc).truth)
        x, y = b0.weighted_mean(0.0)
        cells, ranges = sim.sensing_area(x, y)
        nothing = np.zeros(0, dtype=np.int64)
        b0.update_reports(cells, ranges, nothing, (x, y))
        t0 = time.perf_counter()
        reps = 20
        for _ in range(reps):
            b0.update_reports(cells, ranges, nothing, (x, y))
        ut = (time.perf_counter() - t0) / reps
        print(f"{n}, {dt * 1e3:.3f}, {dt / n * 1e9:.1f}, {ut * 1e3:.3f}, {ut / n * 1e9:.1f}")
    # -- set-up
    from possearch.world.drift import model as drift_model

    w = world(drift)
    mdl = drift_model(drift.drift, w.lkp_xy)
    rng = np.random.default_rng(0)
    t0 = time.perf_counter()
    mdl.draw(rng, 5000, 200 * 120.0)
    draw_s = time.perf_counter() - t0
    from possearch.config.load import load_config as lc

    t0 = time.perf_counter()
    fsc = lc(path=str(ROOT / "examples" / "drift-piw-file.toml"))
    world(fsc).drift  # noqa: B018 - reads both files
    read_s = time.perf_counter() - t0
    t0 = time.perf_counter()
    Mission(drift, "bayes-drift", None)
    mission_s = time.perf_counter() - t0
    print(f"set-up: draw 5000 paths {draw_s * 1e3:.1f} ms; read the OpenDrift files "
          f"{read_s * 1e3:.1f} ms; a drift-piw mission's whole set-up {mission_s * 1e3:.1f} ms "
          "(goal < 500 ms)")  # fmt: skip
    # -- memory of 100 000 particles
    big = with_particles(drift, 100_000)
    m = Mission(big, "bayes-drift", None)
    b0 = m.belief
    e = b0.ens
    arrays = [e.d, e.u, e.tc, b0.w, b0._pos, b0._cells, b0.state, b0._reported]
    base = e.base
    arrays += [base.x0, base.v, base.cw, base.jibes, base.walk]
    nbytes = sum(int(np.asarray(x).nbytes) for x in arrays)
    t0 = time.perf_counter()
    from possearch.mission.batch import fly

    fly(big, "bayes-drift", 0, 0)
    wall = time.perf_counter() - t0
    peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0
    print(f"memory: a 100 000-particle belief holds {nbytes / 1e6:.1f} MB of arrays (the "
          f"initial ensemble for the accounting shares the paths); a 200-step mission of it "
          f"took {wall:.1f} s, this process's peak resident size {peak:.0f} MB")  # fmt: skip
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
