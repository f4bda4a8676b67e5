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

This module publishes (:func:`atomic_file`, :func:`staged_folder`); the names of the
temporaries and the removal of leftovers are in :mod:`dsest.temporaries`, the lock in
:mod:`dsest.folderlock`, whose a file is in :mod:`dsest.ownership`.
"""

from __future__ import annotations

import contextlib
import ctypes
import errno
import os
import shutil
import signal
import threading
from collections.abc import Collection, Iterator
from pathlib import Path, PurePosixPath
from types import FrameType

from dsest import manifest
from dsest.errors import ConfigError
from dsest.folderlock import FolderBusy, FolderLock
from dsest.manifest import Manifest
from dsest.outputs import check_writable
from dsest.ownership import Layout, Sorting, check_outputs
from dsest.temporaries import pid_alive, remove_dead_temporaries, remove_stale, temp_name

_SIGNALS = {signal.SIGINT, signal.SIGTERM}
_published: set[str] = set()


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

    def hold(signum: int, frame: FrameType | None) -> None:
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


def check_folder_destination(
    dest: str | Path, writes: Layout | Collection[str] | None = None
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
        raise ConfigError(f"cannot write a report folder over {given!r} (the root)", key="output")
    if dest.exists() and not dest.is_dir():
        raise ConfigError(f"{dest} exists and is not a folder", key="output")
    if not dest.parent.is_dir():
        raise ConfigError(
            f"the folder {dest.parent} (where {dest.name} would go) does not exist", key="output"
        )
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
                sorted_out = Sorting(dest, layout, old, record)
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


_RENAME_EXCHANGE = 2
_AT_FDCWD = -100


def _exchange(a: Path, b: Path) -> None:
    """Swap two paths atomically (Linux renameat2 RENAME_EXCHANGE)."""
    libc = ctypes.CDLL(None, use_errno=True)
    fn = getattr(libc, "renameat2", None)
    if fn is not None:
        fn.argtypes = [ctypes.c_int, ctypes.c_char_p, ctypes.c_int, ctypes.c_char_p, ctypes.c_uint]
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


__all__ = [
    "FolderBusy",
    "FolderLock",
    "Layout",
    "atomic_file",
    "check_folder_destination",
    "check_outputs",
    "forget",
    "pid_alive",
    "remove_dead_temporaries",
    "remove_stale",
    "staged_folder",
    "temp_name",
    "was_published",
]
