"""Run a command that must be refused at once, bounded in memory and time: a size guard's
test must not take the machine's memory or minutes when the guard is missing (it then
fails with a MemoryError, exit 1, or a timeout, instead of running on)."""

from __future__ import annotations

import resource
import subprocess
import time
from collections.abc import Sequence
from dataclasses import dataclass

#: Address space of the child: enough for dsest's imports, far from a runaway allocation.
MEMORY_BYTES = 3 << 30


@dataclass(frozen=True)
class Outcome:
    """What the bounded run did: its exit code (None: killed at the timeout), output and
    seconds."""

    returncode: int | None
    stdout: str
    stderr: str
    seconds: float


def _limit() -> None:
    resource.setrlimit(resource.RLIMIT_AS, (MEMORY_BYTES, MEMORY_BYTES))


def bounded_run(args: Sequence[str], timeout_s: float = 30.0, cwd: str | None = None) -> Outcome:
    """Run ``args`` with at most :data:`MEMORY_BYTES` of address space for ``timeout_s``."""
    start = time.monotonic()
    try:
        done = subprocess.run(
            list(args),
            capture_output=True,
            text=True,
            timeout=timeout_s,
            preexec_fn=_limit,
            cwd=cwd,
        )
    except subprocess.TimeoutExpired as exc:

        def text(data: bytes | str | None) -> str:
            return data.decode(errors="replace") if isinstance(data, bytes) else data or ""

        return Outcome(None, text(exc.stdout), text(exc.stderr), time.monotonic() - start)
    return Outcome(done.returncode, done.stdout, done.stderr, time.monotonic() - start)
