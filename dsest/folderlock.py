"""The lock of an output folder while a run builds it: ``flock`` on ``.NAME.lock`` beside
it (:class:`FolderLock`); a second run into the same folder stops at once
(:class:`FolderBusy`, naming the process that holds the lock)."""

from __future__ import annotations

import contextlib
import errno
import fcntl
import os
from pathlib import Path

from dsest.errors import ConfigError


class FolderBusy(ConfigError):
    """Another live dsest process is writing the same folder."""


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
                raise FolderBusy(
                    f"another dsest run (PID {holder}) is writing {self.folder}; "
                    "wait for it to finish or choose another folder",
                    key="output",
                ) from None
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
            problem = (
                f"{self.path} is a folder, {where}; remove or rename it, or choose "
                "another output folder"
            )
        elif exc.errno == errno.ELOOP:
            problem = (
                f"{self.path} is a symbolic link, {where}; remove it, or choose "
                "another output folder"
            )
        elif exc.errno in (errno.EACCES, errno.EPERM, errno.EROFS):
            problem = (
                f"cannot create the lock file {self.path} ({exc.strerror}): "
                f"{self.path.parent} is not writable; make it writable, or choose "
                "another output folder"
            )
        else:
            problem = (
                f"cannot use the lock file {self.path} ({exc.strerror}), {where}; "
                "choose another output folder"
            )
        return ConfigError(problem, key="output")


__all__ = ["FolderBusy", "FolderLock"]
