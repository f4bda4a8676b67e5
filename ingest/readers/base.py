"""What every hardware-log reader shares: the series it returns, time checks, field paths.

A reader turns one log file and one mapping source into a :class:`Series` per
channel: timestamps in seconds on the source's own clock (unit applied, clock
offset not yet) and values in SI units (scale and offset applied).
"""

from __future__ import annotations

import re
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from dsest.errors import InputError
from dsest.ingest.guards import grid_bytes, memory_problem
from dsest.ingest.mapping import ChannelSpec

__all__ = [
    "TIME_FIELDS",
    "PathError",
    "Series",
    "check_times",
    "check_values",
    "describe_value",
    "is_number",
    "parse_path",
    "resolve",
    "stamp_seconds",
    "time_fields",
]


@dataclass(frozen=True)
class Series:
    """One channel's samples: ``t`` (s, shape (n,), strictly increasing) and ``v`` (SI, (n,))."""

    t: np.ndarray
    v: np.ndarray

    def shifted(self, offset_s: float) -> Series:
        """The same samples with ``offset_s`` added to every timestamp."""
        return self if offset_s == 0.0 else Series(self.t + offset_s, self.v)


def check_times(
    t: np.ndarray,
    file: str,
    key: str,
    *,
    sort: bool = False,
    values: Sequence[np.ndarray] = (),
    describe: Callable[[int], str] | None = None,
) -> tuple[np.ndarray, list[np.ndarray]]:
    """Check timestamps ``t`` (s) of one channel and return them with ``values``, sorted.

    Non-finite timestamps and duplicates are an :class:`InputError`. With
    ``sort`` (MCAP, read in file order) the samples are put in time order first;
    without it (CSV, .mat: a logger writes in order) a timestamp that goes
    backwards is an error too. ``describe(i)`` names sample ``i`` in messages
    (e.g. "line 12").
    """
    describe = describe or (lambda i: f"sample {i + 1}")
    if t.size == 0:
        raise InputError(f"{key}: no samples", file=file)
    bad = ~np.isfinite(t)
    if bad.any():
        i = int(np.flatnonzero(bad)[0])
        raise InputError(f"{key}: non-finite timestamp {t[i]} at {describe(i)}", file=file)
    order: np.ndarray | None = None
    if sort:
        permutation = np.argsort(t, kind="stable")
        if (permutation != np.arange(t.size)).any():
            order = permutation
            t = t[order]
            values = [v[order] for v in values]
    with np.errstate(over="ignore", invalid="ignore"):  # huge stamps: inf steps, no warning
        steps = np.diff(t)
    _check_span(t, steps, file, key, describe, order)
    if (steps <= 0).any():
        i = int(np.flatnonzero(steps <= 0)[0])
        j, k = (i, i + 1) if order is None else (int(order[i]), int(order[i + 1]))
        if steps[i] == 0:
            raise InputError(
                f"{key}: duplicate timestamp {float(t[i])!r} s at {describe(j)} and {describe(k)}",
                file=file,
            )
        raise InputError(
            f"{key}: timestamps go backwards at {describe(k)} ({float(t[i + 1])!r} s "
            f"after {float(t[i])!r} s)",
            file=file,
        )
    return t, list(values)


def _check_span(
    t: np.ndarray,
    steps: np.ndarray,
    file: str,
    key: str,
    describe: Callable[[int], str],
    order: np.ndarray | None,
) -> None:
    """Refuse a channel whose time span, sampled at its own median interval, would not fit
    in memory: a timestamp far beyond the others (named with its row and value)."""
    if t.size < 3:
        return
    positive = steps[steps > 0]
    if positive.size == 0:
        return
    dt = float(np.median(positive))
    n = (float(t[-1]) - float(t[0])) / dt
    problem = memory_problem(grid_bytes(n), "a uniform grid over its time span")
    if problem is None:
        return
    i = int(np.argmax(np.abs(steps))) + 1  # the sample after the largest jump
    row = i if order is None else int(order[i])
    raise InputError(
        f"{key}: timestamp {float(t[i]):.6g} s at {describe(row)} is "
        f"{float(steps[i - 1]):.3g} s from the sample before it (median interval "
        f"{dt:.3g} s): {problem}; check the time column and its unit",
        file=file,
    )


def check_values(
    values: np.ndarray,
    spec: ChannelSpec,
    file: str,
    describe: Callable[[int], str] | None = None,
    integer: bool | None = None,
) -> np.ndarray:
    """Check that a channel's raw values are finite and convert them to SI units (float64).

    Integer values (``integer``: whether the log holds the channel as integers; None: from
    the dtype of ``values``) of a position or force are an :class:`InputError` unless the
    mapping gives the channel's ``scale`` (:meth:`ChannelSpec.integer_problem`).
    """
    describe = describe or (lambda i: f"sample {i + 1}")
    values = np.asarray(values)
    if integer is None:
        integer = values.dtype.kind in "iu"
    if integer:
        problem = spec.integer_problem()
        if problem is not None:
            raise InputError(problem, file=file)
    values = values.astype(np.float64, copy=False)
    bad = ~np.isfinite(values)
    if bad.any():
        i = int(np.flatnonzero(bad)[0])
        raise InputError(
            f"mapping key {spec.key}: non-finite value {values[i]} at {describe(i)}", file=file
        )
    with np.errstate(over="ignore", invalid="ignore"):  # checked below, no warning line
        si = spec.to_si(values)
    bad = ~np.isfinite(si)
    if bad.any():
        i = int(np.flatnonzero(bad)[0])
        raise InputError(
            f"mapping key {spec.key}: value {values[i]:.6g} at {describe(i)} "
            f"overflows in SI units (scale {spec.scale:g}, offset {spec.offset:g})",
            file=file,
        )
    return si


_SEGMENT = re.compile(r"([^.\[\]()]+)((?:\[\d+\]|\(\d+\))*)")
_INDEX = re.compile(r"\[(\d+)\]|\((\d+)\)")


def parse_path(path: str) -> tuple[str | int, ...]:
    """A dotted field path as a tuple of keys and 0-based indices.

    ``pose.position.x`` -> ("pose", "position", "x"); ``data[2]`` (0-based) and
    ``signals(2)`` (1-based, MATLAB style) both index a sequence.
    """
    out: list[str | int] = []
    for part in path.split("."):
        m = _SEGMENT.fullmatch(part)
        if not m:
            raise ValueError(f"bad field path {path!r} (at {part!r})")
        out.append(m.group(1))
        for zero, one in _INDEX.findall(m.group(2)):
            index = int(zero) if zero else int(one) - 1
            if index < 0:
                raise ValueError(f"bad field path {path!r}: MATLAB indices start at 1")
            out.append(index)
    return tuple(out)


class PathError(LookupError):
    """A field path that does not resolve; ``at`` is the part that failed."""

    def __init__(self, at: str, available: Sequence[str] | None) -> None:
        self.at = at
        self.available = available
        super().__init__(at)


def _fields_of(obj: Any) -> list[str] | None:
    if isinstance(obj, dict):
        return [str(k) for k in obj]
    slots = getattr(type(obj), "__slots__", None)
    if slots:
        return list(slots)
    if hasattr(obj, "__dict__"):
        return [k for k in vars(obj) if not k.startswith("_")]
    return None


def resolve(obj: Any, path: tuple[str | int, ...]) -> Any:
    """Follow ``path`` through dicts, attribute objects and sequences; raises :class:`PathError`."""
    for part in path:
        if isinstance(part, int):
            try:
                obj = obj[part]
            except (IndexError, KeyError, TypeError) as exc:
                n = len(obj) if hasattr(obj, "__len__") else None
                raise PathError(f"[{part}]", None if n is None else [f"{n} element(s)"]) from exc
            continue
        if isinstance(obj, dict):
            if part not in obj:
                raise PathError(part, _fields_of(obj))
            obj = obj[part]
        else:
            try:
                obj = getattr(obj, part)
            except AttributeError as exc:
                raise PathError(part, _fields_of(obj)) from exc
    return obj


def describe_value(value: Any) -> str:
    """A short description of a non-numeric value for error messages."""
    sequence = (list, tuple, np.ndarray)
    fields = _fields_of(value) if not isinstance(value, (str, bytes, *sequence)) else None
    if fields is not None:
        return f"a message/struct with fields {', '.join(fields[:12])}"
    if isinstance(value, sequence):
        return f"a sequence of {len(value)} element(s)"
    return f"{type(value).__name__} {value!r:.40}"


def is_number(value: Any) -> bool:
    """A real number that is not a bool."""
    return isinstance(value, int | float | np.integer | np.floating) and not isinstance(
        value, bool | np.bool_
    )


#: Field names (seconds, nanoseconds) of a ROS time: ROS 2 ``builtin_interfaces/msg/Time``
#: (and ROS 1 ``time`` as rosbags decodes it), then ROS 1 ``time`` as JSON loggers write it.
TIME_FIELDS: tuple[tuple[str, str], ...] = (("sec", "nanosec"), ("secs", "nsecs"))


def time_fields(value: Any) -> tuple[str, str] | None:
    """The (seconds, nanoseconds) field names of a ROS time ``value``, or None."""
    if isinstance(value, dict):
        get = value.get
    else:

        def get(k: str, obj: Any = value) -> Any:
            return getattr(obj, k, None)

    for s, ns in TIME_FIELDS:
        if is_number(get(s)) and is_number(get(ns)):
            return s, ns
    return None


def stamp_seconds(value: Any) -> float | None:
    """Seconds of a ROS time (``sec``/``nanosec``, ROS 1 ``secs``/``nsecs``), or None."""
    names = time_fields(value)
    if names is None:
        return None
    sec, nsec = (value[n] if isinstance(value, dict) else getattr(value, n) for n in names)
    return float(sec) + float(nsec) * 1e-9
