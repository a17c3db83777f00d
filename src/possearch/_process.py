"""Child processes: how possearch forks them and what signals they are born with (a leaf).

Every forked helper of possearch (an experiment's workers, the report's table and figure
children, the painter of ``possearch run``, the warm-up's compiling child) is born with the
same dispositions and dies with its parent:

- Ctrl-C (SIGINT) is the parent's to handle: a child ignores it (the parent cancels what is
  pending, waits for what runs, and prints one line);
- SIGTERM and SIGHUP end a child at once (the parent's handlers, inherited through fork,
  are reset): the parent's ``terminate()`` must stop a helper at any moment;
- the kernel kills a child when its parent dies, however it dies (:func:`die_with_parent`),
  so a ``kill -9`` of the command leaves no orphan.
"""

from __future__ import annotations

import ctypes
import multiprocessing
import os
import signal
import sys
from collections.abc import Iterator
from contextlib import contextmanager
from typing import Any

PR_SET_PDEATHSIG = 1

#: the dispositions a child is born with (see the module's docstring)
CHILD_SIGNALS = {signal.SIGTERM: signal.SIG_DFL, signal.SIGHUP: signal.SIG_DFL,
                 signal.SIGINT: signal.SIG_IGN}  # fmt: skip


def die_with_parent(parent: int) -> None:
    """Make this (forked) process die with ``parent``, however the parent dies: on Linux the
    kernel sends it SIGKILL when the parent exits (prctl PR_SET_PDEATHSIG), so a ``kill -9``
    of the parent leaves no orphan; a parent already gone before that call is caught by the
    ``getppid`` check."""
    if sys.platform.startswith("linux"):
        try:
            ctypes.CDLL(None, use_errno=True).prctl(PR_SET_PDEATHSIG, signal.SIGKILL)
        except (OSError, AttributeError):
            pass
    if os.getppid() != parent:
        os._exit(0)


def become_child(parent: int) -> None:
    """What a forked child does first: die with ``parent``, take :data:`CHILD_SIGNALS` (a
    pool's initializer, a bare fork's first lines)."""
    die_with_parent(parent)
    for sig, disposition in CHILD_SIGNALS.items():
        signal.signal(sig, disposition)


@contextmanager
def born_as_children() -> Iterator[None]:
    """Fork inside this block and the children are born with :data:`CHILD_SIGNALS` (no
    window in which the parent could terminate a child that still runs its handlers); the
    parent's own are restored after."""
    saved = {sig: signal.signal(sig, disposition) for sig, disposition in CHILD_SIGNALS.items()}
    try:
        yield
    finally:
        for sig, handler in saved.items():
            signal.signal(sig, handler)


def fork_context() -> Any | None:
    """multiprocessing's ``fork`` context, or None where there is no fork (not Linux or
    macOS): the callers then do the work in this process, in turn."""
    if "fork" not in multiprocessing.get_all_start_methods():
        return None
    return multiprocessing.get_context("fork")
