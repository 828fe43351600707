"""Where ehss's compiled code is cached on disk, what is there, and how to clear it.

ehss's compiled functions (:func:`ehss.core.jit.njit`) cache under ``$XDG_CACHE_HOME/ehss/numba/
<hash of the compiled sources>`` (``~/.cache/ehss/numba/...``), unless the user chose
``NUMBA_CACHE_DIR``, which keeps priority. The location is set per function, by the cache locator
of ehss's dispatchers (:func:`function_cache`), not through ``numba.config``: importing ehss
leaves where a user's own ``cache=True`` functions go as numba decides. Numba keys its cache on
the defining file only, so a kernel that inlines a law from another file would keep a stale copy
after that file changed; the hash of the sources in the folder name gives any change to a file
holding compiled code a fresh cache, and an unchanged installation reuses its compiled code.

Inside either folder, numba keeps each source folder's compiled functions in a subfolder named
``<folder name>_<SHA-1 of the folder's absolute path>`` (numba's locators): one index file
(``.nbi``) per compiled function and one data file (``.nbc``) per compiled signature. Where the
numba installed lacks the locator machinery ehss builds on (:func:`own_location` False), ehss's
functions cache where numba puts any function (``__pycache__`` next to the sources), and this
module reports and clears that.

Everything here reads the environment when called (not numba's configuration), so it reports
the cache a fresh ``ehss`` process would use.
"""

from __future__ import annotations

import functools
import hashlib
import os
import shutil
from dataclasses import dataclass, field
from pathlib import Path

__all__ = ["CacheEntry", "CacheInfo", "cache_entries", "cache_info", "clear_cache",
           "function_cache", "is_cold", "own_location", "source_hash"]

_PACKAGE = Path(__file__).resolve().parents[1]  # the ehss package


@functools.cache
def source_hash() -> str:
    """sha256[:16] of the numba version and of every file of ehss that holds compiled code or
    declares the slots and codes it is compiled against (their offsets are constants of the
    compiled code): the name of this installation's cache folder."""
    import numba

    h = hashlib.sha256(numba.__version__.encode())
    for p in sorted(_PACKAGE.rglob("*.py")):
        text = p.read_bytes()
        marks = (b"@law", b"@inline_law", b"@njit", b"declare(", b"codes(")
        rel = p.relative_to(_PACKAGE).as_posix()
        if any(m in text for m in marks) or rel in ("core/layout.py", "core/slots.py"):
            h.update(str(p.relative_to(_PACKAGE)).encode())
            h.update(text)
    return h.hexdigest()[:16]


def _user_dir() -> Path | None:
    value = os.environ.get("NUMBA_CACHE_DIR")
    return Path(value) if value else None


def default_root() -> Path:
    """``$XDG_CACHE_HOME/ehss/numba`` (``~/.cache/ehss/numba``): ehss's own cache folder."""
    base = Path(os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache")
    return base / "ehss" / "numba"


# ------------------------------------------------------- the locator of ehss's dispatchers
@functools.cache
def _function_cache_class():
    """numba's ``FunctionCache`` with a locator list that puts ehss's own folder right after
    the user's ``NUMBA_CACHE_DIR`` (and numba's usual locators after it, for a folder that is
    not writable); None where numba lacks these private classes (ehss then caches where
    numba puts any function)."""
    try:
        from numba.core.caching import (  # private numba API, guarded
            CompileResultCacheImpl,
            FunctionCache,
            _CacheLocator,
            _SourceFileBackedLocatorMixin,
        )
    except ImportError:
        return None
    numba_locators = list(CompileResultCacheImpl._locator_classes)
    user = [i for i, c in enumerate(numba_locators) if "UserProvided" in c.__name__]
    if not user:  # no locator for NUMBA_CACHE_DIR: ehss's folder could not come after it
        return None

    class EhssCacheLocator(_SourceFileBackedLocatorMixin, _CacheLocator):
        """``default_root() / source_hash() / <folder name>_<SHA-1 of its path>``."""

        def __init__(self, py_func, py_file):
            self._py_file = py_file
            self._lineno = py_func.__code__.co_firstlineno
            self._cache_path = str(default_root() / source_hash()
                                   / self.get_suitable_cache_subpath(py_file))

        def get_cache_path(self):
            return self._cache_path

    class EhssCacheImpl(CompileResultCacheImpl):
        _locator_classes = [*numba_locators[:user[0] + 1], EhssCacheLocator,
                            *numba_locators[user[0] + 1:]]

    class EhssFunctionCache(FunctionCache):
        _impl_class = EhssCacheImpl

    return EhssFunctionCache


def own_location() -> bool:
    """Whether ehss's functions cache in ehss's own folder (False: numba lacks the locator
    machinery, and they cache where numba puts any function)."""
    return _function_cache_class() is not None


def function_cache(py_func):
    """The disk cache of one of ehss's compiled functions (what numba's
    ``Dispatcher.enable_caching`` would set, with ehss's locator), or None for numba's own."""
    cls = _function_cache_class()
    return None if cls is None else cls(py_func)


# --------------------------------------------------------------------------- reporting
def current_dir() -> Path:
    """The folder this installation's compiled code is cached in (without ehss's locator: the
    package folder, whose ``__pycache__`` folders numba uses)."""
    user = _user_dir()
    if user is not None:
        return user
    if not own_location():
        return _PACKAGE
    return default_root() / source_hash()


def _package_subdirs(base: Path) -> list[Path]:
    """The subfolders numba writes ehss's compiled functions to inside ``base``."""
    dirs = sorted({p.parent for p in _PACKAGE.rglob("*.py")})
    if base == _PACKAGE and _user_dir() is None and not own_location():
        return [d / "__pycache__" for d in dirs]
    return [base / f"{d.name}_{hashlib.sha1(str(d).encode()).hexdigest()}" for d in dirs]


def _files(folder: Path) -> list[Path]:
    """The files in ``folder``; in a ``__pycache__``, numba's only (not Python's ``.pyc``)."""
    if not folder.is_dir():
        return []
    numba_only = folder.name == "__pycache__"
    return [p for p in folder.rglob("*")
            if p.is_file() and (not numba_only or p.suffix in (".nbi", ".nbc"))]


def _chosen_by() -> str:
    if _user_dir() is not None:
        return "NUMBA_CACHE_DIR"
    return "default" if own_location() else "numba's default"


def is_cold() -> bool:
    """True when no compiled function of ehss is cached for this installation yet (the next
    run compiles its kernels)."""
    return not any(any(d.glob("*.nbi")) for d in _package_subdirs(current_dir()) if d.is_dir())


@dataclass
class CacheInfo:
    """What :func:`cache_info` found."""

    location: Path  #: the folder this installation uses
    chosen_by: str  #: 'NUMBA_CACHE_DIR', 'default' or "numba's default" (no own locator)
    functions: int  #: compiled functions (index files) of ehss there
    files: int  #: files of ehss there (index and data)
    bytes: int  #: their size
    cold: bool  #: nothing compiled yet
    stale: list[Path] = field(default_factory=list)  #: caches of other ehss sources
    stale_bytes: int = 0

    def to_json(self) -> dict:
        return {"location": str(self.location), "chosen_by": self.chosen_by,
                "functions": self.functions, "files": self.files, "bytes": self.bytes,
                "cold": self.cold, "stale_folders": [str(p) for p in self.stale],
                "stale_bytes": self.stale_bytes}


@dataclass
class CacheEntry:
    """One compiled function of ehss in the cache (:func:`cache_entries`)."""

    name: str  #: ``<package folder>/<module>.<qualified name>`` (a specialised copy's name ends
    #: in its tag, ``__<hash>``)
    signatures: int  #: compiled signatures (data files)
    bytes: int  #: size of its index and data files
    modified: float  #: when it was last written (POSIX time)

    def to_json(self) -> dict:
        return {"name": self.name, "signatures": self.signatures, "bytes": self.bytes,
                "modified": self.modified}


def cache_entries() -> list[CacheEntry]:
    """The compiled functions of this installation's cache, one entry per index file (numba's
    ``<module>.<qualified name>-<line>.py<version>.nbi``), largest first."""
    out = []
    for d in _package_subdirs(current_dir()):
        files = _files(d)
        folder = d.name.rsplit("_", 1)[0] if d.name != "__pycache__" else d.parent.name
        for index in (f for f in files if f.suffix == ".nbi"):
            base = index.name[: -len(".nbi")]
            data = [f for f in files if f.suffix == ".nbc" and f.name.startswith(base + ".")]
            size = index.stat().st_size + sum(f.stat().st_size for f in data)
            stamp = max(f.stat().st_mtime for f in [index, *data])
            out.append(CacheEntry(f"{folder}/{base.rsplit('-', 1)[0]}", len(data), size, stamp))
    return sorted(out, key=lambda e: (-e.bytes, e.name))


def cache_info() -> CacheInfo:
    """The cache of this installation (its size and entries) and, under ehss's own cache
    folder, the caches left by other versions of the sources."""
    here = current_dir()
    files = [f for d in _package_subdirs(here) for f in _files(d)]
    info = CacheInfo(location=here,
                     chosen_by=_chosen_by(),
                     functions=sum(f.suffix == ".nbi" for f in files), files=len(files),
                     bytes=sum(f.stat().st_size for f in files), cold=is_cold())
    if _chosen_by() == "default" and default_root().is_dir():
        info.stale = sorted(p for p in default_root().iterdir() if p.is_dir() and p != here)
        info.stale_bytes = sum(f.stat().st_size for p in info.stale for f in _files(p))
    return info


def clear_cache() -> tuple[int, int]:
    """Remove ehss's compiled code; returns (files, bytes) removed.

    With the default location, all of ``~/.cache/ehss/numba`` goes (this version's cache and
    those of other versions). With ``NUMBA_CACHE_DIR``, only ehss's subfolders there go: the
    user's other numba caches in that folder stay. Without ehss's own locator, numba's files
    in the package's ``__pycache__`` folders go (Python's ``.pyc`` files stay)."""
    chosen = _chosen_by()
    if chosen == "default":
        targets = [default_root()]
    else:
        targets = _package_subdirs(current_dir())
    n = size = 0
    for t in targets:
        found = _files(t)
        n += len(found)
        size += sum(f.stat().st_size for f in found)
        if t.name == "__pycache__":
            for f in found:
                f.unlink()
        elif t.is_dir():
            shutil.rmtree(t)
    return n, size
