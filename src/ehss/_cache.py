"""Where ehss's compiled code is cached on disk, what is there, and how to clear it.

:mod:`ehss._jit` points numba's cache at ``$XDG_CACHE_HOME/ehss/numba/<hash of the compiled
sources>`` (``~/.cache/ehss/numba/...``), unless the user chose ``NUMBA_CACHE_DIR``. Inside
either, numba keeps each source folder's compiled functions in a subfolder named
``<folder name>_<SHA-1 of the folder's absolute path>`` (numba's ``_CacheLocator``): one index
file (``.nbi``) per compiled function and one data file (``.nbc``) per compiled signature.

Everything here reads the environment when called (not numba's configuration), so it reports
the cache a fresh ``ehss`` process would use.
"""

from __future__ import annotations

import hashlib
import os
import shutil
from dataclasses import dataclass, field
from pathlib import Path

__all__ = ["CacheInfo", "cache_info", "clear_cache", "is_cold"]

_PACKAGE = Path(__file__).resolve().parent


def _user_dir() -> Path | None:
    value = os.environ.get("NUMBA_CACHE_DIR")
    return Path(value) if value else None


def default_root() -> Path:
    """``$XDG_CACHE_HOME/ehss/numba`` (``~/.cache/ehss/numba``): ehss's own cache folder."""
    base = Path(os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache")
    return base / "ehss" / "numba"


def current_dir() -> Path:
    """The folder this installation's compiled code is cached in."""
    user = _user_dir()
    if user is not None:
        return user
    from ehss._jit import _source_hash

    return default_root() / _source_hash()


def _package_subdirs(base: Path) -> list[Path]:
    """The subfolders numba writes ehss's compiled functions to inside ``base``."""
    dirs = sorted({p.parent for p in _PACKAGE.rglob("*.py")})
    return [base / f"{d.name}_{hashlib.sha1(str(d).encode()).hexdigest()}" for d in dirs]


def _files(folder: Path) -> list[Path]:
    return [p for p in folder.rglob("*") if p.is_file()] if folder.is_dir() else []


def is_cold() -> bool:
    """True when no compiled function of ehss is cached for this installation yet (the next
    run compiles its kernels)."""
    return not any(any(d.glob("*.nbi")) for d in _package_subdirs(current_dir()) if d.is_dir())


@dataclass
class CacheInfo:
    """What :func:`cache_info` found."""

    location: Path  #: the folder this installation uses
    chosen_by: str  #: 'NUMBA_CACHE_DIR' or 'default'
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


def cache_info() -> CacheInfo:
    """The cache of this installation (its size and entries) and, under ehss's own cache
    folder, the caches left by other versions of the sources."""
    here = current_dir()
    files = [f for d in _package_subdirs(here) for f in _files(d)]
    info = CacheInfo(location=here,
                     chosen_by="NUMBA_CACHE_DIR" if _user_dir() is not None else "default",
                     functions=sum(f.suffix == ".nbi" for f in files), files=len(files),
                     bytes=sum(f.stat().st_size for f in files), cold=is_cold())
    if _user_dir() is None and default_root().is_dir():
        info.stale = sorted(p for p in default_root().iterdir() if p.is_dir() and p != here)
        info.stale_bytes = sum(f.stat().st_size for p in info.stale for f in _files(p))
    return info


def clear_cache() -> tuple[int, int]:
    """Remove ehss's compiled code; returns (files, bytes) removed.

    With the default location, all of ``~/.cache/ehss/numba`` goes (this version's cache and
    those of other versions). With ``NUMBA_CACHE_DIR``, only ehss's subfolders there go: the
    user's other numba caches in that folder stay."""
    user = _user_dir()
    targets = _package_subdirs(user) if user is not None else [default_root()]
    n = size = 0
    for t in targets:
        if t.is_dir():
            found = _files(t)
            n += len(found)
            size += sum(f.stat().st_size for f in found)
            shutil.rmtree(t)
    return n, size
