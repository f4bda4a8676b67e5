"""Refusing an output before any work is done (ConfigError, exit 2): a file output whose
extension, folder, name, permissions or free space would make it fail once the work is
done, one that is an input, binary on a terminal."""

from __future__ import annotations

import os
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import IO

from dsest.errors import ConfigError, name_limits, os_problem, short_path
from dsest.tableformat import STDIO, OutputFormat, output_format
from dsest.temporaries import temp_name


def check_output(
    dest: str | Path,
    kind: str = "results",
    inputs: Sequence[str | Path] = (),
    stdout: IO[bytes] | None = None,
) -> OutputFormat:
    """Refuse an output before any work is done (ConfigError, exit 2); returns its format.

    Refused: an extension that says no format ``kind`` can be written in; ``-`` on
    a terminal; a folder given as a file; a missing output folder; an output the file
    system would refuse (:func:`check_writable`); an output that is one of ``inputs``
    (the same path, a symlink to it or a hard link: same device and inode).
    """
    if str(dest) != STDIO and Path(dest).is_dir():
        raise ConfigError(f"{str(dest)!r} is a folder; give a file name", key="output")
    fmt = output_format(dest, kind)
    if fmt == "arrow_stream":
        check_not_terminal(stdout if stdout is not None else sys.stdout.buffer)
        return fmt
    path = Path(dest)
    folder = path.parent if str(path.parent) else Path(".")
    if not folder.is_dir():
        raise ConfigError(f"the output folder {str(folder)!r} does not exist", key="output")
    check_writable(dest)
    try:
        out = os.stat(path)
    except OSError:
        return fmt
    for name in inputs:
        if str(name) == STDIO:
            continue
        try:
            st = os.stat(name)
        except OSError:
            continue
        if (st.st_dev, st.st_ino) == (out.st_dev, out.st_ino):
            raise ConfigError(
                f"{str(dest)!r} is the input {str(name)!r}; writing it would "
                "destroy the input; choose another output",
                key="output",
            )
    return fmt


#: Free space under which an output is refused before any work (:func:`check_writable`):
#: no dsest output fits in less.
MIN_FREE_BYTES = 16 * 1024


def check_writable(dest: str | Path, key: str = "output") -> None:
    """Refuse (ConfigError naming ``key``, exit 2), before any work, an output that the file
    system would refuse once the work is done.

    ``dest`` is a file or a folder output (a report, a sweep); its folder must exist (the
    callers check it). Refused: a name or a path too long for the file system (NAME_MAX,
    PATH_MAX), counting the hidden temporary that is written beside it
    (``.NAME.PID.HEX.staging``); a folder where no file can be created (a real check: a
    temporary file is created there and removed, which catches permissions, a read-only
    file system and a file system without free inodes, for root too); a file system with
    less than :data:`MIN_FREE_BYTES` free. ``-`` (stdout) is not checked. A disk that
    fills up during the work is reported when it does (``dsest.errors.os_problem``).
    """
    if str(dest) == STDIO:
        return
    given = str(dest)
    path = os.path.abspath(given)
    folder = os.path.dirname(path)
    name_max, path_max = name_limits(folder)
    extra = len(temp_name(path, "staging").name) - len(os.path.basename(path))
    name = os.path.basename(path)
    if len(os.fsencode(name)) + extra > name_max:
        raise ConfigError(
            f"{short_path(given)}: the name is too long for the file system "
            f"({len(os.fsencode(name))} bytes; at most {name_max - extra} here); "
            "choose a shorter name",
            key=key,
        )
    if len(os.fsencode(path)) + extra >= path_max:
        raise ConfigError(
            f"{short_path(given)}: the path is too long for the file system "
            f"({len(os.fsencode(path))} bytes; at most {path_max - 1 - extra}); "
            "choose a shorter path",
            key=key,
        )
    probe = temp_name(given.rstrip("/") or given)
    try:
        os.close(os.open(probe, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o600))
    except OSError as exc:
        problem = os_problem(exc) or f"{short_path(given)}: cannot be written: {exc.strerror}"
        raise ConfigError(problem, key=key) from None
    try:
        os.unlink(probe)
    except OSError as exc:  # a sticky folder of someone else's, say: it cannot be replaced
        problem = os_problem(exc) or f"{short_path(given)}: cannot be written: {exc.strerror}"
        raise ConfigError(problem, key=key) from None
    try:
        st = os.statvfs(folder)
    except OSError:
        return
    free = (st.f_bfree if os.geteuid() == 0 else st.f_bavail) * st.f_frsize
    if st.f_blocks and free < MIN_FREE_BYTES:  # f_blocks 0: a file system that does not say
        raise ConfigError(
            f"{short_path(given)}: the file system is full ({free // 1024} KiB "
            "free); free some space, or choose a folder on another file system",
            key=key,
        )


def check_not_terminal(stream: IO[bytes]) -> None:
    """Refuse (ConfigError) to write binary to a terminal."""
    isatty = getattr(stream, "isatty", None)
    if isatty is not None and isatty():
        raise ConfigError(
            "refusing to write binary data to a terminal; redirect stdout or give a file",
            key="output",
        )


__all__ = ["MIN_FREE_BYTES", "check_not_terminal", "check_output", "check_writable"]
