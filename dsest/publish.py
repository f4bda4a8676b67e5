"""Atomic publication of outputs: one mechanism for files and for report folders.

Every dsest writer goes through this module, so the guarantees are the same everywhere:

* A file is written under a hidden temporary name next to its destination
  (``.NAME.PID.HEX.tmp``) and renamed over the destination only when complete
  (:func:`atomic_file`). A failed or interrupted run removes its temporary; the
  destination is the complete old file or the complete new one, never a mix.
* A folder (a report, a ``dsest run`` folder) is built in a staging folder beside
  the destination (``.NAME.PID.HEX.staging``) and swapped in with one atomic
  ``renameat2(RENAME_EXCHANGE)`` (:func:`staged_folder`), so the destination is at
  every instant the complete old report or the complete new one. Files in the old
  folder that the new run does not write (a user's notes, the results file a report
  was made from) are carried over as hard links.
* A folder is locked while a run builds it (``flock`` on ``.NAME.lock`` beside it):
  a second run into the same folder stops at once with :class:`FolderBusy`, naming
  the process that holds the lock.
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
import os
import re
import secrets
import shutil
import signal
import threading
from collections.abc import Collection, Iterator
from pathlib import Path
from typing import Any

from dsest.errors import ConfigError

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

    Raises :class:`FolderBusy` (a ConfigError: exit 2) at once if another live
    process holds it. The lock file is left in place (removing it would race with
    a process that has just opened it); it is empty of meaning once unlocked.
    """

    def __init__(self, dest: str | Path) -> None:
        dest = Path(dest)
        self.path = dest.parent / f".{dest.name}.lock"
        self._fd: int | None = None

    def __enter__(self) -> FolderLock:
        fd = os.open(self.path, os.O_RDWR | os.O_CREAT, 0o666)
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            holder = os.pread(fd, 32, 0).decode("ascii", "replace").strip() or "?"
            os.close(fd)
            folder = self.path.parent / self.path.name[1:-len(".lock")]
            raise FolderBusy(f"another dsest run (PID {holder}) is writing {folder}; wait for "
                             "it to finish or choose another folder", key="output") from None
        os.ftruncate(fd, 0)
        os.pwrite(fd, f"{os.getpid()}\n".encode(), 0)
        self._fd = fd
        return self

    def __exit__(self, *exc: object) -> None:
        if self._fd is not None:
            with contextlib.suppress(OSError):
                os.ftruncate(self._fd, 0)
            os.close(self._fd)
            self._fd = None


def check_folder_destination(dest: str | Path) -> Path:
    """The folder destination as an absolute, resolved path; ConfigError for one that
    cannot be a report folder: ``-``, a file, the root, a missing parent.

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
    return dest


@contextlib.contextmanager
def staged_folder(dest: str | Path, owned: Collection[str] = ()) -> Iterator[Path]:
    """Build a folder in a staging folder beside ``dest``; publish it atomically at the end.

    Yields the staging folder. When the block ends without error, the entries of
    the old ``dest`` that the staging folder does not hold are carried over (hard
    links; entries named in ``owned`` are outputs of this kind of run and are
    dropped instead: a report that no longer has a regression figure must not keep
    the old one; an owned name that is a folder, a sub-report, is sorted by the same
    rule inside, so the user's files in it are kept and its old outputs go), then the
    staging folder and ``dest`` are exchanged in one atomic
    rename, and the old folder is removed. If the block raises, the staging folder
    is removed and ``dest`` is untouched. The folder is locked meanwhile.
    """
    dest = check_folder_destination(dest)
    with FolderLock(dest):
        remove_stale(dest, lock_held=True)
        staging = temp_name(dest, "staging")
        os.mkdir(staging)
        swapped = False
        try:
            yield staging
            if dest.exists():
                _carry_over(dest, staging, set(owned))
                with _signals_blocked():
                    _exchange(staging, dest)
                    swapped = True
                    _published.add(os.path.realpath(dest))
                shutil.rmtree(staging, ignore_errors=True)  # now the old folder
            else:
                with _signals_blocked():
                    os.rename(staging, dest)
                    swapped = True
                    _published.add(os.path.realpath(dest))
        except BaseException:
            if not swapped:
                shutil.rmtree(staging, ignore_errors=True)
            raise


def _carry_over(old: Path, new: Path, owned: set[str]) -> None:
    for entry in os.scandir(old):
        target = new / entry.name
        if entry.name in owned:
            if entry.is_dir(follow_symlinks=False) and (target.is_dir() or not target.exists()):
                # A folder this kind of run writes (a per-group or per-observer report):
                # its outputs are judged by the same rule, the user's files in it stay.
                created = not target.exists()
                if created:
                    os.mkdir(target)
                _carry_over(Path(entry.path), target, owned)
                if created and not any(target.iterdir()):
                    target.rmdir()
            continue
        if target.exists():
            continue
        if entry.is_dir(follow_symlinks=False):
            shutil.copytree(entry.path, new / entry.name, symlinks=True, copy_function=_link)
        elif entry.is_symlink():
            os.symlink(os.readlink(entry.path), new / entry.name)
        else:
            _link(entry.path, str(new / entry.name))


def _link(src: str, dst: str) -> None:
    try:
        os.link(src, dst)
    except OSError:
        shutil.copy2(src, dst)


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
