"""Limits checked before work starts: memory and disk for what a run would allocate, and
the delays a trial can have.

Every ingest command projects what it is about to allocate or write (samples ×
columns × 8 bytes) and refuses what cannot fit, before allocating: the caller
chooses the error (:class:`~dsest.errors.ConfigError` when an option or a
configuration key asks for too much, :class:`~dsest.errors.InputError` when the
data do, e.g. a timestamp far beyond the rest of the log). The delay limit
(:func:`delay_problem`) is the same for simulated and logged trials and for
every command that reads a trials file.
"""

from __future__ import annotations

import math
import os
import shutil
from collections.abc import Iterable
from pathlib import Path

from dsest.errors import printable

__all__ = [
    "DELAY_WARN_FRACTION",
    "GRID_COLUMNS",
    "MEMORY_SHARE",
    "SAMPLE_BYTES",
    "available_memory",
    "clip",
    "delay_problem",
    "delay_warning",
    "disk_problem",
    "free_disk",
    "grid_bytes",
    "memory_problem",
    "name_list",
    "size_text",
]

#: Bytes of one float64 sample.
SAMPLE_BYTES = 8
#: Share of the available memory a single run may plan to use.
MEMORY_SHARE = 0.8


def available_memory() -> int:
    """Bytes of memory available to a new allocation without swapping.

    ``MemAvailable`` of ``/proc/meminfo`` (Linux), else free pages × page size
    (``os.sysconf``), else a very large number (no limit known).
    """
    try:
        with open("/proc/meminfo", encoding="ascii") as fh:
            for line in fh:
                if line.startswith("MemAvailable:"):
                    return int(line.split()[1]) * 1024
    except (OSError, ValueError, IndexError):
        pass
    try:
        return int(os.sysconf("SC_AVPHYS_PAGES")) * int(os.sysconf("SC_PAGE_SIZE"))
    except (OSError, ValueError, AttributeError):
        return 1 << 62


def free_disk(dest: str | Path) -> int | None:
    """Free bytes on the file system that would hold ``dest`` (None for stdout or unknown)."""
    if str(dest) == "-":
        return None
    folder = Path(dest).parent if str(Path(dest).parent) else Path(".")
    try:
        return int(shutil.disk_usage(folder).free)
    except OSError:
        return None


def size_text(n_bytes: float) -> str:
    """``n_bytes`` in binary units with three significant digits (``1.45 TiB``)."""
    value = float(n_bytes)
    for unit in ("B", "KiB", "MiB", "GiB", "TiB", "PiB"):
        if abs(value) < 1024 or unit == "PiB":
            return f"{value:.3g} {unit}"
        value /= 1024
    raise AssertionError  # pragma: no cover


def memory_problem(need_bytes: float, what: str) -> str | None:
    """Why ``need_bytes`` of memory for ``what`` cannot be allocated, or None if it can."""
    have = available_memory()
    if not math.isfinite(need_bytes) or need_bytes > MEMORY_SHARE * have:
        return (
            f"{what} would need {size_text(need_bytes)} of memory; {size_text(have)} is available"
        )
    return None


def disk_problem(need_bytes: float, dest: str | Path, what: str) -> str | None:
    """Why ``need_bytes`` for ``what`` cannot be written next to ``dest``, or None.

    Nothing is checked for ``-`` (stdout). The need is an upper bound: a
    compressed trials file is smaller.
    """
    free = free_disk(dest)
    if free is None:
        return None
    if not math.isfinite(need_bytes) or need_bytes > free:
        return (
            f"{what} would write up to {size_text(need_bytes)}; the file system of "
            f"{dest} has {size_text(free)} free"
        )
    return None


def delay_problem(delay_s: float, duration_s: float) -> str | None:
    """Why a one-way delay ``delay_s`` (s) cannot be used in a trial of ``duration_s`` (s).

    The round trip 2δ must be shorter than the trial (``x1_tilde = x1(t - 2δ)``
    would otherwise be history only) and δ finite and >= 0. None when it is fine.
    """
    if not (math.isfinite(delay_s) and delay_s >= 0):
        return f"delay {delay_s!r} s must be finite and >= 0"
    if 2.0 * delay_s >= duration_s:
        return (
            f"delay {delay_s:g} s is too long for a {duration_s:g} s trial: the round trip "
            f"2δ = {2.0 * delay_s:g} s must be shorter than the trial (delays are in "
            "seconds)"
        )
    return None


#: A round trip 2δ longer than this fraction of a trial is warned about when logs are
#: ingested (``dsest ingest csv|mcap|mat|rosbag``): most likely a delay in the wrong unit
#: (``--delay 10`` meant as 10 ms on a 40 s trial). The fraction at which ``dsest estimate``
#: flags the same trial ``delay_vs_duration``; 2δ >= the trial stays an error
#: (:func:`delay_problem`).
DELAY_WARN_FRACTION = 0.1


def delay_warning(delay_s: float, duration_s: float) -> str | None:
    """Why a usable one-way delay ``delay_s`` (s) is suspicious in a trial of ``duration_s``
    (s): its round trip is over :data:`DELAY_WARN_FRACTION` of the trial. None when not."""
    if not (math.isfinite(delay_s) and math.isfinite(duration_s) and duration_s > 0):
        return None
    trip = 2.0 * delay_s
    if trip <= DELAY_WARN_FRACTION * duration_s:
        return None
    text = (
        f"the round trip 2δ = {trip:.4g} s of the delay {delay_s:.4g} s is "
        f"{100.0 * trip / duration_s:.0f} % of the {duration_s:.3g} s trial (over "
        f"{100 * DELAY_WARN_FRACTION:g} %)"
    )
    if delay_s >= 1.0:
        return text + (
            f"; delays are in seconds: a delay of {delay_s:.4g} ms is written {delay_s:.4g}ms"
        )
    return text + "; is the delay right?"


#: Columns of float64 samples a trial holds while it is aligned and written (the trials
#: columns, the realised delays and the interpolation's temporaries).
GRID_COLUMNS = 20


def grid_bytes(n_samples: float, columns: int = GRID_COLUMNS) -> float:
    """Bytes of ``n_samples`` rows of ``columns`` float64 columns."""
    return float(n_samples) * columns * SAMPLE_BYTES


def clip(text: str, limit: int = 60) -> str:
    """``text`` cut to ``limit`` characters (``…`` marks the cut), for a name read from a
    file (a trial id, a column) that an error quotes with ``repr``; content quoted in a
    message goes through :func:`dsest.errors.excerpt`."""
    return text if len(text) <= limit else text[:limit] + "…"


def name_list(items: Iterable[object], limit: int = 100, each: int = 40) -> str:
    """Names read from a file (columns, topics, fields), comma-separated for an error
    message: each escaped and cut to ``each`` characters, the list cut after about
    ``limit`` characters with how many were left out."""
    names = [str(item) for item in items]
    out: list[str] = []
    total = 0
    for i, name in enumerate(names):
        text = printable(name[:each]) + ("…" if len(name) > each else "")
        if out and total + len(text) > limit:
            out.append(f"… ({len(names) - i} more)")
            break
        out.append(text)
        total += len(text) + 2
    return ", ".join(out)
