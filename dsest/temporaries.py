"""The hidden temporaries dsest writes beside a destination (``.NAME.PID.HEX.tmp`` files,
``.NAME.PID.HEX.staging`` folders), each naming the process that made it, and the removal
of those a killed run left behind (a live run's are never touched)."""

from __future__ import annotations

import contextlib
import os
import re
import secrets
import shutil
from pathlib import Path

_TEMP = re.compile(r"^\.(?P<name>.+)\.(?P<pid>\d+)\.[0-9a-f]{8}\.(?P<kind>tmp|staging)$")


def temp_name(dest: str | Path, kind: str = "tmp") -> Path:
    """A fresh hidden name next to ``dest`` that records this process: ``.NAME.PID.HEX.kind``."""
    dest = Path(dest)
    return dest.parent / f".{dest.name}.{os.getpid()}.{secrets.token_hex(4)}.{kind}"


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


__all__ = ["pid_alive", "remove_dead_temporaries", "remove_stale", "temp_name"]
