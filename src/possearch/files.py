"""Files that a failure cannot leave half-written, and one owner per output directory.

A leaf module. Every output is written to a temporary name in its own directory and
renamed into place (``os.replace``, atomic on POSIX): a full disk or a kill leaves the
earlier file whole, and a planted symlink is replaced, never written through. An output
directory is held with an exclusive ``flock`` on the directory itself for the whole
command, so nothing is left behind, and a second command on it is refused with the pid
of the holder (read from ``/proc/locks``).
"""

from __future__ import annotations

import contextlib
import fcntl
import os
from collections.abc import Callable, Iterator
from pathlib import Path

from possearch.errors import ExperimentError


@contextlib.contextmanager
def atomic_target(path: Path) -> Iterator[Path]:
    """A temporary path beside ``path`` (same suffix, for writers that read it), renamed
    onto ``path`` when the block succeeds and removed when it fails."""
    tmp = path.with_name(f".{path.stem}.{os.getpid()}.tmp{path.suffix}")
    try:
        yield tmp
        os.replace(tmp, path)
    except OSError as exc:
        _discard(tmp)
        raise ExperimentError(f"{path}: cannot write ({exc.strerror or exc})") from None
    except BaseException:
        _discard(tmp)
        raise


def atomic_write(path: Path, write: Callable[[Path], object]) -> None:
    """``write(tmp)`` then rename onto ``path`` (see :func:`atomic_target`)."""
    with atomic_target(path) as tmp:
        write(tmp)


def atomic_write_text(path: Path, text: str) -> None:
    atomic_write(path, lambda tmp: tmp.write_text(text, encoding="utf-8"))


def _discard(tmp: Path) -> None:
    with contextlib.suppress(OSError):
        tmp.unlink()


_HELD: dict[str, tuple[int, int]] = {}  # directory -> (fd, depth): re-entrant per process


@contextlib.contextmanager
def own_directory(path: Path) -> Iterator[None]:
    """Hold ``path`` (a directory) exclusively for the block; one line if another has it."""
    key = str(Path(path).resolve())
    if key in _HELD:
        fd, depth = _HELD[key]
        _HELD[key] = (fd, depth + 1)
        try:
            yield
        finally:
            fd, depth = _HELD[key]
            _HELD[key] = (fd, depth - 1)
        return
    try:
        fd = os.open(key, os.O_RDONLY | os.O_DIRECTORY)
    except OSError as exc:
        raise ExperimentError(f"{path}: cannot open ({exc.strerror or exc})") from None
    try:
        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except BlockingIOError:
        os.close(fd)
        pid = _holder(key)
        who = f" (pid {pid})" if pid else ""
        raise ExperimentError(
            f"{path}: in use by another possearch process{who}; wait for it or stop it"
        ) from None
    _HELD[key] = (fd, 1)
    try:
        yield
    finally:
        del _HELD[key]
        os.close(fd)  # closing the only descriptor releases the lock


def _holder(path: str) -> int | None:
    """The pid holding an flock on ``path``, from /proc/locks (Linux), or None."""
    try:
        inode = os.stat(path).st_ino
        with open("/proc/locks", encoding="ascii") as fh:
            for line in fh:
                parts = line.split()
                if "FLOCK" in parts and len(parts) >= 6:
                    pid, where = parts[4], parts[5]
                    if where.rsplit(":", 1)[-1] == str(inode) and pid.isdigit():
                        return int(pid)
    except OSError:
        return None
    return None
