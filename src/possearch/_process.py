"""Child processes that die with their parent (a leaf module)."""

from __future__ import annotations

import ctypes
import os
import signal
import sys

PR_SET_PDEATHSIG = 1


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
