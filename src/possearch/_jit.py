"""numba for possearch's kernels, with a cache that is correct when kernels span files.

numba's on-disk cache keys each compiled function by the source of the file that defines it
alone. A driver in one file (``planning/_search.py``) that inlines a belief's overloads from
another (``belief/_kernels.py``) would then load a stale machine-code version after the
second file changed. Every kernel module of possearch imports :func:`njit` and
:func:`overload` from here; importing this module puts, in front of numba's own cache
locators, locators that stamp a possearch function with a hash of **every** possearch module
that defines compiled functions (an ``@njit`` or ``@overload``; about 10 small files, read
once per process). Any change to any kernel file then recompiles every kernel, the safe
direction; functions of other packages keep numba's behaviour.

A compiled belief from outside passes its own record (a NamedTuple defined in its package)
to possearch's drivers, which inline its overloads (``cell_gain`` ...). Such a specialisation
is **not cached**: numba's index of a function pickles every signature it holds, so one entry
with a record from another package would make the index unreadable wherever that package is
not installed (every possearch process there would fail to load the function). The drivers
are compiled for it in each process instead (seconds, once per process), and possearch's own
entries stay what they are, whatever is installed beside it.
"""

from __future__ import annotations

import hashlib
import pickle
from functools import lru_cache
from pathlib import Path
from typing import Any

import numba
import numpy as np
from numba import njit, typeof, types
from numba.core import caching
from numba.extending import overload

__all__ = ["PACKAGE", "c_vector", "compiled_for", "njit", "overload", "package_stamp", "typeof",
           "types"]  # fmt: skip

#: the directory of the possearch package
PACKAGE = Path(__file__).resolve().parent


@lru_cache(maxsize=1)
def package_stamp() -> str:
    """sha256 over the path and contents of every possearch module that defines compiled
    functions (an ``@njit`` or ``@overload``), and of this one."""
    h = hashlib.sha256(numba.__version__.encode())
    for path in sorted(PACKAGE.rglob("*.py")):
        data = path.read_bytes()
        if b"@njit" in data or b"@overload" in data or path.name == "_jit.py":
            h.update(path.relative_to(PACKAGE).as_posix().encode() + b"\0" + data + b"\0")
    return h.hexdigest()


def _outside_records(sig: Any) -> list[type]:
    """The record classes from outside possearch a signature holds (NamedTuples, nested)."""
    found: list[type] = []

    def visit(t: Any) -> None:
        cls = getattr(t, "instance_class", None)
        if isinstance(t, types.BaseNamedTuple) and cls is not None:
            if not str(getattr(cls, "__module__", "")).startswith("possearch"):
                found.append(cls)
            for sub in getattr(t, "types", ()):
                visit(sub)

    for t in sig if isinstance(sig, tuple) else getattr(sig, "args", ()):
        visit(t)
    return found


def _inside(py_file: str) -> bool:
    try:
        return Path(py_file).resolve().is_relative_to(PACKAGE)
    except OSError:  # pragma: no cover - a placeholder file name
        return False


def _locator(base: type) -> type:
    class PackageLocator(base):  # type: ignore[misc, valid-type]
        """numba's ``{base}`` for possearch's files, stamped by the whole package."""

        def get_source_stamp(self):
            return ("possearch", package_stamp())

        @classmethod
        def from_function(cls, py_func, py_file):
            if not _inside(py_file):
                return None
            return super().from_function(py_func, py_file)

    PackageLocator.__name__ = PackageLocator.__qualname__ = f"Possearch{base.__name__}"
    return PackageLocator


def _install_outside_rule() -> None:
    """possearch's functions: a signature that holds a record from outside is neither loaded
    from the cache nor saved to it (see the module's docstring)."""
    cache_cls = caching.Cache
    if getattr(cache_cls.load_overload, "_possearch", False):
        return
    load, save = cache_cls.load_overload, cache_cls.save_overload

    def ours(self: Any) -> bool:
        return type(self._impl.locator).__name__.startswith("Possearch")

    def load_overload(self: Any, sig: Any, target_context: Any) -> Any:
        if ours(self) and _outside_records(sig):
            return None
        return load(self, sig, target_context)

    def save_overload(self: Any, sig: Any, data: Any) -> None:
        if ours(self) and _outside_records(sig):
            return
        save(self, sig, data)

    load_overload._possearch = True  # type: ignore[attr-defined]
    cache_cls.load_overload = load_overload  # type: ignore[method-assign]
    cache_cls.save_overload = save_overload  # type: ignore[method-assign]


def _install_readable_index() -> None:
    """possearch's cache indexes: one that cannot be unpickled (it names a class that moved,
    or a package no longer installed) is an empty index, compiled again and overwritten,
    where numba would raise from deep inside its cache (and fail every command)."""
    cls = caching.IndexDataCacheFile
    if getattr(cls._load_index, "_possearch", False):
        return
    original = cls._load_index

    def _load_index(self: Any) -> Any:
        try:
            return original(self)
        except (AttributeError, ImportError, EOFError, ValueError, pickle.UnpicklingError):
            stamp = getattr(self, "_source_stamp", None)
            if isinstance(stamp, tuple) and stamp[:1] == ("possearch",):
                return {}
            raise

    _load_index._possearch = True  # type: ignore[attr-defined]
    cls._load_index = _load_index  # type: ignore[method-assign]


def compiled_for(dispatcher: Any, args: tuple) -> Any:
    """The compiled entry point of ``dispatcher`` for exactly the numba types of ``args``
    (after a call of ``dispatcher`` with them has compiled or loaded it), or None.

    numba's dispatcher types every argument at every call; a NamedTuple (a curve's form, the
    grid's) costs 0.5-1.2 us of it, a 20-argument kernel's call about 3 us, a fifth of a
    scan's accounting. A caller whose arguments keep their types for its lifetime (its own
    tables and maps) calls the entry point directly, checking with :func:`c_vector` the
    arrays that come from outside, and calls the dispatcher whenever a check fails."""
    try:
        key = tuple(dispatcher.typeof_pyval(a) for a in args)
    except Exception:  # noqa: BLE001 - an argument numba cannot type: the dispatcher decides
        return None
    found = dispatcher.overloads.get(key)
    return None if found is None else found.entry_point


def c_vector(a: Any, dtype: Any, ndim: int = 1) -> bool:
    """``a`` is an ``ndim``-d, C-contiguous, aligned and writeable ndarray of ``dtype``: the
    numba type an entry point of :func:`compiled_for` was bound to for an array from
    outside."""
    return type(a) is np.ndarray and a.dtype == dtype and a.ndim == ndim and a.flags.carray


def _install() -> None:
    _install_outside_rule()
    _install_readable_index()
    impl = getattr(caching, "CacheImpl", None) or caching._CacheImpl
    if any(getattr(c, "__name__", "").startswith("Possearch") for c in impl._locator_classes):
        return
    bases = []
    for name in ("UserProvidedCacheLocator", "InTreeCacheLocator", "UserWideCacheLocator"):
        cls = getattr(caching, name, None) or getattr(caching, "_" + name)
        bases.append(_locator(cls))
    impl._locator_classes = [*bases, *impl._locator_classes]


_install()
