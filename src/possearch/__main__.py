"""``python -m possearch``: the command line; a Ctrl-C while it loads is one line too."""

import os
import signal
import sys


def _interrupted_while_loading(signum: int, frame: object) -> None:
    sys.stderr.write("error: interrupted; every finished run is saved (continue with --resume)\n")
    sys.stderr.flush()
    os._exit(130)


if signal.getsignal(signal.SIGINT) is signal.default_int_handler:
    signal.signal(signal.SIGINT, _interrupted_while_loading)  # until the CLI takes over

from possearch.cli import run  # noqa: E402

run()
