"""Error types shared by every dsest package.

Library code raises these; it knows nothing of exit codes or command-line flags.
``dsest.cli.common`` maps them: :class:`InputError` and :class:`DegenerateFitError`
(bad input data) to exit code 3, :class:`ConfigError` (invalid parameters) to 2,
anything else to 1. A :class:`ConfigError` names the *parameter* (``eps_m``), and
the CLI shows the flag that sets it (``--eps``).

The messages' one style lives here too: :func:`printable` escapes every control
character of a line written to stderr, and :func:`os_problem` turns an error of the OS
that is the user's to fix (permissions, a full disk, a name too long, a read-only file
system) into one line naming the path the user gave (never a hidden temporary,
:func:`user_path`) and what to do; the CLI exits 2 with it.
"""

from __future__ import annotations

import errno
import os
import re
from collections.abc import Callable
from pathlib import Path

__all__ = [
    "OS_PROBLEMS",
    "ConfigError",
    "DegenerateFitError",
    "DsestError",
    "InputError",
    "excerpt",
    "name_limits",
    "name_os_error",
    "one_line",
    "os_errno",
    "os_error_path",
    "os_problem",
    "printable",
    "short_path",
    "user_path",
]


class DsestError(Exception):
    """Base class of every error dsest raises on purpose."""


class InputError(DsestError):
    """Bad input data: a file, a trial or a column that does not meet the contract.

    The message is one line that names the file, the trial and the column
    (whichever are known) and what is wrong.
    """

    def __init__(
        self,
        problem: str,
        *,
        file: str | Path | None = None,
        trial: str | None = None,
        column: str | None = None,
    ) -> None:
        self.problem = problem
        self.file = None if file is None else str(file)
        self.trial = trial
        self.column = column
        super().__init__(self.one_line())

    def __reduce__(self) -> tuple[Callable[..., InputError], tuple[str | None, ...]]:
        # Keep file/trial/column across processes (worker pools pickle exceptions).
        return (_input_error, (self.problem, self.file, self.trial, self.column))

    def one_line(self) -> str:
        """``file: trial 'id': column 'c': problem`` with the unknown parts left out."""
        parts = []
        if self.file is not None:
            parts.append(self.file)
        if self.trial is not None:
            parts.append(f"trial {self.trial!r}")
        if self.column is not None:
            parts.append(f"column {self.column!r}")
        parts.append(self.problem)
        return ": ".join(parts).replace("\n", " ")

    def located(self, *, file: str | Path | None = None, trial: str | None = None) -> InputError:
        """The same error with the file and/or trial filled in where they were unknown."""
        return InputError(
            self.problem,
            file=self.file if self.file is not None else file,
            trial=self.trial if self.trial is not None else trial,
            column=self.column,
        )


def _input_error(
    problem: str, file: str | None, trial: str | None, column: str | None
) -> InputError:
    return InputError(problem, file=file, trial=trial, column=column)


class ConfigError(DsestError):
    """Invalid parameters (configuration keys or options): exit code 2.

    ``key`` names the offending parameter as the library calls it (a configuration
    key such as ``protocol.repeats`` or a config field such as ``eps_m``), never a
    command-line flag: the CLI maps it to the flag.
    """

    def __init__(self, problem: str, *, key: str | None = None) -> None:
        self.problem = problem
        self.key = key
        super().__init__(problem if key is None else f"{key}: {problem}")

    def __reduce__(self) -> tuple[Callable[..., ConfigError], tuple[str | None, ...]]:
        # Keep the key across processes (worker pools pickle exceptions).
        return (type(self)._rebuild, (self.problem, self.key))

    @classmethod
    def _rebuild(cls, problem: str, key: str | None) -> ConfigError:
        return cls(problem, key=key)


class DegenerateFitError(DsestError):
    """A least-squares fit whose denominator is zero or not finite (no excitation)."""


def printable(text: str) -> str:
    """``text`` with every character that is not printable escaped (``\\x07``, ``\\n``,
    ``\\u200b``), and an undecodable byte of a file name (``os.fsdecode``'s surrogate
    escape) shown as the byte (``\\xff``).

    The one escaping of dsest's messages: every line written to stderr (errors, warnings,
    progress) goes through it, so a BEL or a backspace in a folder or file name, or an
    escape sequence in a file's content, never reaches the terminal raw.
    """
    if text.isprintable():
        return text
    out = []
    for ch in text:
        if ch.isprintable():
            out.append(ch)
        elif 0xDC80 <= ord(ch) <= 0xDCFF:  # a byte that did not decode
            out.append(f"\\x{ord(ch) - 0xDC00:02x}")
        else:
            out.append(ch.encode("unicode_escape").decode("ascii"))
    return "".join(out)


def one_line(text: str) -> str:
    """``text`` as one printable line: line breaks become spaces, other control characters
    are escaped (:func:`printable`)."""
    return printable(text.replace("\r\n", " ").replace("\n", " "))


def excerpt(data: str | bytes, limit: int = 60) -> str:
    """A short, printable quotation of input content for an error message.

    At most ``limit`` characters, control characters and undecodable bytes escaped
    (``\\x00``), quoted with ``repr``, so that an error never echoes raw bytes or a
    long stretch of someone's file.
    """
    if isinstance(data, bytes):
        data = data.decode("utf-8", errors="backslashreplace")
    cut = len(data) > limit
    return repr(printable(data[:limit])) + ("…" if cut else "")


# ------------------------------------------------------------------ errors of the OS

#: A hidden temporary of :mod:`dsest.publish` (``.NAME.PID.HEX.tmp`` or ``.staging``) at the
#: start of a path component: what the user knows of it is NAME, its destination.
_HIDDEN = re.compile(
    r"(?<![^/'\"\s(])\.(?P<name>[^/\x00]+?)\.\d+\.[0-9a-f]{8}\."
    r"(?:tmp|staging)(?=$|[/'\"\s:;,)])"
)

#: What went wrong and what to do, for the errors of the OS that are the user's to fix
#: (permissions, space, names, file systems): the CLI exits 2 with them, not 1.
OS_PROBLEMS: dict[int, tuple[str, str]] = {
    errno.EACCES: ("permission denied", "check its permissions, or choose another folder"),
    errno.EPERM: ("operation not permitted", "check its permissions, or choose another folder"),
    errno.EROFS: (
        "the file system is read-only",
        "choose a folder on a file system that can be written",
    ),
    errno.ENOSPC: (
        "no space left on the device",
        "free some space, or choose a folder on another file system",
    ),
    errno.EDQUOT: (
        "the disk quota is exceeded",
        "free some space, or choose a folder on another file system",
    ),
    errno.EFBIG: (
        "the file is too large for the file system",
        "choose a folder on another file system",
    ),
    errno.ENAMETOOLONG: (
        "the name is too long for the file system",
        "choose a shorter name or a shorter path",
    ),
    errno.EISDIR: ("is a folder, not a file", "give a file name"),
    errno.ENOTDIR: ("a part of the path is not a folder", "check the path"),
    errno.ENOENT: ("no such file or folder", "check the path"),
    errno.EEXIST: ("exists already", "move it away, or choose another name"),
    errno.ELOOP: ("too many levels of symbolic links", "check the path"),
    errno.EMLINK: ("too many links", "choose another folder"),
    errno.ETXTBSY: ("the file is busy", "run again when whatever uses it has finished"),
    errno.EBUSY: ("the file or device is busy", "run again when whatever uses it has finished"),
    errno.EIO: ("input/output error", "check the disk or the network share, then run again"),
    errno.ESTALE: ("stale file handle (a network share changed under dsest)", "run again"),
    errno.EMFILE: ("too many open files", "raise the limit (ulimit -n) or use fewer --jobs"),
    errno.ENFILE: ("too many open files in the system", "close other programs or use fewer --jobs"),
}

#: A path quoted in pyarrow's OSError messages (``Failed to open local file 'PATH'``).
_ARROW_PATH = re.compile(r"local file '(?P<path>[^']*)'")
#: The error number in the message of an OSError that has none of its own: Rust's
#: ``(os error 28)`` (polars), pyarrow's ``[errno 28]``.
_ERRNO_TEXT = re.compile(r"\(os error (?P<a>\d+)\)|\[errno (?P<b>\d+)\]", re.IGNORECASE)


def os_errno(exc: BaseException) -> int | None:
    """The error number of an OSError, also when only its message says it (polars)."""
    if not isinstance(exc, OSError):
        return None
    if exc.errno is not None:
        return exc.errno
    found = _ERRNO_TEXT.search(_text(exc))
    return int(found["a"] or found["b"]) if found else None


def _text(exc: OSError) -> str:
    """What an OSError says, whatever its filename (``str`` changes once one is set)."""
    return exc.strerror or " ".join(str(a) for a in exc.args)


def name_os_error(exc: BaseException, path: str | Path) -> None:
    """Let an OSError of a writer that says no path (pyarrow's, polars', a plain write on a
    full disk) name ``path``, the file it was writing (as the user knows it)."""
    if isinstance(exc, OSError) and exc.filename is None and not _ARROW_PATH.search(_text(exc)):
        if exc.errno is None and (number := os_errno(exc)) is not None:
            exc.errno, exc.strerror = number, _text(exc)  # so that str() still says it
        exc.filename = str(path)


def user_path(text: str) -> str:
    """``text`` with every hidden temporary of a destination (``.NAME.PID.HEX.tmp``,
    ``.NAME.PID.HEX.staging``) replaced by the destination's name: what an error about a
    file being written shows is the file the user asked for, never its temporary."""
    return _HIDDEN.sub(lambda m: m["name"], text) if "." in text else text


def short_path(path: str, each: int = 60, limit: int = 200) -> str:
    """``path`` for a message: each component longer than ``each`` characters is cut,
    ``…`` and its length in bytes marking the cut; a path still longer than ``limit``
    keeps its start and its end around ``…`` and says its length."""
    parts = path.split("/")
    if len(path) <= limit and all(len(p) <= each for p in parts):
        return path
    text = "/".join(
        p if len(p) <= each else f"{p[: each - 20]}…({len(os.fsencode(p))} bytes)" for p in parts
    )
    if len(text) > limit:
        size = len(os.fsencode(path))
        text = f"{text[: limit // 3]}…{text[-limit // 2 :]} (a path of {size} bytes)"
    return text


def name_limits(path: str | Path) -> tuple[int, int]:
    """The file system's NAME_MAX and PATH_MAX (bytes) where ``path`` is or would be
    (asked of its nearest existing folder; 255 and 4096, Linux's, when it cannot say)."""
    folder = os.path.abspath(path)
    while folder != os.path.dirname(folder) and not os.path.isdir(folder):
        folder = os.path.dirname(folder)
    limits = []
    for name, default in (("PC_NAME_MAX", 255), ("PC_PATH_MAX", 4096)):
        try:
            limits.append(int(os.pathconf(folder, name)) or default)
        except (OSError, ValueError):
            limits.append(default)
    return limits[0], limits[1]


def os_error_path(exc: OSError) -> str | None:
    """The path an OSError is about, as the user knows it (hidden temporaries mapped to
    their destinations), or None if it does not say."""
    path = exc.filename
    if path is None and exc.strerror:
        found = _ARROW_PATH.search(str(exc.strerror))
        path = found["path"] if found else None
    if path is None:
        return None
    return user_path(os.fsdecode(path) if isinstance(path, bytes) else str(path))


def os_problem(exc: BaseException, path: str | None = None) -> str | None:
    """One line for an error of the OS that is the user's to fix (:data:`OS_PROBLEMS`):
    the path, what went wrong, what to do; None for any other error.

    The path is the one the error names, else ``path`` (the output being written, when
    the caller knows it), shown as the user knows it (:func:`user_path`) and with long
    names cut (:func:`short_path`).
    """
    number = os_errno(exc)
    if not isinstance(exc, OSError) or number not in OS_PROBLEMS:
        return None
    what, todo = OS_PROBLEMS[number]
    where = os_error_path(exc) or (None if path is None else user_path(str(path)))
    if number == errno.ENAMETOOLONG and where is not None:
        name_max, path_max = name_limits(where)
        if max(len(os.fsencode(p)) for p in where.split("/")) > name_max:
            what += f" (a name has at most {name_max} bytes)"
        elif len(os.fsencode(os.path.abspath(where))) >= path_max:
            what += f" (a path has at most {path_max - 1} bytes)"
    line = f"{what}; {todo}" if where is None else f"{short_path(where)}: {what}; {todo}"
    return one_line(line)
