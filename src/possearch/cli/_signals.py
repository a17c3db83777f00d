"""SIGINT, SIGTERM and SIGHUP in the command line: recorded, raised at safe points, one line
at the end."""

from __future__ import annotations

import signal
import sys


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
