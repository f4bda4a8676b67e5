"""Following a live input (``dsest track --follow``): a pipe, or a file that may still
grow, read blocking until its writer closes it or it stops growing; every byte hashed."""

from __future__ import annotations

import hashlib
import io
import os
import stat
import sys
import time
from pathlib import Path
from typing import IO, Any

from dsest.errors import ConfigError, InputError
from dsest.tableformat import STDIO


class LiveInput(io.RawIOBase):
    """A blocking reader of a pipe or a growing file: ``read(n)`` returns ``n`` bytes or EOF.

    A pipe ends when its writer closes it. A regular file is polled every
    ``poll_s`` at its end until more bytes arrive; with ``idle_timeout_s`` it
    ends after that long without growth (``timed_out`` is then True). Every
    byte read is hashed (``digest``).
    """

    def __init__(
        self,
        fd: int,
        idle_timeout_s: float | None = None,
        poll_s: float = 0.02,
        close_fd: bool = False,
    ) -> None:
        super().__init__()
        self.fd = fd
        self.regular = stat.S_ISREG(os.fstat(fd).st_mode)
        self.idle_timeout_s = idle_timeout_s
        self.poll_s = poll_s
        self.timed_out = False
        self.digest = hashlib.sha256()
        self._close_fd = close_fd

    def readable(self) -> bool:
        return True

    def read(self, n: int = -1) -> bytes:
        if n is None or n < 0:
            n = sys.maxsize
        chunks: list[bytes] = []
        got = 0
        idle_since: float | None = None
        while got < n:
            data = os.read(self.fd, min(n - got, 1 << 20))
            if data:
                chunks.append(data)
                got += len(data)
                idle_since = None
                continue
            if not self.regular or self.timed_out:
                break
            now = time.monotonic()
            idle_since = now if idle_since is None else idle_since
            if self.idle_timeout_s is not None and now - idle_since >= self.idle_timeout_s:
                self.timed_out = True
                break
            time.sleep(self.poll_s)
        out = b"".join(chunks)
        self.digest.update(out)
        return out

    def readinto(self, buffer: Any) -> int:
        data = self.read(len(buffer))
        buffer[: len(data)] = data
        return len(data)

    def close(self) -> None:
        if self._close_fd and not self.closed:
            os.close(self.fd)
        super().close()


class PrefixedInput(io.RawIOBase):
    """``head`` followed by the rest of ``live`` (the sniffed magic bytes put back)."""

    def __init__(self, head: bytes, live: LiveInput) -> None:
        super().__init__()
        self._head = head
        self._live = live

    def readable(self) -> bool:
        return True

    def read(self, n: int = -1) -> bytes:
        if self._head:
            if n is None or n < 0:
                out, self._head = self._head + self._live.read(), b""
                return out
            out, self._head = self._head[:n], self._head[n:]
            return out + (self._live.read(n - len(out)) if n > len(out) else b"")
        return self._live.read(n)

    def readinto(self, buffer: Any) -> int:
        data = self.read(len(buffer))
        buffer[: len(data)] = data
        return len(data)


def open_live(
    src: str | Path, idle_timeout_s: float | None = None, stdin: IO[bytes] | None = None
) -> tuple[str, LiveInput]:
    """Open a file that may still grow, or stdin, for following (``dsest track --follow``).

    Returns the input's name and its :class:`LiveInput`.
    """
    name = str(src)
    if name == STDIO:
        stream = stdin if stdin is not None else sys.stdin.buffer
        try:
            fd = stream.fileno()
        except (AttributeError, OSError, io.UnsupportedOperation):
            raise ConfigError(
                "--follow needs a real stdin (a pipe or a file)", key="follow"
            ) from None
        return "<stdin>", LiveInput(fd, idle_timeout_s)
    path = Path(name)
    if not path.exists():
        raise InputError("no such file", file=name)
    if path.is_dir():
        raise InputError("is a directory", file=name)
    fd = os.open(path, os.O_RDONLY)
    return name, LiveInput(fd, idle_timeout_s, close_fd=True)


__all__ = ["LiveInput", "PrefixedInput", "open_live"]
