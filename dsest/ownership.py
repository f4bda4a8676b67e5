"""Whose a file in an output folder is: what a kind of run writes (:class:`Layout`), the
refusal of a file in its way that dsest did not write or that changed since
(:func:`check_outputs`), and the old folder's entries sorted at publication into dsest's
(dropped or kept) and the user's (carried over: :class:`Sorting`). What dsest wrote is
read from the folder's manifest (:mod:`dsest.manifest`)."""

from __future__ import annotations

import fnmatch
import os
import secrets
import shutil
from collections.abc import Collection, Iterator
from dataclasses import dataclass
from pathlib import Path, PurePosixPath

from dsest import manifest
from dsest.errors import ConfigError
from dsest.manifest import Manifest


@dataclass(frozen=True)
class Layout:
    """The places a kind of run writes in its folder.

    ``files`` (names) and ``patterns`` (``fnmatch`` patterns) at the top; sub-folders
    whose names match ``folders`` (also one inside another: ``subject=S01/session=1``),
    with ``sub_files`` inside them. A file there that dsest did not write (or that changed
    since) is refused (:func:`check_outputs`); a file dsest wrote there and that is
    unchanged is replaced, or dropped when the new run does not write it. Elsewhere
    nothing is looked at: a user's file anywhere else is carried over as it is.
    """

    files: frozenset[str] = frozenset()
    patterns: tuple[str, ...] = ()
    folders: tuple[str, ...] = ()
    sub_files: frozenset[str] = frozenset()

    @classmethod
    def of(cls, writes: Layout | Collection[str]) -> Layout:
        """A layout as given, or the layout of the top-level file names ``writes``."""
        return writes if isinstance(writes, Layout) else cls(files=frozenset(writes))

    def is_folder(self, rel: PurePosixPath) -> bool:
        """Whether ``rel`` (relative to the run's folder) is one of its sub-folders."""
        return bool(rel.parts) and all(self._folder_name(p) for p in rel.parts)

    def writes(self, rel: PurePosixPath) -> bool:
        """Whether this kind of run may write a file (or a sub-folder) at ``rel``."""
        *parents, name = rel.parts
        if parents and not self.is_folder(PurePosixPath(*parents)):
            return False
        if self._folder_name(name):
            return True
        if not parents:
            return name in self.files or any(fnmatch.fnmatchcase(name, p) for p in self.patterns)
        return name in self.sub_files

    def _folder_name(self, name: str) -> bool:
        return any(fnmatch.fnmatchcase(name, p) for p in self.folders)


def _in_the_way(
    dest: Path,
    rel: PurePosixPath,
    found: Manifest | None,
    folder: PurePosixPath | None = None,
    layout: Layout | None = None,
) -> ConfigError:
    """The refusal of the file ``dest/rel``, at a place this kind of run writes, that dsest
    did not write (or that changed since); ``folder``: the sub-folder it is in when that
    whole sub-folder is not dsest's (of a name of ``layout.folders``)."""
    move = f"move it out of {dest}"
    if folder is not None:
        names = (
            ", ".join(p.replace("*=*", "KEY=VALUE") for p in layout.folders)
            if layout is not None
            else "its sub-folders"
        )
        where = f"this command writes sub-folders named like {dest / folder} ({names})"
        move = f"move {dest / folder} out of {dest}"
    else:
        where = "this command writes a file of that name"
    if found is None:
        what = (
            f"dsest did not write this file ({dest} has no {manifest.NAME}: a folder made "
            "by another program or by an older dsest)"
        )
    elif folder is None and str(rel) in found.files:
        what = "this file changed since dsest wrote it"
    else:
        what = f"dsest did not write this file ({manifest.NAME} does not list it)"
    return ConfigError(
        f"{dest / rel}: {what}, and {where}; nothing was written: {move}, "
        "or choose another output folder",
        key="output",
    )


def _first_file(folder: Path) -> PurePosixPath | None:
    """The first entry (file, symlink, anything but a folder) below ``folder``, relative."""
    return min(_entries_below(folder), default=None)


def check_outputs(dest: str | Path, writes: Layout | Collection[str]) -> None:
    """Refuse (ConfigError naming the file, exit 2) an output folder that holds, at a
    place this kind of run writes (``writes``), a file dsest did not write there or one
    that changed since (by the folder's manifest, :mod:`dsest.manifest`).

    A sub-folder at a sub-folder place (``KEY=VALUE``, ``observer_*``) that dsest did not
    make (the manifest lists neither it nor a file in it) is the user's: any file in it is
    refused. A folder with no
    manifest (made by an older dsest, or not by dsest) has nothing of dsest's in it.
    """
    dest = Path(dest)
    if not dest.is_dir():
        return
    layout = Layout.of(writes)
    found = Manifest.read(dest)
    problem = _foreign(dest, PurePosixPath(), layout, found)
    if problem is not None:
        raise _in_the_way(dest, problem[0], found, problem[1], layout)


def _foreign(
    dest: Path, here: PurePosixPath, layout: Layout, found: Manifest | None
) -> tuple[PurePosixPath, PurePosixPath | None] | None:
    """The first file below ``dest/here`` that :func:`check_outputs` refuses, and the
    sub-folder it is in when that whole sub-folder is the user's; None if there is none."""
    try:
        entries = sorted(os.scandir(dest / here), key=lambda e: e.name)
    except FileNotFoundError:
        return None
    for entry in entries:
        rel = here / entry.name
        if not here.parts and entry.name == manifest.NAME:
            continue
        if entry.is_dir(follow_symlinks=False):
            if not layout.is_folder(rel):
                continue  # a folder this run never writes: the user's, not looked into
            if found is None or not found.knows_folder(rel):
                inside = _first_file(Path(entry.path))
                if inside is not None:
                    return rel / inside, rel
                continue
            problem = _foreign(dest, rel, layout, found)
            if problem is not None:
                return problem
        elif layout.writes(rel) and (found is None or not found.unchanged(dest, rel)):
            return rel, None
    return None


class Sorting:
    """The old folder's entries sorted into dsest's (dropped, or carried over and still
    listed in ``record``) and the user's (carried over); what was decided is kept, so that
    a file that appears in the old folder after the sorting is not lost (:meth:`rescue`)."""

    def __init__(self, dest: Path, layout: Layout, old: Manifest | None, record: Manifest) -> None:
        self.dest, self.layout, self.old, self.record = dest, layout, old, record
        self.decided: set[str] = set()

    def ours(self, rel: PurePosixPath) -> bool:
        """Whether the old ``dest/rel`` is a file dsest wrote, unchanged."""
        return self.old is not None and self.old.unchanged(self.dest, rel)

    def carry(self, old: Path, new: Path, here: PurePosixPath) -> bool:
        """Sort the entries of the old folder ``old`` (``here`` below dest) into ``new``;
        whether any of dsest's files was dropped."""
        dropped = False
        for entry in sorted(os.scandir(old), key=lambda e: e.name):
            rel = here / entry.name
            self.decided.add(str(rel))
            if not here.parts and entry.name == manifest.NAME:
                continue  # the new folder has its own
            target = new / entry.name
            taken = os.path.lexists(target)
            if entry.is_dir(follow_symlinks=False):
                if taken and target.is_dir() and not target.is_symlink():
                    dropped |= self.carry(Path(entry.path), target, rel)
                elif taken:  # the new run wrote a file where the old folder has a folder
                    inside = self._kept_below(Path(entry.path), rel)
                    if inside is not None:
                        raise _in_the_way(self.dest, inside, self.old)
                    dropped = True
                else:
                    os.mkdir(target)
                    below = self.carry(Path(entry.path), target, rel)
                    if below and not any(target.iterdir()):
                        target.rmdir()  # a sub-folder of dsest's outputs only
                    else:
                        shutil.copystat(entry.path, target, follow_symlinks=False)
                        if self.old is not None and self.old.knows_folder(rel):
                            self.record.folders.add(str(rel))  # still dsest's sub-folder
                    dropped |= below
                continue
            if self.ours(rel):
                if taken or self.layout.writes(rel):
                    dropped = True  # replaced, or an old output this run did not make
                    continue
                # Another kind of run's output (a run's trials under a report): kept, and
                # still dsest's. (Its stamp is stale from now on, the links having
                # changed its ctime: the next check hashes it.)
                _link(entry.path, str(target))
                assert self.old is not None
                self.record.files[str(rel)] = self.old.files[str(rel)]
                continue
            if taken:
                raise _in_the_way(self.dest, rel, self.old)
            _copy_entry(entry, str(target))
        return dropped

    def _kept_below(self, folder: Path, here: PurePosixPath) -> PurePosixPath | None:
        """The first file below the old ``folder`` that is not dsest's unchanged."""
        for rel in sorted(_entries_below(folder)):
            self.decided.add(str(here / rel))
            if not self.ours(here / rel):
                return here / rel
        return None

    def rescue(self, old: Path, dest: Path) -> bool:
        """Move into ``dest`` what appeared in the old folder (now ``old``) after it was
        sorted (a file saved into the folder at the instant of the swap; one whose name
        the new folder has gets the suffix ``.kept-HEX``). False if something could not
        be moved: the old folder is then left as it is."""
        try:
            for rel in sorted(_entries_below(old)):
                if str(rel) in self.decided:
                    continue
                target = dest / rel
                if os.path.lexists(target):
                    target = target.with_name(f"{target.name}.kept-{secrets.token_hex(4)}")
                target.parent.mkdir(parents=True, exist_ok=True)
                os.rename(old / rel, target)
        except OSError:
            return False
        return True


def _entries_below(folder: Path) -> Iterator[PurePosixPath]:
    """Every entry below ``folder`` that is not a folder (symlinks included), relative."""
    for here, dirs, names in os.walk(folder):
        base = PurePosixPath(Path(os.path.relpath(here, folder)).as_posix())
        links = [d for d in dirs if os.path.islink(os.path.join(here, d))]
        for name in [*names, *links]:
            yield base / name if base.parts else PurePosixPath(name)


def _copy_entry(entry: os.DirEntry[str], dst: str) -> None:
    """Carry a user's file or symlink over into the new folder."""
    if entry.is_symlink():
        os.symlink(os.readlink(entry.path), dst)
    else:
        _link(entry.path, dst)


def _link(src: str, dst: str) -> None:
    try:
        os.link(src, dst, follow_symlinks=False)
    except OSError:
        shutil.copy2(src, dst, follow_symlinks=False)


__all__ = ["Layout", "Sorting", "check_outputs"]
