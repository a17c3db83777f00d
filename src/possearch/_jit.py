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
to possearch's drivers, which inline its overloads (``cell_gain`` ...). A driver's cache entry
for a signature that holds such a record is keyed, besides, by a hash of the file that defines
the record's class and of the kernel modules the installed packages name in the entry-point
group ``possearch.kernels`` (``name = "module"``; read, not imported): when they change, those
entries are compiled again, and possearch's own entries are untouched (no other process's
cache is invalidated by an outside package being installed or not). The cache directories are
numba's own (``__pycache__`` beside the source, else the user-wide cache, or
``NUMBA_CACHE_DIR`` when it is set).
"""

from __future__ import annotations

import hashlib
import sys
from functools import lru_cache
from pathlib import Path
from typing import Any

import numba
from numba import njit, typeof, types
from numba.core import caching
from numba.extending import overload

__all__ = ["PACKAGE", "njit", "overload", "package_stamp", "typeof", "types"]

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


@lru_cache(maxsize=1)
def outside_kernel_files() -> tuple[tuple[str, Path], ...]:
    """``(module, file)`` of each kernel module installed packages declare in the entry-point
    group ``possearch.kernels`` (the module is found, not imported: its parent package is); a
    module that cannot be found is left out (its own import fails where it is used)."""
    import importlib.util
    from importlib.metadata import entry_points

    out = []
    for ep in sorted(entry_points(group="possearch.kernels"), key=lambda e: e.value):
        try:
            spec = importlib.util.find_spec(ep.value)
        except (ImportError, ValueError):
            continue
        if spec is not None and spec.origin and spec.origin.endswith(".py"):
            out.append((ep.value, Path(spec.origin)))
    return tuple(out)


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


def _outside_stamp(records: list[type]) -> str:
    h = hashlib.sha256()
    files = {Path(sys.modules[c.__module__].__file__ or "") for c in records
             if c.__module__ in sys.modules}  # fmt: skip
    files |= {p for _, p in outside_kernel_files()}
    for data in sorted(f.read_bytes() for f in files if f.is_file()):  # contents, not paths
        h.update(data + b"\0")
    return h.hexdigest()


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


def _install_index_key() -> None:
    """possearch's functions: a signature that holds a record from outside is keyed by
    :func:`_outside_stamp` too."""
    cache_cls = caching.Cache
    if getattr(cache_cls._index_key, "_possearch", False):
        return
    original = cache_cls._index_key

    def _index_key(self: Any, sig: Any, codegen: Any) -> Any:
        key = original(self, sig, codegen)
        if type(self._impl.locator).__name__.startswith("Possearch"):
            records = _outside_records(sig)
            if records:
                key = (*key, ("outside", _outside_stamp(records)))
        return key

    _index_key._possearch = True  # type: ignore[attr-defined]
    cache_cls._index_key = _index_key  # type: ignore[method-assign]


def _install() -> None:
    _install_index_key()
    impl = getattr(caching, "CacheImpl", None) or caching._CacheImpl
    if any(getattr(c, "__name__", "").startswith("Possearch") for c in impl._locator_classes):
        return
    bases = []
    for name in ("UserProvidedCacheLocator", "InTreeCacheLocator", "UserWideCacheLocator"):
        cls = getattr(caching, name, None) or getattr(caching, "_" + name)
        bases.append(_locator(cls))
    impl._locator_classes = [*bases, *impl._locator_classes]


_install()
