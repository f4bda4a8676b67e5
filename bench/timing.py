"""What the benchmarks share: the ``dsest`` executable and the timers of one run.

A bench script imports it as a sibling (``python bench/X.py`` puts bench/ first on
``sys.path``).
"""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import ParamSpec, TypeVar

__all__ = ["DSEST", "Child", "run_child", "timed"]

#: The ``dsest`` command of this interpreter's environment.
DSEST = shutil.which("dsest") or str(Path(sys.executable).parent / "dsest")

P = ParamSpec("P")
T = TypeVar("T")


@dataclass(frozen=True)
class Child:
    """One child process: its wall time, peak RSS and CPU time (user + system, from
    ``wait4``), and what it printed on stdout."""

    seconds: float
    peak_rss_bytes: int
    cpu_seconds: float
    stdout: str

    @property
    def peak_rss_mb(self) -> float:
        """The peak RSS in MiB."""
        return self.peak_rss_bytes / (1 << 20)


def run_child(cmd: Sequence[str], env: Mapping[str, str] | None = None) -> Child:
    """Run ``cmd`` to its end and measure it; a failed run ends the bench with its stderr.

    The child's peak RSS is at least the parent's at the moment of the start (``exec``
    keeps the high-water mark): a parent that held big tables would pass it on."""
    with tempfile.TemporaryFile() as out, tempfile.TemporaryFile() as err:
        start = time.perf_counter()
        proc = subprocess.Popen(
            list(cmd), env=None if env is None else dict(env), stdout=out, stderr=err
        )
        _, status, usage = os.wait4(proc.pid, 0)
        elapsed = time.perf_counter() - start
        proc.returncode = os.waitstatus_to_exitcode(status)  # reaped here, not by Popen
        out.seek(0)
        err.seek(0)
        if proc.returncode != 0:
            raise SystemExit(f"failed: {' '.join(cmd)}: {err.read().decode(errors='replace')}")
        return Child(
            elapsed, usage.ru_maxrss * 1024, usage.ru_utime + usage.ru_stime, out.read().decode()
        )


def timed(fn: Callable[P, T], *args: P.args, **kwargs: P.kwargs) -> tuple[float, T]:
    """The wall seconds of ``fn(*args, **kwargs)`` in this process, and its value."""
    start = time.perf_counter()
    value = fn(*args, **kwargs)
    return time.perf_counter() - start, value
