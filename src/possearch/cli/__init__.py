"""Command line: parse, build a config, call the library, write files. No science here.

Every user error prints one line ``error: <key>: <what> (got <value>; expected <rule>)``
and exits with code 2. Each command imports what it needs when it runs, so that
``possearch presets`` or ``--help`` do not load numba and the kernels (startup time, not
import cycles: the package has none, ``tests/test_core.py`` checks).

One module per command (``run``, ``plan``, ``experiment``, ``sweep``, ``report``, ``live``,
``simulate``, ``view``, ``info``), each with its arguments (``add_parser_*``) beside it;
the shared options, checks and signal handling in ``_options``, ``_common`` and
``_signals``.
"""

from __future__ import annotations

import argparse
import os
import signal
import sqlite3
import sys
from collections.abc import Sequence
from typing import NoReturn

from possearch.cli._common import _painter, load_scenario
from possearch.cli._options import _Parser
from possearch.cli._signals import (
    _PENDING,
    INTERRUPTED,
    Terminated,
    _on_signal,
    _stopped,
    _unraisable,
    raise_pending,
)
from possearch.cli.experiment import add_parser_experiment, cmd_experiment
from possearch.cli.info import add_parser_info, cmd_config, cmd_methods, cmd_presets
from possearch.cli.live import add_parser_live, cmd_live
from possearch.cli.plan import add_parser_plan, cmd_plan
from possearch.cli.report import (
    add_parser_compare,
    add_parser_repair,
    add_parser_report,
    cmd_compare,
    cmd_repair,
    cmd_report,
)
from possearch.cli.run import add_parser_run, cmd_run
from possearch.cli.simulate import add_parser_simulate, cmd_simulate
from possearch.cli.sweep import add_parser_sweep, cmd_sweep
from possearch.cli.view import add_parser_view, cmd_view
from possearch.errors import PossearchError
from possearch.version import __version__

__all__ = [
    "Terminated",
    "_painter",
    "build_parser",
    "load_scenario",
    "main",
    "raise_pending",
    "run",
]


def build_parser() -> argparse.ArgumentParser:
    p = _Parser(
        prog="possearch",
        description="Autonomous area search for targets with a partly known sensor "
        "(possibilistic and Bayesian search; Chen, Ristic & Kim 2024).",
    )
    p.add_argument("--version", action="version", version=f"possearch {__version__}")
    sub = p.add_subparsers(dest="command", required=True, parser_class=_Parser)
    add_parser_run(sub)
    add_parser_plan(sub)
    add_parser_experiment(sub)
    add_parser_sweep(sub)
    add_parser_report(sub)
    add_parser_repair(sub)
    add_parser_compare(sub)
    add_parser_live(sub)
    add_parser_simulate(sub)
    add_parser_view(sub)
    add_parser_info(sub)
    return p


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
    exit_without_teardown(code)


def exit_without_teardown(code: int) -> NoReturn:
    """Exit with ``code`` without the interpreter's teardown once everything is written.

    Freeing numba's and matplotlib's modules one object at a time takes 100-150 ms, a tenth
    of a warm ``possearch run`` (measured: benchmarks/performance.py). Everything possearch
    writes is closed before :func:`main` returns; here the standard streams are flushed and
    every ``atexit`` handler runs (logging, multiprocessing, Dask, a package's own), in
    their order, and only then does the process end (the idiom of skipping the final
    collection, with the handlers kept). With another thread alive, or a stream that cannot
    be flushed, the normal exit."""
    import atexit
    import threading

    if threading.active_count() == 1:
        if not _flushed():
            sys.exit(code)
        atexit._run_exitfuncs()
        _flushed()
        os._exit(code)
    sys.exit(code)


def _flushed() -> bool:
    """Flush the standard streams (a closed or missing one is skipped); False if one fails."""
    ok = True
    for stream in (sys.stdout, sys.stderr):
        try:
            if stream is not None and not stream.closed:
                stream.flush()
        except (OSError, ValueError, AttributeError):
            ok = False
    return ok
