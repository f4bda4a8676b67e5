"""One input file pinned open: its samples, metadata and SHA-256 come from the same bytes.

A file is opened once (:class:`PinnedFile`); the reader maps it through the descriptor
and its SHA-256 is computed from the descriptor on a background thread. Its identity
(:class:`FileIdentity`: size, modification time, inode) before and after the read tells
a file modified while dsest was reading it (:data:`MODIFIED`). A pipe's bytes are hashed
as they pass (:class:`HashingReader`).
"""

from __future__ import annotations

import hashlib
import io
import os
import threading
from typing import IO, Any, NamedTuple

from dsest.errors import InputError, excerpt


class HashingReader(io.RawIOBase):
    """A read-only stream that hashes every byte it passes on (for stdin's SHA-256)."""

    def __init__(self, raw: IO[bytes]) -> None:
        self._raw = raw
        self.digest = hashlib.sha256()

    def readable(self) -> bool:
        return True

    def readinto(self, buffer: Any) -> int:
        data = self._raw.read(len(buffer))
        n = len(data)
        buffer[:n] = data
        self.digest.update(data)
        return n


#: What identifies one version of a file: (device, inode, size, mtime, ctime), see
#: :func:`version_key`.
VersionKey = tuple[int, int, int, int, int]

#: SHA-256 of the files this process has hashed, by (device, inode, size, mtime, ctime):
#: ``dsest run`` reads its trials file twice (estimate, then report) and hashes it once.
#: The change time cannot be set by a user and moves with every write, so a file
#: rewritten in between never matches its old entry.
_DIGESTS: dict[VersionKey, str] = {}

#: The problem of a file that changed while it was read (its size, modification time or
#: inode moved): reported instead of whatever decoding error the new bytes gave.
MODIFIED = (
    "the file was modified while dsest was reading it; run again once whatever "
    "writes it has finished"
)


def version_key(st: os.stat_result) -> VersionKey:
    """The key under which the SHA-256 of this version of a file is remembered: device,
    inode, size, modification and change times (ns) of its ``stat``."""
    return (st.st_dev, st.st_ino, st.st_size, st.st_mtime_ns, st.st_ctime_ns)


class FileIdentity(NamedTuple):
    """What tells two versions of a file apart without reading it: its size (bytes),
    modification time (ns) and inode, as :meth:`PinnedFile.check_unchanged` compares
    them (the device is left out: it differs between the machines of a cluster that
    mount the same shared filesystem)."""

    size: int
    mtime_ns: int
    inode: int

    @classmethod
    def of(cls, st: os.stat_result) -> FileIdentity:
        """The identity of a file from its ``os.stat``/``os.fstat``."""
        return cls(st.st_size, st.st_mtime_ns, st.st_ino)


class PinnedFile:
    """One open file descriptor that both the reader and the SHA-256 use.

    The reader maps the file through ``/proc/self/fd/N`` (the same inode, whatever
    happens to the path meanwhile) and the hash is read from the descriptor in a
    background thread (hashlib and ``os.preadv`` release the GIL), so samples,
    metadata and SHA-256 all come from the same bytes even if the file is replaced
    by a rename. An in-place rewrite is caught by comparing ``fstat`` before and
    after (size, modification time, inode).
    """

    def __init__(self, name: str, fd: int, hashing: bool = True) -> None:
        self.name = name
        self.fd = fd
        self._stat = os.fstat(fd)
        self._value: str | None = _DIGESTS.get(version_key(self._stat))
        self._error: BaseException | None = None
        self._thread = threading.Thread(target=self._hash, daemon=True)
        self._hashed = hashing
        if self._value is None and hashing:
            self._thread.start()

    @property
    def identity(self) -> FileIdentity:
        """Size, modification time and inode of the file when it was opened."""
        return FileIdentity.of(self._stat)

    @property
    def hashing(self) -> bool:
        """Whether the background hash is still running."""
        return self._thread.is_alive()

    def _join(self) -> None:
        if self._thread.ident is not None:  # not started when the digest was known
            self._thread.join()

    @property
    def reopen_path(self) -> str:
        """A path that opens this very file (Linux ``/proc/self/fd``), else the name."""
        proc = f"/proc/self/fd/{self.fd}"
        return proc if os.path.exists(proc) else self.name

    def _hash(self) -> None:
        try:
            digest = hashlib.sha256()
            buffer = bytearray(1 << 20)
            view = memoryview(buffer)
            offset = 0
            while n := os.preadv(self.fd, [buffer], offset):
                digest.update(view[:n])
                offset += n
            self._value = digest.hexdigest()
        except BaseException as exc:  # re-raised in sha256()
            self._error = exc

    def sha256(self) -> str:
        """The digest, after checking that the file did not change while it was read."""
        self._join()
        if self._error is not None:
            raise InputError(f"cannot read the file: {first_line(self._error)}", file=self.name)
        self.check_unchanged()
        if self._value is None and not self._hashed:
            raise ValueError(f"{self.name} was opened with hashing=False: no SHA-256")
        assert self._value is not None
        _DIGESTS[version_key(self._stat)] = self._value
        return self._value

    def changed(self) -> bool:
        """Whether the file's size, modification time or inode differ from when it was
        opened (it was rewritten in place meanwhile)."""
        try:
            now = os.fstat(self.fd)
        except OSError:
            return False
        before = self._stat
        return (now.st_size, now.st_mtime_ns, now.st_ino) != (
            before.st_size,
            before.st_mtime_ns,
            before.st_ino,
        )

    def check_unchanged(self) -> None:
        if self.changed():
            raise InputError(MODIFIED, file=self.name)

    def close(self) -> None:
        self._join()
        if self.fd >= 0:
            os.close(self.fd)
            self.fd = -1


def first_line(exc: BaseException) -> str:
    """The first line of an error's message (at most 200 characters), for a problem."""
    text = str(exc).strip().splitlines()
    return excerpt(text[0], 200) if text else type(exc).__name__


__all__ = [
    "MODIFIED",
    "FileIdentity",
    "HashingReader",
    "PinnedFile",
    "VersionKey",
    "first_line",
    "version_key",
]
