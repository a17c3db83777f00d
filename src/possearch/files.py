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
import stat
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

from possearch.errors import ExperimentError

MiB = 2**20
#: the most bytes possearch reads of each kind of input file (stated in the refusal)
CONFIG_BYTES = 4 * MiB  # a TOML config or sweep grid
GEOJSON_BYTES = 64 * MiB
ARRAY_BYTES = 1024 * MiB  # a .npy mask or prior
RASTER_BYTES = 1024 * MiB
HISTORY_BYTES = 1024 * MiB  # a run's history.npz, as the viewer reads it
#: the deepest nesting of arrays and tables a JSON or TOML input may have
MAX_NESTING = 64


class InputFileError(Exception):
    """An input file cannot be read as asked: ``problem`` says why, in a phrase (the caller
    names the key or option it came from)."""

    def __init__(self, problem: str) -> None:
        super().__init__(problem)
        self.problem = problem


def regular_size(path: str | Path, limit: int) -> int:
    """The size of ``path`` if it is a regular file (symlinks followed) of at most ``limit``
    bytes; else :class:`InputFileError` (a device such as ``/dev/zero``, a FIFO or a
    directory is never read: it could be endless)."""
    try:
        st = os.stat(path)
    except FileNotFoundError:
        raise InputFileError("file not found") from None
    except OSError as exc:
        raise InputFileError(f"cannot read file ({exc.strerror or exc})") from None
    if stat.S_ISDIR(st.st_mode):
        raise InputFileError("is a directory, not a file")
    if not stat.S_ISREG(st.st_mode):
        raise InputFileError("not a regular file (a device, FIFO or socket is not read)")
    if st.st_size > limit:
        raise InputFileError(f"{st.st_size} bytes, over the {_size(limit)} limit for this file")
    return st.st_size


def read_input(path: str | Path, limit: int) -> bytes:
    """The bytes of a regular input file of at most ``limit`` bytes (checked before and
    while reading: a file that grows is cut off at the bound, not read to the end)."""
    regular_size(path, limit)
    try:
        with open(path, "rb") as fh:
            data = fh.read(limit + 1)
    except OSError as exc:
        raise InputFileError(f"cannot read file ({exc.strerror or exc})") from None
    if len(data) > limit:
        raise InputFileError(f"over the {_size(limit)} limit for this file")
    return data


def hash_input(h: Any, path: str | Path, limit: int) -> None:
    """Feed a regular input file of at most ``limit`` bytes to the hash ``h``, a MiB at a
    time."""
    regular_size(path, limit)
    seen = 0
    try:
        with open(path, "rb") as fh:
            while chunk := fh.read(MiB):
                seen += len(chunk)
                if seen > limit:
                    raise InputFileError(f"over the {_size(limit)} limit for this file")
                h.update(chunk)
    except OSError as exc:
        raise InputFileError(f"cannot read file ({exc.strerror or exc})") from None


def check_nesting(text: str) -> None:
    """:class:`InputFileError` if ``text`` nests arrays or tables deeper than
    :data:`MAX_NESTING` (see :func:`nesting`)."""
    if nesting(text) > MAX_NESTING:
        raise InputFileError(f"nested deeper than {MAX_NESTING} levels of arrays or tables")


def read_input_text(path: str | Path, limit: int) -> str:
    """:func:`read_input` decoded as UTF-8."""
    try:
        return read_input(path, limit).decode("utf-8")
    except UnicodeDecodeError as exc:
        raise InputFileError(f"not UTF-8 text ({exc.reason} at byte {exc.start})") from None


def _size(n: int) -> str:
    return f"{n // MiB} MiB" if n >= MiB and n % MiB == 0 else f"{n} bytes"


def nesting(text: str) -> int:
    """The deepest nesting of ``[`` and ``{`` in a JSON or TOML text, outside strings and
    comments (TOML's basic, literal and multi-line strings; ``#`` to the end of a line),
    found in one pass before a recursive parser sees it."""
    depth = deepest = 0
    i, n = 0, len(text)
    while i < n:
        ch = text[i]
        if ch in "\"'":
            triple = text.startswith(ch * 3, i)
            end = ch * 3 if triple else ch
            i += len(end)
            while i < n:
                if ch == '"' and text[i] == "\\":
                    i += 2
                    continue
                if text.startswith(end, i):
                    i += len(end)
                    break
                if not triple and text[i] == "\n":  # an unclosed one-line string ends here
                    break
                i += 1
            continue
        if ch == "#":
            j = text.find("\n", i)
            i = n if j < 0 else j
            continue
        if ch in "[{":
            depth += 1
            deepest = max(deepest, depth)
        elif ch in "]}":
            depth = max(0, depth - 1)
        i += 1
    return deepest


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


def refuse_overwrite(path: Path, ours: Callable[[Path], bool], force: bool = False) -> None:
    """Refuse (one :class:`ExperimentError` line) to write ``path`` where something other
    than a regular file is (a device, a directory, a symlink: never written through or
    replaced), or a regular file that ``ours`` does not recognise as a possearch output,
    unless ``force`` (which still refuses anything but a regular file or a symlink)."""
    if path.is_symlink():
        if force:
            return
        raise ExperimentError(f"{path}: is a symbolic link; not replaced (pass --force to)")
    if not path.exists():
        return
    if not path.is_file():
        raise ExperimentError(f"{path}: exists and is not a regular file; not written")
    if force or ours(path):
        return
    raise ExperimentError(
        f"{path}: exists and was not written by possearch; not overwritten (pass --force to)"
    )


def starts_with(marker: bytes, within: int = 4096) -> Callable[[Path], bool]:
    """``ours`` for :func:`refuse_overwrite`: the file holds ``marker`` in its first bytes."""

    def check(path: Path) -> bool:
        try:
            with open(path, "rb") as fh:
                return marker in fh.read(within)
        except OSError:
            return False

    return check


def same_file(a: Path, b: Path) -> bool:
    """Whether two paths name one file or directory (resolved; False if either is missing)."""
    try:
        return a.resolve() == b.resolve() or os.path.samefile(a, b)
    except OSError:
        return False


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
