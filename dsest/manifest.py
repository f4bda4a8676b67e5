"""The record of what dsest wrote in an output folder: its hidden ``.dsest-manifest.json``.

A folder output (a report folder, a ``dsest run`` folder, a sweep folder, a plan folder)
holds the list of the files dsest wrote in it: each file's path relative to the folder,
its size and its SHA-256, with the format version and the dsest version in front::

    {"format": "dsest-manifest", "version": 1, "dsest_version": "0.1.0",
     "files": {"index.html": {"size": 941198, "sha256": "…", "stamp": [ino, mtime_ns,
                                                                          ctime_ns]}, …},
     "folders": ["subject=S01", …]}

``folders`` are the sub-folders dsest made (a per-group or per-observer report), kept
listed while the user's files keep one of them in the folder after its outputs went.

It is written into the staging folder last, so it is published with the folder in the
same atomic swap (:func:`dsest.publish.staged_folder`): it always describes the files
beside it. A file is *dsest's* (:meth:`Manifest.unchanged`) when the manifest lists it
and its bytes are still the ones recorded; a rerun replaces or drops only those. Anything
else in the folder, whatever its name (a user's file, one of dsest's files edited since,
every file of a folder an older dsest made, which has no manifest), is the user's.

Fast path: a file whose size, inode, modification time and status-change time (``stamp``)
are those recorded is taken as unchanged without being read. Writing a file changes its
status-change time (at the kernel clock's resolution, a few ms), which no program can set
back (``touch -r`` and ``os.utime`` set the modification time only), and replacing it
changes the inode. Anything else (a copied or
restored folder, a ``chmod``, a hard link made to it) falls back to hashing the file.
"""

from __future__ import annotations

import contextlib
import json
import os
import stat
import threading
from collections.abc import Iterator
from concurrent.futures import Future
from dataclasses import dataclass, field
from pathlib import Path, PurePosixPath
from typing import Any

import dsest
from dsest import provenance
from dsest.pinnedfile import VersionKey, version_key

#: The manifest's file name, at the top of the folder it describes.
NAME = ".dsest-manifest.json"
FORMAT = "dsest-manifest"
VERSION = 1
#: SHA-256s computed in this process, by (device, inode, size, mtime_ns, ctime_ns): the
#: check before a run and the one at its publication hash a changed-looking file once.
_hashed: dict[VersionKey, str] = {}
_HASHED_MAX = 4096
#: Hashes started ahead (:func:`hash_ahead`), by the same key.
_pending: dict[VersionKey, Future[str]] = {}
_lock = threading.Lock()


def stamp_of(st: os.stat_result) -> tuple[int, int, int]:
    """The fast-path identity of a file's version: inode, mtime and ctime in ns."""
    return (st.st_ino, st.st_mtime_ns, st.st_ctime_ns)


def sha256_of(path: str | Path, st: os.stat_result | None = None) -> str:
    """The SHA-256 of a regular file (remembered for this version of the file; one whose
    hash :func:`hash_ahead` started is waited for, not read again)."""
    st = os.stat(path, follow_symlinks=False) if st is None else st
    key = version_key(st)
    known = _hashed.get(key)
    if known is not None:
        return known
    with _lock:
        ahead = _pending.pop(key, None)
    if ahead is not None:
        with contextlib.suppress(OSError):
            known = ahead.result()
    if known is None:
        known = provenance.sha256_file(path)
    if len(_hashed) >= _HASHED_MAX:
        _hashed.clear()
    _hashed[key] = known
    return known


def hash_ahead(path: str | Path) -> None:
    """Start hashing the finished file ``path`` on a thread while the caller goes on (a
    ``dsest run`` draws its report meanwhile), so that recording it in the manifest
    (:func:`record`) later costs no time. A file changed meanwhile is hashed again."""
    key = version_key(os.stat(path, follow_symlinks=False))
    with _lock:
        if key in _hashed or key in _pending:
            return
        ahead: Future[str] = Future()
        _pending[key] = ahead

    def work() -> None:
        try:
            ahead.set_result(provenance.sha256_file(path))
        except BaseException as exc:  # handed to whoever waits
            ahead.set_exception(exc)

    threading.Thread(target=work, name="dsest-hash-ahead", daemon=True).start()


@dataclass(frozen=True)
class Entry:
    """One file dsest wrote: size (bytes), SHA-256 and fast-path stamp (:func:`stamp_of`)."""

    size: int
    sha256: str
    stamp: tuple[int, int, int]

    @classmethod
    def of(cls, path: str | Path) -> Entry:
        """The entry of the file at ``path`` as it is now (its bytes hashed)."""
        st = os.stat(path, follow_symlinks=False)
        return cls(st.st_size, sha256_of(path, st), stamp_of(st))

    def matches(self, path: str | Path) -> bool:
        """Whether the file at ``path`` is a regular file with the recorded bytes."""
        try:
            st = os.stat(path, follow_symlinks=False)
        except OSError:
            return False
        if not stat.S_ISREG(st.st_mode) or st.st_size != self.size:
            return False
        if stamp_of(st) == self.stamp:
            return True
        try:
            return sha256_of(path, st) == self.sha256
        except OSError:
            return False


@dataclass
class Manifest:
    """The files dsest wrote in a folder: relative POSIX path -> :class:`Entry`."""

    files: dict[str, Entry] = field(default_factory=dict)
    folders: set[str] = field(default_factory=set)
    dsest_version: str = dsest.__version__
    _known: tuple[int, set[str]] | None = field(default=None, init=False, repr=False, compare=False)

    @classmethod
    def read(cls, folder: str | Path) -> Manifest | None:
        """The manifest of ``folder``; None when it has none (a folder made by another
        program or an older dsest) or one that cannot be read (then, likewise, nothing in
        the folder counts as dsest's)."""
        path = Path(folder) / NAME
        try:
            if not path.is_file() or path.is_symlink():
                return None
            data = json.loads(path.read_text(encoding="utf-8"))
            if data.get("format") != FORMAT or int(data.get("version", 0)) > VERSION:
                return None
            files = {
                str(rel): Entry(
                    int(e["size"]),
                    str(e["sha256"]),
                    (int(e["stamp"][0]), int(e["stamp"][1]), int(e["stamp"][2])),
                )
                for rel, e in data["files"].items()
            }
            folders = {str(rel) for rel in data.get("folders", [])}
        except (OSError, ValueError, TypeError, KeyError, IndexError, AttributeError):
            return None
        return cls(files, folders, str(data.get("dsest_version", "?")))

    def to_json(self) -> str:
        """The manifest as its file holds it."""
        data: dict[str, Any] = {
            "format": FORMAT,
            "version": VERSION,
            "dsest_version": self.dsest_version,
            "files": {
                rel: {"size": e.size, "sha256": e.sha256, "stamp": list(e.stamp)}
                for rel, e in sorted(self.files.items())
            },
            "folders": sorted(self.folders),
        }
        return json.dumps(data, indent=1) + "\n"

    def write(self, folder: str | Path) -> None:
        """Write the manifest into ``folder`` (a staging folder: nobody else sees it yet)."""
        (Path(folder) / NAME).write_text(self.to_json(), encoding="utf-8")

    def unchanged(self, folder: str | Path, rel: str | PurePosixPath) -> bool:
        """Whether ``folder/rel`` is a file dsest wrote, with the bytes it wrote."""
        entry = self.files.get(str(rel))
        return entry is not None and entry.matches(Path(folder) / str(rel))

    def knows_folder(self, rel: str | PurePosixPath) -> bool:
        """Whether dsest made the sub-folder ``rel`` (listed, or a file in it is)."""
        size = len(self.files) + len(self.folders)
        if self._known is None or self._known[0] != size:
            known = set(self.folders)
            for name in self.files:
                known.update(str(p) for p in PurePosixPath(name).parents if p.parts)
            self._known = (size, known)
        return str(rel) in self._known[1]


def walk(folder: str | Path) -> Iterator[tuple[PurePosixPath, bool]]:
    """Every regular file and folder below ``folder`` (symlinks not followed), relative,
    sorted, each with whether it is a folder."""
    root = Path(folder)
    for here, dirs, names in os.walk(root):
        dirs.sort()
        base = PurePosixPath(Path(os.path.relpath(here, root)).as_posix())
        for name in dirs:
            if not os.path.islink(os.path.join(here, name)):
                yield (base / name if base.parts else PurePosixPath(name)), True
        for name in sorted(names):
            if stat.S_ISREG(os.stat(os.path.join(here, name), follow_symlinks=False).st_mode):
                yield (base / name if base.parts else PurePosixPath(name)), False


def record(folder: str | Path) -> Manifest:
    """The manifest of every regular file and folder in ``folder`` (what a run staged),
    the files hashed."""
    root = Path(folder)
    found = [(rel.as_posix(), is_dir) for rel, is_dir in walk(root)]
    return Manifest(
        {rel: Entry.of(root / rel) for rel, is_dir in found if not is_dir and rel != NAME},
        {rel for rel, is_dir in found if is_dir},
    )


__all__ = ["NAME", "Entry", "Manifest", "hash_ahead", "record", "sha256_of", "stamp_of", "walk"]
