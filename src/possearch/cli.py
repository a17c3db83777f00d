"""Command line: parse, build a config, call the library, write files. No science here.

Every user error prints one line ``error: <key>: <what> (got <value>; expected <rule>)``
and exits with code 2. Each command imports what it needs when it runs, so that
``possearch presets`` or ``--help`` do not load numba and the kernels (startup time, not
import cycles: the package has none, ``tests/test_core.py`` checks).
"""

from __future__ import annotations

import argparse
import os
import signal
import sqlite3
import sys
import time
import warnings
from collections.abc import Sequence
from pathlib import Path
from typing import BinaryIO, NoReturn

from possearch.errors import ExperimentError, PossearchError
from possearch.version import __version__


class _Parser(argparse.ArgumentParser):
    def error(self, message: str) -> NoReturn:
        self.exit(2, f"error: {self.prog}: {message} (see --help)\n")


def _seconds(name: str, lo: float, hi: float):
    def conv(text: str) -> float:
        try:
            v = float(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{name}: not a number (got {text!r})") from None
        if not lo <= v <= hi:  # NaN too
            raise argparse.ArgumentTypeError(
                f"{name}: out of range (got {text}; expected {lo:g} to {hi:g} s)"
            )
        return v

    return conv


def _positive_int(name: str):
    def conv(text: str) -> int:
        try:
            v = int(text)
        except (ValueError, OverflowError):
            raise argparse.ArgumentTypeError(
                f"{name}: not a whole number (got {text!r}; expected an integer >= 1)"
            ) from None
        if v < 1:
            raise argparse.ArgumentTypeError(f"{name}: out of range (got {v}; expected >= 1)")
        return v

    return conv


#: the most runs per method of one experiment (each is a row of every table and a task)
MAX_RUNS = 100_000
#: the most local worker processes (each forks the parent's memory)
MAX_WORKERS = 1024


def _bounded_int(name: str, most: int):
    """A whole number from 1 to ``most``, checked before any work."""

    def conv(text: str) -> int:
        v = _positive_int(name)(text)
        if v > most:
            raise argparse.ArgumentTypeError(
                f"{name}: out of range (got {v}; expected 1 <= {name.lstrip('-')} <= {most})"
            )
        return v

    return conv


def _runs(text: str) -> int:
    return _bounded_int("--runs", MAX_RUNS)(text)


def _steps(text: str) -> int:
    from possearch.config.schema import MAX_STEPS

    return _bounded_int("--steps", MAX_STEPS)(text)


def _seed(text: str) -> int:
    try:
        v = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(
            f"--seed: not a whole number (got {text!r}; expected an integer >= 0)"
        ) from None
    if not 0 <= v < 2**63:
        raise argparse.ArgumentTypeError(
            f"--seed: out of range (got {v}; expected 0 <= seed < 2**63)"
        )
    return v


def _add_scenario(p: argparse.ArgumentParser, sweep: bool = False) -> None:
    g = p.add_mutually_exclusive_group()
    g.add_argument(
        "--preset",
        default=None,
        help="named scenario or, for sweep, a built-in sweep (see 'possearch presets'); "
        "default: paper"
        if sweep
        else "named scenario (see 'possearch presets'); default: paper",
    )
    g.add_argument(
        "--config",
        type=Path,
        default=None,
        metavar="FILE.toml",
        help="scenario TOML file (a full config, or 'preset = \"NAME\"' plus "
        "overrides); lengths in metres, angles in degrees as the key names say",
    )
    p.add_argument(
        "--set",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        dest="sets",
        help=(
            "an axis of the sweep, KEY=V1,V2,... (TOML values; one value: a fixed override), "
            "e.g. --set sensor.false_alarm=0.001,0.005 (repeatable: the Cartesian product)"
            if sweep
            else "override one config key after the preset or file, e.g. "
            "--set sensor.false_alarm=0.001 (VALUE is TOML; repeatable)"
        ),
    )


def _add_execution(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        "--workers",
        type=_bounded_int("--workers", MAX_WORKERS),
        default=os.cpu_count() or 1,
        help="local worker processes (default: all cores, %(default)s here)",
    )
    p.add_argument(
        "--scheduler",
        default=None,
        metavar="ADDR",
        help="run on Dask: tcp://HOST:PORT of a scheduler, or local:N for a local "
        "cluster of N workers (needs possearch[cluster])",
    )
    p.add_argument("--out", type=Path, required=True, help="output directory")
    p.add_argument(
        "--resume",
        action="store_true",
        help="continue the work in --out: finished runs are kept",
    )
    p.add_argument("--no-figures", action="store_true", help="skip the PNG figures")
    p.add_argument(
        "--quiet", action="store_true", help="no progress bar, only the one-line summary at the end"
    )


def build_parser() -> argparse.ArgumentParser:
    p = _Parser(
        prog="possearch",
        description="Autonomous area search for targets with a partly known sensor "
        "(possibilistic and Bayesian search; Chen, Ristic & Kim 2024).",
    )
    p.add_argument("--version", action="version", version=f"possearch {__version__}")
    sub = p.add_subparsers(dest="command", required=True, parser_class=_Parser)

    r = sub.add_parser(
        "run",
        help="fly one search mission and write its files",
        description="Fly one mission; write steps.csv, targets.csv, "
        "summary.json and figures into --out.",
    )
    _add_scenario(r)
    r.add_argument(
        "--method",
        default="possibilistic",
        help="search method BELIEF[:PLANNER] (see 'possearch methods'; default: %(default)s)",
    )
    r.add_argument(
        "--seed",
        type=_seed,
        default=0,
        help="random seed, >= 0 (run 0 of the "
        "experiment streams of this seed; default: %(default)s)",
    )
    r.add_argument(
        "--steps",
        type=_steps,
        default=None,
        help="decision steps (default: search.max_steps of the scenario)",
    )
    r.add_argument(
        "--out",
        type=Path,
        required=True,
        help="output directory (created; must be empty unless --force)",
    )
    r.add_argument("--animate", action="store_true", help="also write mission.gif")
    r.add_argument(
        "--stop",
        action="store_true",
        help="apply the stopping rule "
        "(search.stop_epsilon, information units per step) instead of running "
        "all steps",
    )
    r.add_argument("--force", action="store_true", help="write into a non-empty --out")
    r.add_argument("--no-figures", action="store_true", help="skip the PNG figures")
    r.add_argument("--quiet", action="store_true", help="print nothing on success")

    pl = sub.add_parser(
        "plan",
        help="write the flight plan a method flies when nothing is reported",
        description="Fly the method's mission with no target and no false alarm and write "
        "its path as flight plans in WGS84 (SPEC §11.3): mission.plan (QGroundControl), "
        "mission.waypoints (QGC WPL 110), mission.kml, mission.gpx; one set per drone. "
        "A rectangle needs area.origin_lon / area.origin_lat.",
    )
    _add_scenario(pl)
    pl.add_argument(
        "--method", default="possibilistic",
        help="search method BELIEF[:PLANNER] (default: %(default)s)",
    )  # fmt: skip
    pl.add_argument(
        "--seed", type=_seed, default=0, help="the planner's stream (mcts); default %(default)s"
    )
    pl.add_argument(
        "--steps", type=_steps, default=None,
        help="decision steps (default: search.max_steps of the scenario)",
    )  # fmt: skip
    pl.add_argument(
        "--out", type=Path, required=True,
        help="output directory (created; must be empty unless --force)",
    )  # fmt: skip
    pl.add_argument("--force", action="store_true", help="write into a non-empty --out")
    pl.add_argument("--quiet", action="store_true", help="print nothing on success")

    e = sub.add_parser(
        "experiment",
        help="Monte Carlo comparison of methods",
        description="Run N paired runs of each method (same targets per run), "
        "commit each to DIR/runs.sqlite, then write tables, figures and "
        "report.md.",
    )
    _add_scenario(e)
    e.add_argument(
        "--methods",
        default="possibilistic,bayes-true,bayes-mid",
        help="comma-separated methods BELIEF[:PLANNER] (default: %(default)s)",
    )
    e.add_argument(
        "--runs",
        type=_runs,
        default=100,
        help="Monte Carlo runs per method (default: %(default)s)",
    )
    e.add_argument(
        "--steps",
        type=_steps,
        default=None,
        help="steps per run (default: search.max_steps, 220 for the paper)",
    )
    e.add_argument("--seed", type=_seed, default=0, help="experiment seed (default: %(default)s)")
    _add_execution(e)

    sw = sub.add_parser(
        "sweep",
        help="experiments over a grid of config values, in one database",
        description="Run every combination of the listed values (--set KEY=V1,V2,... or "
        "--grid FILE.toml, or a built-in sweep such as --preset robustness) with paired runs "
        "(run i has the same targets at every point), commit each run to DIR/runs.sqlite, "
        "then write sweep.csv, regret.csv, report.md and figures.",
    )
    _add_scenario(sw, sweep=True)
    sw.add_argument(
        "--grid",
        type=Path,
        default=None,
        metavar="FILE.toml",
        help="sweep definition: [axes], optional [zip.NAME], [set], preset/config, methods, "
        "runs (see the README)",
    )
    sw.add_argument(
        "--methods",
        default=None,
        help="comma-separated methods (default: the grid's, else possibilistic,bayes-true,"
        "bayes-mid)",
    )
    sw.add_argument(
        "--runs", type=_runs, default=None, help="runs per point and method (default: 100)"
    )
    sw.add_argument(
        "--steps",
        type=_steps,
        default=None,
        help="steps per run (default: search.max_steps)",
    )
    sw.add_argument("--seed", type=_seed, default=None, help="sweep seed (default: 0)")
    _add_execution(sw)

    rep = sub.add_parser(
        "report", help="re-create tables, figures and report.md of an experiment from its database"
    )
    rep.add_argument("dir", type=Path, help="experiment directory holding runs.sqlite")
    rep.add_argument("--no-figures", action="store_true", help="skip the PNG figures")
    rep.add_argument(
        "--time-axis",
        action="store_true",
        help="Fig. 3 against the fleet's elapsed time instead of the step",
    )

    rp = sub.add_parser(
        "repair",
        help="keep the whole runs of a damaged experiment database (then --resume)",
        description="Rebuild DIR/runs.sqlite from its whole runs; the damaged file is kept "
        "as runs.sqlite.damaged. 'possearch experiment ... --resume' then recomputes the rest.",
    )
    rp.add_argument("dir", type=Path, help="experiment directory holding runs.sqlite")

    cmp_ = sub.add_parser(
        "compare",
        help="several experiments' mean OSPA against elapsed time (fleets of any size)",
        description="Write compare.csv, compare.md and compare_ospa_time.png into --out.",
    )
    cmp_.add_argument("dirs", type=Path, nargs="+", help="experiment directories")
    cmp_.add_argument(
        "--labels", default=None, help="comma-separated names (default: directory names)"
    )
    cmp_.add_argument("--out", type=Path, required=True, help="output directory")
    cmp_.add_argument("--no-figures", action="store_true", help="skip the PNG figure")
    cmp_.add_argument(
        "--force", action="store_true", help="overwrite files possearch did not write"
    )

    lv = sub.add_parser(
        "live",
        help="fly one mission in real time: poses, scans and plan requests as JSON lines",
        description="Run one mission whose poses and scans come from outside (SPEC §11.4): "
        "JSON lines on standard input (or one TCP client at a time with --listen), one "
        "reply line each. Every accepted input is committed to DIR/journal.sqlite before "
        "its reply; --resume replays it after a crash. The files of 'possearch run' are "
        "kept up to date in DIR ('possearch view DIR' works at any time).",
    )
    _add_scenario(lv)
    lv.add_argument(
        "--method",
        default="possibilistic",
        help="search method BELIEF[:PLANNER] (default: %(default)s)",
    )
    lv.add_argument(
        "--seed",
        type=_seed,
        default=0,
        help="the planner's stream (run 0 of this seed; mcts); default %(default)s",
    )
    lv.add_argument("--out", type=Path, required=True, help="the mission's directory")
    lv.add_argument("--resume", action="store_true", help="continue the mission journaled in --out")
    lv.add_argument(
        "--listen",
        default=None,
        metavar="HOST:PORT",
        help="serve TCP clients (up to 8 at once) instead of standard input; "
        "HOST must be loopback unless --allow-remote (PORT 0: any free port)",
    )
    lv.add_argument(
        "--allow-remote",
        action="store_true",
        help="let --listen bind beyond loopback (needs --token-file) and --mavlink link "
        "a vehicle beyond loopback",
    )
    lv.add_argument(
        "--token-file",
        type=Path,
        default=None,
        metavar="FILE",
        help="a shared secret: a TCP client's first line must be its text",
    )
    lv.add_argument(
        "--mavlink",
        default=None,
        metavar="URL",
        help="a MAVLink vehicle (pymavlink URL, e.g. udpin:127.0.0.1:14550): "
        "poses from GLOBAL_POSITION_INT, planned waypoints as guided targets, "
        "'upload' sends the plan, fence and rally points (needs possearch[mavlink])",
    )
    lv.add_argument(
        "--max-line-bytes",
        type=_positive_int("--max-line-bytes"),
        default=1 << 20,
        help="the longest line accepted (default %(default)s)",
    )
    lv.add_argument(
        "--journal-wait",
        type=_seconds("--journal-wait", 0.0, 3600.0),
        default=30.0,
        metavar="S",
        help="how long a write waits for a journal another process holds locked before the "
        "mission stops in one line (default %(default)s s)",
    )
    lv.add_argument("--no-figures", action="store_true", help="skip the PNG figures at the end")
    lv.add_argument("--quiet", action="store_true", help="no log lines on standard error")

    sm = sub.add_parser(
        "simulate",
        help="play the truth against a live mission over the protocol",
        description="Start 'possearch live' as a child process over pipes (or connect to one "
        "with --connect) and drive it with the simulator: targets, truth and the sensing "
        "streams of run 0 of --seed (SPEC §7.1). With metre coordinates the live mission's "
        "decisions and steps.csv equal 'possearch run' with the same seed.",
    )
    _add_scenario(sm)
    sm.add_argument(
        "--method",
        default="possibilistic",
        help="search method BELIEF[:PLANNER] (default: %(default)s)",
    )
    sm.add_argument("--seed", type=_seed, default=0, help="the run's streams (default %(default)s)")
    sm.add_argument(
        "--steps",
        type=_steps,
        default=None,
        help="stop after this many decision steps (default: search.max_steps)",
    )
    g = sm.add_mutually_exclusive_group(required=True)
    g.add_argument(
        "--out",
        type=Path,
        default=None,
        help="the live mission's directory (a child 'possearch live' is started)",
    )
    g.add_argument(
        "--connect",
        default=None,
        metavar="HOST:PORT",
        help="drive a 'possearch live --listen' already running",
    )
    sm.add_argument(
        "--token-file",
        type=Path,
        default=None,
        metavar="FILE",
        help="the shared secret of --connect",
    )
    sm.add_argument("--no-figures", action="store_true", help="the child writes no figures")
    sm.add_argument("--quiet", action="store_true", help="print nothing on success")

    v = sub.add_parser(
        "view",
        help="write DIR/mission.html: the run in the browser, offline (maps at every step)",
        description="Write one self-contained HTML page of a 'possearch run' directory: the "
        "area and its mask, the map layers at any step (slider, player), the trajectories "
        "and the estimates against the true targets. It requests nothing from any host.",
    )
    v.add_argument("dir", type=Path, help="directory written by 'possearch run'")
    v.add_argument(
        "--out", type=Path, default=None, help="page to write (default DIR/mission.html)"
    )
    v.add_argument("--force", action="store_true", help="overwrite a file possearch did not write")

    sub.add_parser("presets", help="list the preset scenarios")
    sub.add_parser("methods", help="list the belief models and planners")
    c = sub.add_parser("config", help="print a scenario as TOML that --config accepts")
    _add_scenario(c)
    return p


def load_scenario(preset: str | None, config: Path | None, sets: Sequence[str] = ()):
    from possearch.config.scenario import load_config
    from possearch.methods import check_tau_keys

    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        sc = load_config(preset, config, sets)
        check_tau_keys(sc)
    for w in caught:
        print(f"warning: {w.message}", file=sys.stderr)
    return sc


def _check_out(out: Path, force: bool) -> None:
    if out.exists() and not out.is_dir():
        raise ExperimentError(f"{out}: exists and is not a directory")
    if out.exists() and any(out.iterdir()) and not force:
        raise ExperimentError(f"{out}: directory is not empty (pass --force to write into it)")
    from possearch.experiment.runner import check_writable

    check_writable(out)


def check_waypoints(sc, steps: int, key: str) -> None:
    from possearch.config.validate import check_waypoints as check

    check(sc, steps, key)


def cmd_run(a: argparse.Namespace) -> int:
    from possearch.files import own_directory
    from possearch.methods import check_fits, parse_method

    sc = load_scenario(a.preset, a.config, a.sets)
    method = parse_method(a.method).name
    check_fits(sc, method)
    if a.steps is not None:
        check_waypoints(sc, a.steps, "--steps")
    _check_out(a.out, a.force)
    with own_directory(a.out):
        return _run_into(a, sc, method)


def _run_into(a: argparse.Namespace, sc, method: str) -> int:
    from possearch.methods import tau_for
    from possearch.mission import fly
    from possearch.mission.warm import warm_first_run
    from possearch.outputs import MissionRecorder, write_mission

    warm_first_run(sc, method)  # an empty numba cache: compile on both cores
    steps = a.steps if a.steps is not None else sc.search.max_steps
    recorder = MissionRecorder(sc, steps, a.animate, raise_pending)
    painter = _painter(not a.no_figures)  # matplotlib loads in other processes meanwhile
    if painter is not None:
        from possearch.report.plotting import pd_png

        a.out.mkdir(parents=True, exist_ok=True)
        painter.early(pd_png, sc, a.out / "pd.png")
    try:
        t0 = time.perf_counter()
        res = fly(sc, method, a.seed, 0, a.steps, stop_epsilon=None if a.stop else 0.0,
                  on_step=recorder)  # fmt: skip
        wall = time.perf_counter() - t0
        written, notes = write_mission(a.out, res, sc, a.seed, recorder, not a.no_figures,
                                       painter=painter)  # fmt: skip
    finally:
        if painter is not None:
            painter.close()
    for note in notes:
        print(f"warning: {note}", file=sys.stderr)
    if not a.quiet:
        f = res.final()
        tau = tau_for(sc, method)
        fleet = f" with {res.n_drones} drones" if res.n_drones > 1 else ""
        print(
            f"{method} on {sc.name}{fleet}, seed {a.seed}: {res.n_steps} steps in {wall:.2f} s; "
            f"OSPA {f['ospa_m'] / 1e3:.2f} km, {f['true_positives']} true / "
            f"{f['false_positives']} false positives, {f['targets_detected']} of "
            f"{res.targets.shape[0]} targets detected (tau {tau:g}, "
            f"zeta {sc.search.zeta:g}, {sc.sensor.detection_model} model)"
        )
        print(f"wrote {', '.join(written)} to {a.out}")
    return 0


def _painter(figures: bool, workers: int = 2):
    """Forked processes that draw the figures (None without figures or matplotlib)."""
    import importlib.util

    if not figures or importlib.util.find_spec("matplotlib") is None:
        return None
    from possearch.report.plotting import Painter

    try:
        return Painter(workers)
    except (OSError, ValueError):  # no fork or no semaphores here: the figures are drawn inline
        return None


def cmd_plan(a: argparse.Namespace) -> int:
    from possearch.files import own_directory
    from possearch.methods import check_fits, parse_method
    from possearch.outputs.flightplan import require_placement

    sc = load_scenario(a.preset, a.config, a.sets)
    method = parse_method(a.method).name
    check_fits(sc, method)
    require_placement(sc)  # before any flying
    if a.steps is not None:
        check_waypoints(sc, a.steps, "--steps")
    _check_out(a.out, a.force)
    with own_directory(a.out):
        return _plan_into(a, sc, method)


def _plan_into(a: argparse.Namespace, sc, method: str) -> int:
    from possearch.mission.batch import fly_open_loop
    from possearch.outputs.flightplan import drone_paths, flight_plans, write_flight_plans

    res = fly_open_loop(sc, method, a.seed, a.steps, on_step=lambda *_: raise_pending())
    plans = flight_plans(res, sc)
    written = write_flight_plans(a.out, plans)
    if not a.quiet:
        for i, (path, p) in enumerate(zip(drone_paths(res, sc), plans, strict=True)):
            print(
                f"drone {i}: {len(path) - 1} waypoints ({int(path.scan.sum())} scan poses), "
                f"{path.length_m / 1e3:.1f} km, {path.time_s[-1] / 60:.1f} min at "
                f"{p.altitude_m:g} m above home"
            )
        print(f"{method} on {sc.name}: wrote {', '.join(written)} to {a.out}")
    return 0


def _check_workers(a: argparse.Namespace, n_tasks: int) -> None:
    from possearch.experiment.executors import check_scheduler

    if a.scheduler:
        check_scheduler(a.scheduler)
    elif a.workers > 1:
        cores = os.cpu_count() or 1
        if a.workers > n_tasks:
            print(
                f"note: --workers {a.workers}: {n_tasks} tasks to run, so {n_tasks} worker "
                "processes",
                file=sys.stderr,
            )
        elif a.workers > cores:
            print(f"note: --workers {a.workers} on {cores} cores", file=sys.stderr)


def _execute(a: argparse.Namespace, call):
    """Run ``call(progress, on_failure)`` with a progress bar (unless --quiet or not a
    terminal) and one line per failed run; returns (outcome, wall seconds)."""
    bar = None
    interactive = sys.stderr.isatty() and not a.quiet
    t0 = time.perf_counter()

    def progress(done: int, total: int) -> None:
        nonlocal bar
        raise_pending()
        if not interactive:
            return
        if bar is None:
            from tqdm import tqdm

            bar = tqdm(total=total, unit="run", desc="missions", file=sys.stderr)
        bar.n = done
        bar.refresh()

    def on_failure(f) -> None:
        where = f" at point {f.point}" if f.point else ""
        print(
            f"error: run failed: method {f.method}, run {f.run}, seed {f.seed}{where}: {f.message}",
            file=sys.stderr,
        )

    try:
        outcome = call(progress, on_failure)
    finally:
        if bar is not None:
            bar.close()
    wall = time.perf_counter() - t0
    raise_pending()
    return outcome, wall


def cmd_experiment(a: argparse.Namespace) -> int:
    from possearch.experiment.runner import run_experiment
    from possearch.methods import check_fits, parse_methods
    from possearch.report.tables import write_outputs

    sc = load_scenario(a.preset, a.config, a.sets)
    methods = parse_methods(a.methods)
    for m in methods:
        check_fits(sc, m)
    _check_workers(a, a.runs * len(methods))  # at most; a resume has fewer
    steps = a.steps or sc.search.max_steps

    def call(progress, on_failure):
        return run_experiment(sc, a.out, methods, a.runs, steps, a.seed, a.workers, a.resume,
                              a.scheduler, progress, on_failure)  # fmt: skip

    # one process loads matplotlib while this one starts the runs (a core is idle then)
    painter = _painter(not a.no_figures, workers=1)
    try:
        outcome, wall = _execute(a, call)
        # every run in the store was committed by this process or checked when it resumed
        written = write_outputs(a.out, figures=not a.no_figures, checked=True, painter=painter)
    finally:
        if painter is not None:
            painter.close()
    print(
        f"experiment {sc.name}: {outcome.computed} runs computed, {outcome.skipped} "
        f"resumed, {len(outcome.failures)} failed, {wall:.1f} s; wrote "
        f"{', '.join(written)} to {a.out}"
    )
    return 1 if outcome.failures else 0


def cmd_sweep(a: argparse.Namespace) -> int:
    from possearch.experiment.sweep import plan_sweep, run_sweep
    from possearch.report.sweep import write_sweep_outputs

    plan = plan_sweep(a.preset, a.config, a.grid, a.sets, a.methods, a.runs, a.steps, a.seed)
    for text in dict.fromkeys(plan.warnings):  # each once, in order
        print(f"warning: {text}", file=sys.stderr)
    _check_workers(a, plan.n_missions)
    if not a.quiet:
        print(
            f"sweep: {len(plan.points)} points x {len(plan.methods)} methods x {plan.runs} "
            f"runs = {plan.n_missions} missions of {plan.steps} steps",
            file=sys.stderr,
        )

    def call(progress, on_failure):
        return run_sweep(plan, a.out, a.workers, a.resume, a.scheduler, progress, on_failure)

    outcome, wall = _execute(a, call)
    t0 = time.perf_counter()
    written = write_sweep_outputs(a.out, figures=not a.no_figures, checked=True)
    print(
        f"sweep: {len(plan.points)} points, {outcome.computed} runs computed, "
        f"{outcome.skipped} resumed, {len(outcome.failures)} failed, {wall:.1f} s "
        f"(report {time.perf_counter() - t0:.1f} s); wrote {', '.join(written)} to {a.out}"
    )
    return 1 if outcome.failures else 0


def cmd_report(a: argparse.Namespace) -> int:
    from possearch.report.sweep import write_sweep_outputs
    from possearch.report.tables import open_store, write_outputs

    store, meta = open_store(a.dir)  # checked here, once
    store.close()
    if meta["kind"] == "sweep":
        written = write_sweep_outputs(a.dir, figures=not a.no_figures, checked=True)
    else:
        written = write_outputs(a.dir, figures=not a.no_figures, time_axis=a.time_axis,
                                checked=True)  # fmt: skip
    print(f"wrote {', '.join(written)} to {a.dir}")
    return 0


def cmd_repair(a: argparse.Namespace) -> int:
    from possearch.experiment.store import DB_NAME, Store, repair
    from possearch.files import own_directory

    with own_directory(a.dir):
        kept, dropped, kept_as = repair(a.dir / DB_NAME)
        kind = Store.open_readonly(a.dir / DB_NAME)
        try:
            command = "sweep" if kind.meta().get("kind") == "sweep" else "experiment"
        finally:
            kind.close()
    print(
        f"{a.dir}: kept {kept} whole runs, dropped {dropped}; the damaged file is "
        f"{kept_as}; continue with possearch {command} ... --out {a.dir} --resume"
    )
    return 0


def cmd_compare(a: argparse.Namespace) -> int:
    from possearch.report.compare import compare

    labels = a.labels.split(",") if a.labels else [d.name for d in a.dirs]
    written = compare(list(a.dirs), labels, a.out, figures=not a.no_figures, force=a.force)
    print(f"wrote {', '.join(written)} to {a.out}")
    return 0


def cmd_presets(a: argparse.Namespace) -> int:
    from possearch.config.presets import PRESETS, SWEEPS

    print("scenarios (run, experiment, sweep --preset NAME):")
    for name, d in PRESETS.items():
        print(f"  {name:<14} {d['description']}")
    print("sweeps (sweep --preset NAME):")
    for name, d in SWEEPS.items():
        print(f"  {name:<14} {d['description']}")
    return 0


def cmd_methods(a: argparse.Namespace) -> int:
    from possearch.methods import (
        DEFAULT_PLANNER,
        belief_description,
        belief_names,
        planner_description,
        planner_names,
    )

    width = max(len(n) for n in [*belief_names(), *planner_names()]) + 1
    print("belief models (a method is BELIEF or BELIEF:PLANNER):")
    for name in belief_names():
        print(f"  {name:<{width}} {belief_description(name)}")
    print(f"planners (default {DEFAULT_PLANNER}):")
    for name in planner_names():
        print(f"  {name:<{width}} {planner_description(name)}")
    return 0


def cmd_config(a: argparse.Namespace) -> int:
    sc = load_scenario(a.preset, a.config, a.sets)
    sys.stdout.write(sc.to_toml())
    return 0


def _host_port(option: str, text: str) -> tuple[str, int]:
    host, sep, port = text.rpartition(":")
    host = host.strip("[]")
    if not sep or not host or not port.isdigit() or not 0 <= int(port) <= 65535:
        raise ExperimentError(f"{option}: not HOST:PORT (got {text!r}; e.g. 127.0.0.1:5760)")
    return host, int(port)


def _token(path: Path | None) -> bytes | None:
    if path is None:
        return None
    from possearch.files import InputFileError, read_input

    try:
        token = read_input(path, 4096)
    except InputFileError as exc:
        raise ExperimentError(f"--token-file: {path}: {exc.problem}") from None
    # the token is the file's bytes exactly, but for its final newline
    token = token.removesuffix(b"\n").removesuffix(b"\r")
    if b"\n" in token or b"\r" in token:
        raise ExperimentError(f"--token-file: {path}: a token of more than one line")
    if len(token) < 16:
        raise ExperimentError(
            f"--token-file: {path}: a token of {len(token)} bytes (expected at least 16)"
        )
    return token


def cmd_live(a: argparse.Namespace) -> int:
    from possearch.files import own_directory
    from possearch.live.server import is_loopback
    from possearch.methods import check_fits, parse_method

    sc = load_scenario(a.preset, a.config, a.sets)
    method = parse_method(a.method).name
    check_fits(sc, method)
    listen = _host_port("--listen", a.listen) if a.listen else None
    token = _token(a.token_file)
    if listen is not None and not is_loopback(listen[0]):
        if not a.allow_remote:
            raise ExperimentError(
                f"--listen: {listen[0]} is not loopback (pass --allow-remote and --token-file "
                "to serve other machines)"
            )
        if token is None:
            raise ExperimentError("--allow-remote: needs --token-file (a shared secret)")
    link = None
    if a.mavlink is not None:  # checked and opened before anything is written
        from possearch.live.mavlink import Bridge

        link = Bridge.open_link(a.mavlink, sc, a.allow_remote)
    a.mavlink_link = link
    if a.resume:
        if not a.out.is_dir():
            raise ExperimentError(f"{a.out}: no such directory to resume")
    else:
        _check_out(a.out, False)
        a.out.mkdir(parents=True, exist_ok=True)
    with own_directory(a.out):
        return _live_into(a, sc, method, listen, token)


def _live_into(a: argparse.Namespace, sc, method: str, listen, token) -> int:
    import threading

    from possearch.live.server import LiveServer

    def log(text: str) -> None:
        if not a.quiet:
            print(f"possearch live: {text}", file=sys.stderr, flush=True)

    server = LiveServer(sc, method, a.out, a.seed, a.resume, not a.no_figures,
                        a.max_line_bytes, log, a.journal_wait)  # fmt: skip
    if a.resume:
        log(f"resumed {a.out}: {server.replayed} journaled inputs replayed, "
            f"step {server.live.mission.k}")  # fmt: skip
    try:
        if a.mavlink is not None:
            from possearch.live.mavlink import Bridge

            server.bridge = Bridge.connect(a.mavlink, server, log, a.allow_remote,
                                           getattr(a, "mavlink_link", None))  # fmt: skip
        if listen is not None:
            server.listen(
                listen[0], listen[1], token, ready=lambda p: log(f"listening on {listen[0]}:{p}")
            )
        else:
            out = sys.stdout.buffer

            def reply(text: str) -> None:
                out.write(text.encode("utf-8"))
                out.flush()

            threading.Thread(target=server.read_stream, args=(_own_stdin(), "stdin", reply,
                             True), daemon=True).start()  # fmt: skip
        server.serve(idle=raise_pending)
    finally:
        written = server.finish()
    log(f"{method}: {server.live.mission.k} steps; wrote {', '.join(written)} to {a.out}")
    return 0


def _own_stdin() -> BinaryIO:
    """A reader of standard input of its own for the reading thread: the interpreter's
    ``sys.stdin.buffer``, held by a thread blocked in a read, aborts the process when it is
    flushed at exit ("Fatal Python error: _enter_buffered_busy")."""
    import io

    try:
        return io.BufferedReader(io.FileIO(sys.stdin.fileno(), "rb", closefd=False))
    except (OSError, ValueError, AttributeError):  # no file descriptor (an embedding host)
        return sys.stdin.buffer


def cmd_simulate(a: argparse.Namespace) -> int:
    from possearch.live.simulate import connect, simulate, spawn
    from possearch.methods import check_fits, parse_method

    sc = load_scenario(a.preset, a.config, a.sets)
    method = parse_method(a.method).name
    check_fits(sc, method)
    if a.connect:
        link = connect(*_host_port("--connect", a.connect), _token(a.token_file))
    else:
        _check_out(a.out, False)
        args = ["--method", method, "--seed", str(a.seed), "--out", str(a.out), "--quiet"]
        if a.no_figures:
            args.append("--no-figures")
        link = spawn(sc, args)
    with link:
        summary = simulate(
            sc, method, a.seed, link, a.steps, check=raise_pending, end=bool(a.connect)
        )
    if not a.quiet:
        ospa = summary["ospa_m"]  # None: the live mission was told no truth (a drift)
        score = "no truth told" if ospa is None else f"OSPA {ospa / 1e3:.2f} km"
        print(
            f"{method} on {sc.name}, seed {a.seed}: {summary['steps']} steps over the protocol "
            f"({summary['messages']} messages); {score}"
        )
    return 0


def cmd_view(a: argparse.Namespace) -> int:
    from possearch.report.viewer import write_viewer

    path = write_viewer(a.dir, a.out, force=a.force)
    print(f"wrote {path}")
    return 0


COMMANDS = {
    "run": cmd_run,
    "plan": cmd_plan,
    "experiment": cmd_experiment,
    "sweep": cmd_sweep,
    "report": cmd_report,
    "view": cmd_view,
    "live": cmd_live,
    "simulate": cmd_simulate,
    "compare": cmd_compare,
    "repair": cmd_repair,
    "presets": cmd_presets,
    "methods": cmd_methods,
    "config": cmd_config,
}


class Terminated(Exception):
    """SIGTERM or SIGHUP: ended like Ctrl-C, with the signal's exit code."""

    def __init__(self, signum: int) -> None:
        super().__init__(signal.Signals(signum).name)
        self.signum = signum


#: signals received: a handler's exception can be swallowed (numba compiles through ctypes
#: callbacks, which print and drop exceptions), so each is also recorded here and raised
#: again at the next safe point (:func:`raise_pending`)
_PENDING: list[int] = []


def _on_signal(signum: int, frame: object) -> None:
    _PENDING.append(signum)
    if signum == signal.SIGINT:
        raise KeyboardInterrupt
    raise Terminated(signum)


def raise_pending() -> None:
    """Raise the first signal received, if an exception for it was swallowed."""
    if _PENDING:
        signum = _PENDING[0]
        if signum == signal.SIGINT:
            raise KeyboardInterrupt
        raise Terminated(signum)


def _unraisable(info: object) -> None:
    """Drop the report of a signal's exception swallowed in a callback (it is pending)."""
    exc = getattr(info, "exc_value", None)
    if isinstance(exc, KeyboardInterrupt | Terminated):
        return
    sys.__unraisablehook__(info)  # type: ignore[arg-type]


INTERRUPTED = "every finished run is saved (continue with --resume)"


def main(argv: Sequence[str] | None = None) -> int:
    """The command line. SIGTERM and SIGHUP end it as Ctrl-C does: finished runs are
    committed, one line is printed, the exit code is 128 + the signal (130, 143, 129)."""
    _PENDING.clear()
    saved = {sig: signal.getsignal(sig) for sig in (signal.SIGINT, signal.SIGTERM, signal.SIGHUP)}
    for sig, old in saved.items():
        if old is not signal.SIG_IGN:
            signal.signal(sig, _on_signal)
    saved_hook, sys.unraisablehook = sys.unraisablehook, _unraisable
    try:
        return _main(argv)
    finally:
        sys.unraisablehook = saved_hook
        for sig, old in saved.items():
            if signal.getsignal(sig) is _on_signal:
                signal.signal(sig, old)


def _main(argv: Sequence[str] | None) -> int:
    try:
        parser = build_parser()
        args = parser.parse_args(argv)
        code = COMMANDS[args.command](args)
        raise_pending()
        return code
    except PossearchError as exc:
        print("error: " + " ".join(str(exc).split()), file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        return _stopped(signal.SIGINT)
    except Terminated as exc:
        return _stopped(exc.signum)
    except SystemError:
        # a signal's exception raised inside a C callback (numba unpickling a cached kernel)
        # comes back as "returned a result with an exception set": the signal is pending
        if not _PENDING:
            raise
        return _stopped(_PENDING[0])
    except OSError as exc:  # a path or device the checks above did not foresee: one line
        where = f"{exc.filename}: " if exc.filename else ""
        print(f"error: {where}{exc.strerror or exc}", file=sys.stderr)
        return 2
    except sqlite3.Error as exc:  # the database failed where no check foresaw (a full disk)
        full = " (the disk may be full)" if "disk" in str(exc) or "full" in str(exc) else ""
        print(f"error: the database: {' '.join(str(exc).split())}{full}; {INTERRUPTED}",
              file=sys.stderr)  # fmt: skip
        return 2


def _stopped(signum: int) -> int:
    """One line and 128 + the signal, after Ctrl-C (130), SIGTERM (143) or SIGHUP (129)."""
    _ignore_signals()
    if signum == signal.SIGINT:
        print(f"error: interrupted; {INTERRUPTED}", file=sys.stderr)
    else:
        print(f"error: stopped by {signal.Signals(signum).name}; {INTERRUPTED}", file=sys.stderr)
    return 128 + signum


def _ignore_signals() -> None:
    """After an interrupt, a second one must not turn the clean stop into a traceback."""
    for sig in (signal.SIGINT, signal.SIGTERM, signal.SIGHUP):
        signal.signal(sig, signal.SIG_IGN)


def run() -> None:
    """The console entry point: :func:`main`, and after an interrupt an immediate exit.

    Everything that must be saved was committed before ``main`` returned; skipping the
    interpreter's shutdown after Ctrl-C or a signal keeps a half-imported library's exit
    hooks from printing anything or overriding the exit code.
    """
    code = main()
    if code in (129, 130, 143):
        sys.stdout.flush()
        sys.stderr.flush()
        os._exit(code)
    sys.exit(code)


if __name__ == "__main__":
    run()
