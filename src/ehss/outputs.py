"""Output folders as transactions: a run's folder is visibly complete or visibly not.

A command that writes a folder (``ehss simulate``, ``compare``, ``reproduce``) opens it with
:func:`open_output` and ends with :meth:`OutputRun.commit`:

* opening refuses a folder that holds anything unless ``overwrite=True``; with it, the files a
  previous ehss run listed (in its ``manifest.json``, or in the journal of a run that did not
  finish) are removed, and only those; a folder with files ehss did not write is refused;
* while the run writes, the journal ``.ehss-incomplete.json`` (run id, command, start time)
  marks the folder as incomplete;
* :meth:`OutputRun.commit` writes ``manifest.json`` last, atomically (temporary name, fsync,
  rename): the run id, the command, a hash of the configuration, the ehss version, and every
  file with its size and SHA-256; then it removes the journal.

So a folder with a ``manifest.json`` and no journal holds exactly one whole run, which
:func:`verify_output` checks; a folder with a journal was interrupted (a kill, a crash).
"""

from __future__ import annotations

import hashlib
import json
import os
import time
import uuid
from dataclasses import dataclass
from pathlib import Path

from ehss._version import __version__
from ehss.errors import ConfigError, EhssError

MANIFEST = "manifest.json"
JOURNAL = ".ehss-incomplete.json"
_FORMAT = "ehss-output"


def _sha256(path: Path) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as fh:
        for block in iter(lambda: fh.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


def write_json_atomic(path: Path, doc: dict) -> None:
    """``doc`` as JSON at ``path``: a temporary file in the same folder, fsync, rename."""
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    try:
        with open(tmp, "w", encoding="utf-8") as fh:
            json.dump(doc, fh, indent=1, allow_nan=True)
            fh.write("\n")
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp, path)
    finally:
        if tmp.exists():
            tmp.unlink()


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


@dataclass
class OutputRun:
    """An open output folder (see the module docstring)."""

    folder: Path
    run_id: str
    command: str
    config_hash: str
    started: float

    def commit(self, files=None) -> Path:
        """Write the manifest of ``files`` (paths inside the folder; default: every file in
        it, which :func:`open_output` found empty of anything else) last, then drop the
        journal; returns the manifest's path."""
        if files is None:
            files = sorted(p for p in self.folder.rglob("*") if p.is_file()
                           and p.name not in (MANIFEST, JOURNAL) and not p.name.endswith(".tmp"))
        entries = {}
        for f in files:
            p = Path(f)
            rel = p.resolve().relative_to(self.folder.resolve()).as_posix()
            entries[rel] = {"bytes": p.stat().st_size, "sha256": _sha256(p)}
        doc = {"format": _FORMAT, "run_id": self.run_id, "command": self.command,
               "config_sha256": self.config_hash, "version": __version__,
               "started": self.started, "finished": time.time(), "files": entries}
        path = self.folder / MANIFEST
        write_json_atomic(path, doc)
        (self.folder / JOURNAL).unlink(missing_ok=True)
        return path


def open_output(folder: str | os.PathLike, *, command: str, config: object = None,
                overwrite: bool = False) -> OutputRun:
    """Open ``folder`` for one run (see the module docstring). Raises ConfigError (exit 2)
    for a folder that holds files and no ``overwrite``, for files ehss did not write, or for a
    folder that cannot be written."""
    folder = Path(folder)
    if folder.exists() and not folder.is_dir():
        raise ConfigError(f"--out {folder}: exists and is not a folder", path="out")
    present = sorted(p for p in folder.iterdir()) if folder.is_dir() else []
    if present:
        previous = _read(folder / MANIFEST) or _read(folder / JOURNAL)
        what = ("a previous run" if _read(folder / MANIFEST) and not (folder / JOURNAL).exists()
                else "an unfinished run")
        if previous is None:
            raise ConfigError(f"--out {folder}: holds files that ehss did not write; choose an "
                              "empty or new folder", path="out")
        if not overwrite:
            raise ConfigError(f"--out {folder}: holds {what} ({previous.get('command', '?')}); "
                              "add --overwrite to replace it, or choose another folder",
                              path="out")
        listed = set(_listed(folder, previous))
        for doc_name in (MANIFEST, JOURNAL):
            doc = _read(folder / doc_name)
            if doc is not None:
                listed |= set(_listed(folder, doc))
        foreign = [p for p in present if p.resolve() not in listed and p.is_file()
                   and p.name not in (MANIFEST, JOURNAL)]
        subdirs = [p for p in present if p.is_dir()]
        for d in subdirs:  # e.g. runs/: only files ehss listed may be in it
            foreign += [p for p in d.rglob("*") if p.is_file() and p.resolve() not in listed]
        if foreign:
            raise ConfigError(f"--out {folder}: --overwrite removes only a previous run's files, "
                              f"and {foreign[0].relative_to(folder)} is not one; move it away",
                              path="out")
        for p in listed:
            p.unlink(missing_ok=True)
        for name in (MANIFEST, JOURNAL):
            (folder / name).unlink(missing_ok=True)
    try:
        folder.mkdir(parents=True, exist_ok=True)
        run = OutputRun(folder, uuid.uuid4().hex, command,
                        hashlib.sha256(json.dumps(config, sort_keys=True, default=str)
                                       .encode()).hexdigest(), time.time())
        write_json_atomic(folder / JOURNAL, {"format": _FORMAT, "run_id": run.run_id,
                                             "command": command, "started": run.started,
                                             "files": {}})
    except OSError as exc:
        raise ConfigError(f"--out {folder}: cannot write there ({exc.strerror})",
                          path="out") from None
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
        if p.stat().st_size != entry["bytes"] or _sha256(p) != entry["sha256"]:
            raise EhssError(f"{folder}: {rel} changed since the run wrote it")
    return doc
