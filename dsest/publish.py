"""Atomic publication of outputs: one mechanism for files and for report folders.

Every dsest writer goes through this module, so the guarantees are the same everywhere:

* A file is written under a hidden temporary name next to its destination
  (``.NAME.PID.HEX.tmp``) and renamed over the destination only when complete
  (:func:`atomic_file`). A failed or interrupted run removes its temporary; the
  destination is the complete old file or the complete new one, never a mix.
* A folder (a report, a ``dsest run`` folder, a sweep or plan folder) is built in a
  staging folder beside the destination (``.NAME.PID.HEX.staging``) and swapped in
  with one atomic ``renameat2(RENAME_EXCHANGE)`` (:func:`staged_folder`), so the
  destination is at every instant the complete old folder or the complete new one.
  The new folder holds its manifest (:mod:`dsest.manifest`): the files dsest wrote
  in it, with their sizes and SHA-256s.
* Nothing of the user's is ever removed. A rerun drops an old file only when the old
  folder's manifest lists it and its bytes are unchanged; everything else (a user's
  notes, data, whatever the name, in the folder or in one of its sub-folders) is
  carried over into the new folder as a hard link. A file that dsest did not write,
  or that changed since, at a place this kind of run writes (:class:`Layout`) is
  refused before any work (:func:`check_outputs`: ConfigError, exit 2, naming it),
  and again at publication, which then leaves the destination as it was.
* A folder is locked while a run builds it (``flock`` on ``.NAME.lock`` beside it,
  :class:`FolderLock`): a second run into the same folder stops at once with
  :class:`FolderBusy`, naming the process that holds the lock. The lock file exists
  only while its holder runs: the holder removes it when done. (A SIGKILL'd holder
  leaves it; the next run takes it and removes it in turn.)
* Leftovers of killed runs (SIGKILL leaves temporaries behind) are removed by the
  next run into the same destination: a temporary whose process is gone, a staging
  folder whose lock is free. A live run's files are never touched.
* A publication is recorded (:func:`was_published`) with SIGINT and SIGTERM blocked
  around the rename, so the CLI can tell "interrupted before the output was
  complete" (exit 130) from "interrupted after" (exit 0).
"""

from __future__ import annotations

import contextlib
import ctypes
import errno
import fcntl
import fnmatch
import os
import re
import secrets
import shutil
import signal
import threading
from collections.abc import Collection, Iterator
from dataclasses import dataclass
from pathlib import Path, PurePosixPath
from typing import Any

from dsest import manifest
from dsest.errors import ConfigError
from dsest.manifest import Manifest

_SIGNALS = {signal.SIGINT, signal.SIGTERM}
_published: set[str] = set()
_TEMP = re.compile(r"^\.(?P<name>.+)\.(?P<pid>\d+)\.[0-9a-f]{8}\.(?P<kind>tmp|staging)$")


class FolderBusy(ConfigError):
    """Another live dsest process is writing the same folder."""


def temp_name(dest: str | Path, kind: str = "tmp") -> Path:
    """A fresh hidden name next to ``dest`` that records this process: ``.NAME.PID.HEX.kind``."""
    dest = Path(dest)
    return dest.parent / f".{dest.name}.{os.getpid()}.{secrets.token_hex(4)}.{kind}"


def was_published(dest: str | Path) -> bool:
    """Whether ``dest`` has been published since the last :func:`forget` (a command's start)."""
    return os.path.realpath(dest) in _published


def forget() -> None:
    """Start a new command: forget what earlier commands in this process published."""
    _published.clear()


@contextlib.contextmanager
def _signals_blocked() -> Iterator[None]:
    """Make "rename, then record" one step as far as SIGINT and SIGTERM are concerned.

    A signal that arrives meanwhile is held and handed to the previous handler
    afterwards. (A thread signal mask would not do: the signal can be delivered to
    any of pyarrow's or the hash's threads, and Python runs its handler in the main
    thread at once.) Off the main thread, where handlers cannot be set, nothing is held.
    """
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    held: list[int] = []

    def hold(signum: int, frame: Any) -> None:
        held.append(signum)

    previous = {s: signal.signal(s, hold) for s in _SIGNALS}
    try:
        yield
    finally:
        for s, handler in previous.items():
            signal.signal(s, handler)
        for signum in held:
            handler = previous[signal.Signals(signum)]
            if callable(handler):
                handler(signum, None)
            elif handler == signal.SIG_DFL:
                signal.raise_signal(signum)


def pid_alive(pid: int) -> bool:
    """Whether process ``pid`` exists (one of another user's counts as alive)."""
    if pid == os.getpid():
        return True
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


def remove_stale(dest: str | Path, lock_held: bool = False) -> list[Path]:
    """Remove temporaries of dead runs next to ``dest``; returns what was removed.

    A ``.tmp`` file counts as dead when the process in its name is gone. A
    ``.staging`` folder counts as dead when its process is gone, or when the caller
    holds the folder's lock (``lock_held``: then no other run can be building it).
    """
    dest = Path(dest)
    folder = dest.parent
    removed: list[Path] = []
    try:
        entries = list(os.scandir(folder))
    except OSError:
        return removed
    for entry in entries:
        m = _TEMP.match(entry.name)
        if m is None or m["name"] != dest.name:
            continue
        pid = int(m["pid"])
        if pid == os.getpid():
            continue
        if pid_alive(pid) and not (lock_held and m["kind"] == "staging"):
            continue
        path = Path(entry.path)
        if entry.is_dir(follow_symlinks=False):
            shutil.rmtree(path, ignore_errors=True)
        else:
            with contextlib.suppress(FileNotFoundError):
                path.unlink()
        removed.append(path)
    return removed


@contextlib.contextmanager
def atomic_file(dest: str | Path, mode: int | None = None) -> Iterator[Path]:
    """Yield a temporary path next to ``dest``; rename it over ``dest`` when the block ends.

    The caller writes the complete file at the yielded path (the file need not
    exist beforehand: some writers create it themselves). If the block raises (an
    error, SIGINT, or SIGTERM turned into KeyboardInterrupt by the CLI), the
    temporary is removed and ``dest`` is untouched. The new file gets the usual
    permissions (0666 minus the umask) whatever the writer used, or ``mode``.
    """
    dest = Path(dest)
    remove_stale(dest)
    tmp = temp_name(dest)
    try:
        yield tmp
        if not tmp.exists():
            raise FileNotFoundError(f"the writer did not create {tmp}")
        os.chmod(tmp, _default_mode() if mode is None else mode)
        with _signals_blocked():
            os.replace(tmp, dest)
            _published.add(os.path.realpath(dest))
    except BaseException:
        with contextlib.suppress(FileNotFoundError):
            tmp.unlink()
        raise


def _default_mode() -> int:
    umask = os.umask(0)
    os.umask(umask)
    return 0o666 & ~umask


class FolderLock:
    """An exclusive ``flock`` on ``.NAME.lock`` beside a folder; the file holds the PID.

    The lock file exists only while it is held. Taking it: open the file (creating it
    if there is none), ``flock`` it, then check that the path still names the file
    locked (``fstat`` against ``stat``); if not (its holder removed it in between),
    start again. Releasing it: remove the file while still holding it, then close it.
    So two processes never both hold the lock, and a holder only ever removes the
    file it holds. A lock file left by a SIGKILL'd holder is free: the next run takes
    it, and removes it when done.

    Raises :class:`FolderBusy` (a ConfigError: exit 2) at once if another live
    process holds it, leaving the holder's file alone, and ConfigError (exit 2,
    naming the path and what to do) for a lock path that cannot be a lock file (a
    folder, a symlink, an unwritable folder, a filesystem without locks); a refusal
    leaves no lock file behind.
    """

    def __init__(self, dest: str | Path) -> None:
        dest = Path(dest)
        self.path = dest.parent / f".{dest.name}.lock"
        self.folder = dest
        self._fd: int | None = None

    def __enter__(self) -> FolderLock:
        while True:
            fd, created = self._open()
            try:
                fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except BlockingIOError:
                holder = os.pread(fd, 32, 0).decode("ascii", "replace").strip() or "?"
                os.close(fd)
                raise FolderBusy(f"another dsest run (PID {holder}) is writing {self.folder}; "
                                 "wait for it to finish or choose another folder",
                                 key="output") from None
            except OSError as exc:  # no locks on this filesystem
                os.close(fd)
                if created:
                    with contextlib.suppress(OSError):
                        os.unlink(self.path)
                raise self._unusable(exc) from None
            if self._names(fd):
                break
            os.close(fd)  # its holder removed it between our open and our flock
        os.ftruncate(fd, 0)
        os.pwrite(fd, f"{os.getpid()}\n".encode(), 0)
        self._fd = fd
        return self

    def __exit__(self, *exc: object) -> None:
        if self._fd is not None:
            if self._names(self._fd):  # (unless someone removed it by hand meanwhile)
                with contextlib.suppress(OSError):
                    os.unlink(self.path)
            os.close(self._fd)
            self._fd = None

    def _open(self) -> tuple[int, bool]:
        """An fd of the lock file, and whether this call created it."""
        flags = os.O_RDWR | os.O_NOFOLLOW | os.O_CLOEXEC
        while True:
            try:
                try:
                    return os.open(self.path, flags), False
                except FileNotFoundError:
                    return os.open(self.path, flags | os.O_CREAT | os.O_EXCL, 0o666), True
            except FileExistsError:
                continue  # another run created it between our two opens
            except OSError as exc:
                raise self._unusable(exc) from None

    def _names(self, fd: int) -> bool:
        """Whether the lock path names the file open as ``fd``."""
        try:
            st = os.stat(self.path, follow_symlinks=False)
        except OSError:
            return False
        mine = os.fstat(fd)
        return (st.st_dev, st.st_ino) == (mine.st_dev, mine.st_ino)

    def _unusable(self, exc: OSError) -> ConfigError:
        """The ConfigError of a lock path that cannot hold a lock file."""
        where = f"where dsest keeps the lock of {self.folder} while it writes it"
        if exc.errno == errno.EISDIR:
            problem = (f"{self.path} is a folder, {where}; remove or rename it, or choose "
                       "another output folder")
        elif exc.errno == errno.ELOOP:
            problem = (f"{self.path} is a symbolic link, {where}; remove it, or choose "
                       "another output folder")
        elif exc.errno in (errno.EACCES, errno.EPERM, errno.EROFS):
            problem = (f"cannot create the lock file {self.path} ({exc.strerror}): "
                       f"{self.path.parent} is not writable; make it writable, or choose "
                       "another output folder")
        else:
            problem = (f"cannot use the lock file {self.path} ({exc.strerror}), {where}; "
                       "choose another output folder")
        return ConfigError(problem, key="output")


# -- what a kind of run writes, and whose a file is ------------------------------------------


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
            return name in self.files or any(fnmatch.fnmatchcase(name, p)
                                             for p in self.patterns)
        return name in self.sub_files

    def _folder_name(self, name: str) -> bool:
        return any(fnmatch.fnmatchcase(name, p) for p in self.folders)


def _in_the_way(dest: Path, rel: PurePosixPath, found: Manifest | None,
                folder: PurePosixPath | None = None, layout: Layout | None = None
                ) -> ConfigError:
    """The refusal of the file ``dest/rel``, at a place this kind of run writes, that dsest
    did not write (or that changed since); ``folder``: the sub-folder it is in when that
    whole sub-folder is not dsest's (of a name of ``layout.folders``)."""
    move = f"move it out of {dest}"
    if folder is not None:
        names = ", ".join(p.replace("*=*", "KEY=VALUE") for p in layout.folders) \
            if layout is not None else "its sub-folders"
        where = f"this command writes sub-folders named like {dest / folder} ({names})"
        move = f"move {dest / folder} out of {dest}"
    else:
        where = "this command writes a file of that name"
    if found is None:
        what = (f"dsest did not write this file ({dest} has no {manifest.NAME}: a folder made "
                "by another program or by an older dsest)")
    elif folder is None and str(rel) in found.files:
        what = "this file changed since dsest wrote it"
    else:
        what = f"dsest did not write this file ({manifest.NAME} does not list it)"
    return ConfigError(f"{dest / rel}: {what}, and {where}; nothing was written: {move}, "
                       "or choose another output folder", key="output")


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


def _foreign(dest: Path, here: PurePosixPath, layout: Layout, found: Manifest | None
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


def check_folder_destination(dest: str | Path, writes: Layout | Collection[str] | None = None
                             ) -> Path:
    """The folder destination as an absolute, resolved path; ConfigError for one that
    cannot be a report folder: ``-``, a file, the root, a missing parent; and, given
    ``writes`` (the run's :class:`Layout`), for one that holds a file in the run's way
    (:func:`check_outputs`).

    Resolving matters: the staging folder, the lock and the swap work on the
    destination's parent and name, which ``.``, ``..`` or a symlink would hide (the
    staging folder would land inside the destination itself).
    """
    if str(dest) == "-":
        raise ConfigError("a report is a folder; give a folder name, not -", key="output")
    given = str(dest)
    dest = Path(os.path.realpath(dest))
    if dest.parent == dest:
        raise ConfigError(f"cannot write a report folder over {given!r} (the root)",
                          key="output")
    if dest.exists() and not dest.is_dir():
        raise ConfigError(f"{dest} exists and is not a folder", key="output")
    if not dest.parent.is_dir():
        raise ConfigError(f"the folder {dest.parent} (where {dest.name} would go) does not "
                          "exist", key="output")
    from dsest.tableio import check_writable  # permissions, space, name lengths (#22)

    check_writable(dest)
    if writes is not None:
        check_outputs(dest, writes)
    return dest


@contextlib.contextmanager
def staged_folder(dest: str | Path, writes: Layout | Collection[str] = ()) -> Iterator[Path]:
    """Build a folder in a staging folder beside ``dest``; publish it atomically at the end.

    ``writes``: where this kind of run writes (:class:`Layout`; names: files at the
    top). On entry, with the folder locked, ``dest`` is checked (:func:`check_outputs`:
    ConfigError before any work for a file in the run's way). Yields the staging
    folder. When the block ends without error, the staged files are recorded in the
    new folder's manifest (:mod:`dsest.manifest`); the entries of the old ``dest`` are
    then sorted, file by file and in every sub-folder: a file that the old manifest
    lists and that is unchanged is dsest's, and is dropped if the new run wrote that
    name or writes at that place (a report that no longer has a regression figure must
    not keep the old one), else carried over and still listed; anything else is the
    user's and carried over (hard links), and a user's file where the new run wrote
    one is refused (ConfigError; ``dest`` is left as it was). A sub-folder left empty
    by dropping dsest's files is not carried over. Then the staging folder and
    ``dest`` are exchanged in one atomic rename, and the old folder is removed (a file
    that appeared in it meanwhile is moved into the new one). If the block raises,
    the staging folder is removed and ``dest`` is untouched.
    """
    dest = check_folder_destination(dest)
    layout = Layout.of(writes)
    with FolderLock(dest):
        check_outputs(dest, layout)
        remove_stale(dest, lock_held=True)
        staging = temp_name(dest, "staging")
        os.mkdir(staging)
        swapped = False
        try:
            yield staging
            record = manifest.record(staging)
            if dest.exists():
                check_outputs(dest, layout)  # again: the folder may have changed meanwhile
                old = Manifest.read(dest)
                sorted_out = _Sorting(dest, layout, old, record)
                sorted_out.carry(dest, staging, PurePosixPath())
                record.write(staging)
                with _signals_blocked():
                    _exchange(staging, dest)
                    swapped = True
                    _published.add(os.path.realpath(dest))
                if sorted_out.rescue(staging, dest):  # staging: now the old folder
                    shutil.rmtree(staging, ignore_errors=True)
            else:
                record.write(staging)
                with _signals_blocked():
                    os.rename(staging, dest)
                    swapped = True
                    _published.add(os.path.realpath(dest))
        except BaseException:
            if not swapped:
                shutil.rmtree(staging, ignore_errors=True)
            raise


class _Sorting:
    """The old folder's entries sorted into dsest's (dropped, or carried over and still
    listed in ``record``) and the user's (carried over); what was decided is kept, so that
    a file that appears in the old folder after the sorting is not lost (:meth:`rescue`)."""

    def __init__(self, dest: Path, layout: Layout, old: Manifest | None,
                 record: Manifest) -> None:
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


def remove_dead_temporaries(folder: str | Path) -> list[Path]:
    """Remove the temporaries (``.NAME.PID.HEX.tmp``) of dead processes anywhere below
    ``folder`` (a study's results folder: next to every partition, up to date or not);
    returns what was removed. Folders named ``.…`` or ``_…`` are not looked into."""
    removed: list[Path] = []
    for here, dirs, names in os.walk(folder):
        dirs[:] = [d for d in dirs if not d.startswith((".", "_"))]
        for name in names:
            m = _TEMP.match(name)
            if m is None or m["kind"] != "tmp" or pid_alive(int(m["pid"])):
                continue
            path = Path(here, name)
            with contextlib.suppress(FileNotFoundError):
                path.unlink()
                removed.append(path)
    return removed


_RENAME_EXCHANGE = 2
_AT_FDCWD = -100


def _exchange(a: Path, b: Path) -> None:
    """Swap two paths atomically (Linux renameat2 RENAME_EXCHANGE)."""
    libc = ctypes.CDLL(None, use_errno=True)
    fn = getattr(libc, "renameat2", None)
    if fn is not None:
        fn.argtypes = [ctypes.c_int, ctypes.c_char_p, ctypes.c_int, ctypes.c_char_p,
                       ctypes.c_uint]
        if fn(_AT_FDCWD, os.fsencode(a), _AT_FDCWD, os.fsencode(b), _RENAME_EXCHANGE) == 0:
            return
        err = ctypes.get_errno()
        if err not in (errno.EINVAL, errno.ENOSYS, errno.ENOTSUP):
            raise OSError(err, os.strerror(err), str(b))
    # No atomic exchange here (another OS or filesystem): two renames. The old folder is
    # never mixed with the new one; for an instant ``b`` does not exist.
    aside = temp_name(b, "staging")
    os.rename(b, aside)
    os.rename(a, b)
    os.rename(aside, a)
