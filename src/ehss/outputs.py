"""Output folders as transactions: a run's folder is visibly complete or visibly not.

A command that writes a folder (``ehss simulate``, ``compare``, ``reproduce``) opens it with
:func:`open_output` and ends with :meth:`OutputRun.commit`:

* opening refuses a folder that holds anything unless ``overwrite=True`` or ``resume=True``;
  with ``overwrite``, the files a previous ehss run listed (in its ``manifest.json``, or in the
  journal of a run that did not finish) are removed, and only those; a folder with files ehss
  did not write is refused;
* while the run writes, the journal ``.ehss-incomplete.json`` (run id, command, configuration
  hash, start time, files) marks the folder as incomplete. Every file goes through
  :func:`atomic_file`: the journal names it before it is written (write-ahead), the data go to
  a temporary name beside it, are flushed to disk and renamed into place, and then the journal
  records the file's size and SHA-256. A kill at any instant leaves each file either whole and
  recorded, or named in the journal as not finished (and removed by ``--overwrite`` or
  ``--resume``); temporary files are removed on errors and signals;
* :meth:`OutputRun.commit` writes ``manifest.json`` last, atomically (temporary name, fsync,
  rename): the run id, the command, the configuration hash, the ehss version, and every file
  with its size and SHA-256; then it removes the journal. A file the journal recorded (its
  SHA-256 read back from disk once it was in place) keeps that SHA-256 when its size, inode,
  modification and change times are still those taken before it was hashed; any other file,
  or one touched since, is hashed again, so the manifest always describes the bytes on disk
  (the commit after Ctrl-C does not re-read a long log);
* ``resume=True`` continues an unfinished run of the same configuration (same command
  options, same ehss version and compiled sources): the files the journal records as whole and
  that still verify are kept (:meth:`OutputRun.finished` tells a command what it need not do
  again), the rest is removed. A folder that already holds the complete run of that
  configuration is left as it is (:attr:`OutputRun.complete`).

So a folder with a ``manifest.json`` and no journal holds exactly one whole run, which
:func:`verify_output` checks; a folder with a journal was interrupted (a kill, a crash).
Files of a run's scratch folder ``.ehss-resume/`` (checkpoints that only serve a resume) are
removed by the commit and are not part of the run.
"""

from __future__ import annotations

import contextlib
import hashlib
import json
import os
import re
import shutil
import threading
import time
import uuid
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path

from ehss._version import __version__
from ehss.errors import ConfigError, EhssError

MANIFEST = "manifest.json"
JOURNAL = ".ehss-incomplete.json"
#: Scratch folder of a run: checkpoints for ``--resume``, removed by the commit.
SCRATCH = ".ehss-resume"
_FORMAT = "ehss-output"
_JOURNAL_KEYS = frozenset({"format", "run_id", "command", "config_sha256", "version",
                           "started", "files"})
_TMP = re.compile(r"^\..+\.\d+(\.\d+)?\.tmp$")  # the temporary names ehss writes under

_lock = threading.RLock()
_active: list[OutputRun] = []  # the open runs; atomic_file records into the one it is under


def sha256_file(path: Path) -> str:
    """The SHA-256 of the file at ``path``, as hex (read in 1 MiB blocks)."""
    h = hashlib.sha256()
    with open(path, "rb") as fh:
        for block in iter(lambda: fh.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


def _signature(st: os.stat_result) -> list[int]:
    """What says a file is the one that was hashed: its size, inode, modification and change
    times. A write, a truncation, a rename over it or a ``touch`` changes one of them (the
    change time cannot be set back from user space), so a file whose signature is unchanged
    still holds the bytes that were hashed."""
    return [st.st_size, st.st_ino, st.st_mtime_ns, st.st_ctime_ns]


_COARSE = getattr(time, "CLOCK_REALTIME_COARSE", None)  # the clock file times are taken on


def _clock_ns() -> int:
    return time.clock_gettime_ns(_COARSE) if _COARSE is not None else time.time_ns()


def _recorded(path: Path) -> dict:
    """The journal's entry of a file written whole: its size and SHA-256, and the signature
    (:func:`_signature`, taken before the hash) that lets the commit reuse the hash.

    A file changed again within the file system's time step of the moment it was hashed
    would keep its signature (the "racy git" problem), so the hash starts only once the clock
    file times are taken on has passed the file's change time (at most a few ms; the writers
    call this off the critical path or once per file). Where that cannot be established (a
    file system with whole-second times) the entry has no signature and the commit hashes the
    file again."""
    st = path.stat()
    sig: list[int] | None = _signature(st)
    if st.st_ctime_ns % 1_000_000_000 == 0 and st.st_mtime_ns % 1_000_000_000 == 0:
        sig = None  # (most likely) whole-second file times: a signature proves nothing
    else:
        give_up = time.monotonic() + 0.05
        while _clock_ns() <= st.st_ctime_ns:
            if time.monotonic() > give_up:  # a clock behind the file times: no signature
                sig = None
                break
            time.sleep(0.0005)
    entry = {"bytes": st.st_size, "sha256": sha256_file(path)}
    if sig is not None:
        entry["stat"] = sig
    return entry


def _fsync(path: Path) -> None:
    with open(path, "rb+") as fh:
        os.fsync(fh.fileno())


def _temporary(path: Path) -> Path:
    return path.with_name(f".{path.name}.{os.getpid()}.{threading.get_ident() % 1000003}.tmp")


@contextlib.contextmanager
def atomic_file(path: str | os.PathLike, *, durable: bool = True) -> Iterator[Path]:
    """Write one file atomically: ``with atomic_file(p) as tmp: write(tmp)``.

    The body writes the whole file to ``tmp`` (a temporary name in the same folder); on
    success it is flushed to disk (``durable``) and renamed to ``path``, so readers see the
    old file or the new one, never a part. On an exception (a signal included) the temporary
    file is removed and ``path`` is left as it was. Missing parent folders are created. Under
    an open :class:`OutputRun` whose folder holds ``path``, the journal names the file before
    it is written and records its size and SHA-256 after.
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    run = _owner(path) if path.name not in (MANIFEST, JOURNAL) else None
    if run is not None:
        run._note(path, None)
    tmp = _temporary(path)
    try:
        yield tmp
        if durable:
            _fsync(tmp)
        os.replace(tmp, path)
    finally:
        with contextlib.suppress(FileNotFoundError):
            tmp.unlink()
    if run is not None:
        run._note(path, _recorded(path))


def write_bytes_atomic(path: str | os.PathLike, data: bytes) -> Path:
    """``data`` at ``path`` through :func:`atomic_file`."""
    path = Path(path)
    with atomic_file(path) as tmp:
        tmp.write_bytes(data)
    return path


def write_text_atomic(path: str | os.PathLike, text: str) -> Path:
    """``text`` (UTF-8) at ``path`` through :func:`atomic_file`."""
    return write_bytes_atomic(path, text.encode("utf-8"))


def write_json_atomic(path: Path, doc: dict) -> None:
    """``doc`` as JSON at ``path``: a temporary file in the same folder, fsync, rename."""
    write_text_atomic(path, json.dumps(doc, indent=1, allow_nan=True) + "\n")


def _owner(path: Path) -> OutputRun | None:
    with _lock:
        for run in reversed(_active):
            try:
                path.resolve().relative_to(run.root)
            except ValueError:
                continue
            return run
    return None


def _listed(folder: Path, doc: dict) -> list[Path]:
    """The files a manifest or journal lists, each inside ``folder`` (refused otherwise)."""
    root = folder.resolve()
    out = []
    for rel in doc.get("files", {}):
        p = (folder / rel).resolve()
        if root not in p.parents:
            raise EhssError(f"{folder}: its manifest lists {rel!r}, outside the folder")
        out.append(p)
    return out


def _read(path: Path) -> dict | None:
    try:
        doc = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return None
    return doc if isinstance(doc, dict) and doc.get("format") == _FORMAT else None


def config_hash(config: object) -> str:
    """What a resume must match: the configuration, the ehss version and the compiled
    sources (a changed law gives a different run)."""
    from ehss.core.cache import source_hash

    text = json.dumps(config, sort_keys=True, default=str)
    return hashlib.sha256(f"{text}\n{__version__}\n{source_hash()}".encode()).hexdigest()


@dataclass
class OutputRun:
    """An open output folder (see the module docstring)."""

    folder: Path
    run_id: str
    command: str
    config_hash: str
    started: float
    #: files a resumed run found whole (relative paths -> size and SHA-256)
    kept: dict = field(default_factory=dict)
    #: True when ``resume`` found the complete run of this configuration: nothing to do
    complete: bool = False
    resumed: bool = False
    #: a command's own entries in the journal (e.g. a study's finished chunks); kept by a resume
    extra: dict = field(default_factory=dict)
    _files: dict = field(default_factory=dict)
    _held: bool = False

    @property
    def root(self) -> Path:
        return self.folder.resolve()

    @property
    def scratch(self) -> Path:
        """The run's scratch folder (checkpoints for a resume; removed by the commit)."""
        return self.folder / SCRATCH

    def finished(self, path: str | os.PathLike) -> bool:
        """Whether ``path`` (inside the folder) was written whole by this run, before a
        resume or since."""
        try:
            rel = Path(path).resolve().relative_to(self.root).as_posix()
        except ValueError:
            return False
        with _lock:
            return self._files.get(rel) is not None

    def record(self, path: str | os.PathLike, **extra) -> None:
        """Record ``path`` (written whole by other means than :func:`atomic_file`) with its
        size and SHA-256, and update the command's own journal entries ``extra``, in one
        atomic journal write."""
        path = Path(path)
        with _lock:
            self.extra.update(extra)
            self._note(path, _recorded(path))

    def update_journal(self, **extra) -> None:
        """Set the command's own journal entries (kept across a resume)."""
        with _lock:
            self.extra.update(extra)
            self._write_journal()

    def reserve(self, *paths: str | os.PathLike) -> None:
        """Name ``paths`` (inside the folder, not yet written by this run) in the journal as
        not finished, in one journal write: their own writes then need no write-ahead
        journal write of their own (see :meth:`hold`). A killed run's journal names them, so
        ``--overwrite`` and ``--resume`` remove whichever exist; a file it already records
        whole is left recorded."""
        with _lock:
            for p in paths:
                self._files.setdefault(Path(p).resolve().relative_to(self.root).as_posix(),
                                       None)
            self._write_journal()

    def hold(self) -> None:
        """From now on until the commit, record the files written whole in memory only, not
        each in a journal write of its own: the end of a run writes several files and then
        commits, and each journal write is an fsync (some 10-50 ms on a loaded machine). A
        file not yet named in the journal is still named before it is written (write-ahead);
        a kill before the commit leaves the held files named as not finished, which
        ``--overwrite`` and ``--resume`` remove (never a file the folder's records do not
        list). :meth:`flush` writes the held records; the commit's manifest records every
        file, rehashed unless unchanged since written."""
        with _lock:
            self._held = True

    def flush(self) -> None:
        """Write the records :meth:`hold` kept in memory to the journal (and stop holding)."""
        with _lock:
            self._held = False
            if self in _active:
                self._write_journal()

    def _note(self, path: Path, entry: dict | None) -> None:
        rel = path.resolve().relative_to(self.root).as_posix()
        with _lock:
            named = rel in self._files and self._files[rel] is None
            self._files[rel] = entry
            if entry is None and named:
                return  # already named as not finished: the journal says so
            if entry is not None and self._held:
                return  # recorded at the flush or the commit
            self._write_journal()

    def _write_journal(self) -> None:
        doc = {**self.extra, "format": _FORMAT, "run_id": self.run_id,
               "command": self.command, "config_sha256": self.config_hash,
               "version": __version__, "started": self.started, "files": dict(self._files)}
        path = self.folder / JOURNAL
        tmp = _temporary(path)
        try:
            tmp.write_text(json.dumps(doc, indent=1) + "\n", encoding="utf-8")
            _fsync(tmp)
            os.replace(tmp, path)
        finally:
            with contextlib.suppress(FileNotFoundError):
                tmp.unlink()

    def commit(self, files=None) -> Path:
        """Remove the scratch folder, write the manifest of ``files`` (paths inside the folder;
        default: every file in it, which :func:`open_output` found empty of anything else)
        last, then drop the journal; returns the manifest's path."""
        shutil.rmtree(self.scratch, ignore_errors=True)
        if files is None:
            files = sorted(p for p in self.folder.rglob("*") if p.is_file()
                           and p.name not in (MANIFEST, JOURNAL) and not _TMP.match(p.name))
        entries = {}
        for f in files:
            p = Path(f)
            rel = p.resolve().relative_to(self.root).as_posix()
            st = p.stat()
            with _lock:
                known = self._files.get(rel)
            if isinstance(known, dict) and known.get("stat") == _signature(st):
                # written by this run (or kept by its resume, which hashed it again) and not
                # touched since: the SHA-256 the journal recorded is that of these bytes
                entries[rel] = {"bytes": st.st_size, "sha256": known["sha256"]}
            else:
                entries[rel] = {"bytes": st.st_size, "sha256": sha256_file(p)}
        doc = {"format": _FORMAT, "run_id": self.run_id, "command": self.command,
               "config_sha256": self.config_hash, "version": __version__,
               "started": self.started, "finished": time.time(), "files": entries}
        self.close()
        path = self.folder / MANIFEST
        write_json_atomic(path, doc)
        (self.folder / JOURNAL).unlink(missing_ok=True)
        return path

    def close(self) -> None:
        """Stop recording files into this run (the commit does it; so does a command that
        gives up). The journal stays: the folder remains visibly incomplete."""
        with _lock:
            if self in _active:
                _active.remove(self)

    def __enter__(self) -> OutputRun:
        return self

    def __exit__(self, *exc) -> None:
        self.close()


def _remove(folder: Path, paths) -> None:
    """Remove the listed files and ehss's temporary files, then the folders left empty."""
    for p in paths:
        Path(p).unlink(missing_ok=True)
    for p in folder.rglob("*"):
        if p.is_file() and _TMP.match(p.name):
            p.unlink(missing_ok=True)
    for d in sorted((p for p in folder.rglob("*") if p.is_dir()), key=lambda d: -len(d.parts)):
        with contextlib.suppress(OSError):
            d.rmdir()  # only when empty


def open_output(folder: str | os.PathLike, *, command: str, config: object = None,
                overwrite: bool = False, resume: bool = False) -> OutputRun:
    """Open ``folder`` for one run (see the module docstring). Raises ConfigError (exit 2)
    for a folder that holds files and neither ``overwrite`` nor ``resume``, for files ehss did
    not write, for a resume of another configuration, or for a folder that cannot be
    written."""
    if overwrite and resume:
        raise ConfigError("--overwrite and --resume exclude each other", path="out")
    folder = Path(folder)
    if folder.exists() and not folder.is_dir():
        raise ConfigError(f"--out {folder}: exists and is not a folder", path="out")
    chash = config_hash(config)
    present = sorted(p for p in folder.iterdir()) if folder.is_dir() else []
    kept: dict = {}
    extra: dict = {}
    complete = False
    run_id = uuid.uuid4().hex
    started = time.time()
    if present:
        manifest, journal = _read(folder / MANIFEST), _read(folder / JOURNAL)
        unfinished = (folder / JOURNAL).exists()
        previous = journal if unfinished else manifest
        what = "an unfinished run" if unfinished else "a previous run"
        if previous is None:
            raise ConfigError(f"--out {folder}: holds files that ehss did not write; choose an "
                              "empty or new folder", path="out")
        if not (overwrite or resume):
            raise ConfigError(f"--out {folder}: holds {what} ({previous.get('command', '?')}); "
                              "add --overwrite to replace it, --resume to continue it, or "
                              "choose another folder", path="out")
        listed = set()
        for doc in (manifest, journal):
            if doc is not None:
                listed |= set(_listed(folder, doc))
        foreign = [p for p in folder.rglob("*") if p.is_file() and p.resolve() not in listed
                   and p.name not in (MANIFEST, JOURNAL) and not _TMP.match(p.name)]
        if foreign:
            act = "--overwrite removes" if overwrite else "--resume keeps"
            raise ConfigError(f"--out {folder}: {act} only a previous run's files, and "
                              f"{foreign[0].relative_to(folder)} is not one; move it away",
                              path="out")
        if resume and previous.get("config_sha256") != chash:
            raise ConfigError(f"--out {folder}: holds {what} of another configuration, "
                              f"ehss version or compiled code ({previous.get('command', '?')});"
                              " --resume continues only the same run; use --overwrite to "
                              "replace it", path="out")
        if resume and not unfinished:
            verify_output(folder)
            run = OutputRun(folder, previous["run_id"], command, chash,
                            previous.get("started", started), kept=dict(previous["files"]),
                            complete=True, resumed=True)
            return run
        if resume:  # keep what the journal recorded whole and still verifies
            run_id, started = previous["run_id"], previous.get("started", started)
            extra = {k: v for k, v in previous.items() if k not in _JOURNAL_KEYS}
            for rel, entry in previous["files"].items():
                p = folder / rel
                if entry is None or not p.is_file():
                    continue
                fresh = _recorded(p)
                if fresh["bytes"] == entry["bytes"] and fresh["sha256"] == entry["sha256"]:
                    kept[rel] = fresh
            _remove(folder, [p for p in listed if p.relative_to(folder.resolve()).as_posix()
                             not in kept])
        else:
            _remove(folder, listed)
        for name in (MANIFEST,):
            (folder / name).unlink(missing_ok=True)
    try:
        folder.mkdir(parents=True, exist_ok=True)
        run = OutputRun(folder, run_id, command, chash, started, kept=kept, complete=complete,
                        resumed=bool(resume and present), extra=extra)
        run._files = dict(kept)
        run._write_journal()
    except OSError as exc:
        raise ConfigError(f"--out {folder}: cannot write there ({exc.strerror})",
                          path="out") from None
    with _lock:
        _active.append(run)
    return run


def verify_output(folder: str | os.PathLike) -> dict:
    """The manifest of a complete run folder, every file checked (size and SHA-256); raises
    EhssError for an incomplete folder (a journal, no manifest) or a file that changed."""
    folder = Path(folder)
    if (folder / JOURNAL).exists():
        raise EhssError(f"{folder}: incomplete: the run that wrote it did not finish "
                        f"({JOURNAL} is there)")
    doc = _read(folder / MANIFEST)
    if doc is None:
        raise EhssError(f"{folder}: no ehss manifest: not a complete ehss run folder")
    for rel, entry in doc["files"].items():
        (p,) = _listed(folder, {"files": {rel: entry}})
        if not p.is_file():
            raise EhssError(f"{folder}: {rel} is missing")
        if p.stat().st_size != entry["bytes"] or sha256_file(p) != entry["sha256"]:
            raise EhssError(f"{folder}: {rel} changed since the run wrote it")
    return doc
