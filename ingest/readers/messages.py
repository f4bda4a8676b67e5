"""Fields of decoded ROS messages (MCAP and ROS bags): channels, times and packet stamps.

The MCAP and rosbag readers decode a topic's messages (dicts for JSON, attribute
objects for ROS 1 and ROS 2) and hand them here, with each message's record time
(the log or bag time, ns), as :class:`TopicPart` s. :func:`topic_series` turns
them into one :class:`~dsest.ingest.readers.base.Series` per mapped channel:

- a channel is a dotted ``field`` path (``pose.position.x``, ``data[0]``);
  ``joint`` picks the element of ``field`` whose entry in the message's
  ``name`` list is that joint (``sensor_msgs/msg/JointState``);
- the time base is the record time (``time.field`` not given) or a message
  field: a ROS time (``builtin_interfaces/msg/Time``: ``sec``/``nanosec``; ROS 1
  ``time``: ``secs``/``nsecs``, or ``sec``/``nanosec`` as rosbags decodes it) or
  a number in ``time.unit``;
- a packet timestamp (``x2_hat_sent``, ``x1_tilde_sent``) is a field like a
  channel and, like the time base, a ROS time (seconds; ``unit`` does not apply)
  or a number in its ``unit``.

Messages of a topic may come in any order (several parts, out-of-order stamps):
the samples are sorted by time per topic.
"""

from __future__ import annotations

from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass, replace
from operator import attrgetter, itemgetter
from pathlib import Path
from typing import Any

import numpy as np

from dsest.errors import InputError, excerpt
from dsest.ingest.guards import name_list
from dsest.ingest.mapping import ChannelSpec, SourceSpec, TimeSpec
from dsest.ingest.readers.base import (
    PathError,
    Series,
    check_times,
    check_values,
    describe_value,
    is_number,
    parse_path,
    resolve,
    stamp_seconds,
    time_fields,
)

__all__ = [
    "TopicPart",
    "channel_values",
    "decode_each",
    "extract",
    "getter",
    "ns_to_seconds",
    "numbers",
    "part_times",
    "seconds_of",
    "stamp_array",
    "topic_series",
]


@dataclass(frozen=True)
class TopicPart:
    """Decoded messages of one topic (one MCAP channel or bag connection), in file order,
    and each message's record time (ns: MCAP log or publish time, the bag's time)."""

    messages: list[Any]
    record_ns: Sequence[int]


def decode_each(
    decode: Callable[[Any], Any],
    data: Iterable[Any],
    *,
    topic: str,
    order: str,
    what: str,
    file: str | Path,
) -> list[Any]:
    """The raw messages ``data`` of the topic ``topic``, each decoded by ``decode``.

    The first that does not decode is an :class:`InputError` naming the file, the topic,
    the message's number counted in ``order`` (``file order``, ``bag order``) and what it
    should have decoded as (``what``: the message encoding or type, as the reader says it).
    """
    out = []
    for i, raw in enumerate(data):
        try:
            out.append(decode(raw))
        except Exception as exc:  # any decoder failure is bad input
            raise InputError(
                f"topic {topic!r}: message {i + 1} ({order}) does not decode as {what}: "
                f"{type(exc).__name__}: {excerpt(str(exc))}",
                file=file,
            ) from exc
    return out


def ns_to_seconds(ns: Sequence[int]) -> np.ndarray:
    """Integer nanoseconds as float64 seconds, shape (n,)."""
    a = np.asarray(ns, dtype=np.int64)
    return (a // 1_000_000_000).astype(np.float64) + (a % 1_000_000_000) * 1e-9


def getter(path: tuple[str | int, ...], sample: Any = None) -> Callable[[Any], Any]:
    """An accessor for ``path``, built for messages shaped like ``sample``.

    Each part is read the way ``sample`` holds it: an index or a dict (JSON) key by
    :func:`operator.itemgetter`, a run of attributes (ROS 1 and ROS 2 messages) by one
    dotted :func:`operator.attrgetter`. A message of another shape makes the accessor
    raise (KeyError, AttributeError, IndexError or TypeError); callers then diagnose
    with :func:`resolve`. Without a ``sample`` that has the path, the accessor walks the
    path in every message (an index for ints and in dicts, else an attribute).
    """
    steps: list[Callable[[Any], Any]] = []
    names: list[str] = []  # attributes not yet in a step
    obj = sample
    try:
        for part in path:
            if isinstance(part, int) or isinstance(obj, dict):
                obj = obj[part]
                if names:
                    steps.append(attrgetter(".".join(names)))
                    names = []
                steps.append(itemgetter(part))
            else:
                obj = getattr(obj, part)
                names.append(part)
    except (KeyError, AttributeError, IndexError, TypeError):

        def walk(obj: Any) -> Any:
            for part in path:
                obj = (
                    obj[part]
                    if isinstance(part, int) or isinstance(obj, dict)
                    else getattr(obj, part)
                )
            return obj

        return walk
    if names:
        steps.append(attrgetter(".".join(names)))
    if len(steps) == 1:
        return steps[0]

    def chain(obj: Any) -> Any:
        for step in steps:
            obj = step(obj)
        return obj

    return chain


def _path_error(exc: PathError, key: str, topic: str, path: str, i: int, file: str) -> InputError:
    where = f"{key}: topic {topic!r} message {i + 1}"
    if exc.available is not None:
        return InputError(
            f"mapping key {where}: field {path!r} not found at {exc.at!r} "
            f"(there: {name_list(exc.available)})",
            file=file,
        )
    return InputError(f"mapping key {where}: field {path!r} not found at {exc.at!r}", file=file)


def extract(
    messages: list[Any], path_text: str, key: str, topic: str, file: str, joint: str | None = None
) -> list[Any]:
    """The value at ``path_text`` (and ``joint``) of every message, diagnosed on failure."""
    try:
        path = parse_path(path_text)
    except ValueError as exc:
        raise InputError(f"mapping key {key}: {exc}", file=file) from exc
    get = getter(path, messages[0] if messages else None)
    if joint is None:
        try:
            return [get(m) for m in messages]
        except (KeyError, AttributeError, IndexError, TypeError):
            pass
        for i, m in enumerate(messages):
            try:
                resolve(m, path)
            except PathError as exc:
                raise _path_error(exc, key, topic, path_text, i, file) from exc
        raise AssertionError("unreachable")  # pragma: no cover
    get_names = getter(("name",), messages[0] if messages else None)
    out = []
    cache_names: Any = None
    cache_index = -1
    for i, m in enumerate(messages):
        try:
            names = get_names(m)
        except (KeyError, AttributeError, TypeError) as exc:
            raise InputError(
                f"mapping key {key}.joint: topic {topic!r} message {i + 1} has "
                "no 'name' list to find the joint in (joint is for "
                "sensor_msgs/msg/JointState-like messages)",
                file=file,
            ) from exc
        if names is not cache_names and names != cache_names:
            try:
                cache_index = list(names).index(joint)
            except ValueError:
                raise InputError(
                    f"mapping key {key}.joint: no joint {joint!r} in topic "
                    f"{topic!r} message {i + 1} (joints: "
                    f"{name_list(names)})",
                    file=file,
                ) from None
            cache_names = names
        try:
            values = resolve(m, path)
        except PathError as exc:
            raise _path_error(exc, key, topic, path_text, i, file) from exc
        try:
            out.append(values[cache_index])
        except (IndexError, TypeError, KeyError) as exc:
            n = len(values) if hasattr(values, "__len__") else 0
            raise InputError(
                f"mapping key {key}: topic {topic!r} message {i + 1}: field "
                f"{path_text!r} has {n} element(s), joint {joint!r} is number "
                f"{cache_index + 1} of name",
                file=file,
            ) from exc
    return out


def numbers(
    values: list[Any], key: str, topic: str, what: str, file: str, keep_integers: bool = False
) -> np.ndarray:
    """``values`` as a float64 array (``keep_integers``: an integer array when every value is
    an integer, so that :func:`check_values` can tell); a value that is not a real number
    (bool, text, a message, a sequence, None) is an :class:`InputError` naming the message."""
    try:
        arr = np.array(values)
    except (ValueError, TypeError):
        arr = None
    if arr is not None and arr.ndim == 1 and arr.dtype.kind in "iuf":
        if keep_integers and arr.dtype.kind in "iu":
            return arr
        return arr.astype(np.float64, copy=False)
    for i, v in enumerate(values):
        if not is_number(v):
            raise InputError(
                f"mapping key {key}: topic {topic!r} message {i + 1}: {what} is "
                f"not numeric ({describe_value(v)})",
                file=file,
            )
    return np.asarray(values, dtype=np.float64)  # e.g. ints beyond int64


def stamp_array(values: list[Any], key: str, topic: str, what: str, file: str) -> np.ndarray | None:
    """Seconds (float64, shape (n,)) of ROS times ``values`` (``sec``/``nanosec``, ROS 1
    ``secs``/``nsecs``), or None when the first value is not such a time. A later value
    that is not a time is an :class:`InputError` naming its message."""
    if not values:
        return np.zeros(0)
    names = time_fields(values[0])
    if names is None:
        return None
    get_s, get_ns = (getter((n,), values[0]) for n in names)
    try:
        sec = np.array([get_s(v) for v in values])
        nsec = np.array([get_ns(v) for v in values])
        if sec.ndim == 1 and nsec.ndim == 1 and sec.dtype.kind in "iu" and nsec.dtype.kind in "iu":
            stamps: np.ndarray = sec.astype(np.float64) + nsec * 1e-9
            return stamps
    except (KeyError, AttributeError, IndexError, TypeError, ValueError):
        pass
    out = np.empty(len(values))
    for i, v in enumerate(values):  # find the value that breaks the pattern
        seconds = stamp_seconds(v)
        if seconds is None:
            raise InputError(
                f"mapping key {key}: topic {topic!r} message {i + 1}: {what} is "
                f"not a time (sec, nanosec): {describe_value(v)}",
                file=file,
            )
        out[i] = seconds
    return out


def seconds_of(
    values: list[Any], key: str, topic: str, what: str, seconds_per_unit: float, file: str
) -> tuple[np.ndarray, bool]:
    """Times ``values`` in seconds and whether they were ROS times: numbers are multiplied
    by ``seconds_per_unit``, ROS times are seconds already."""
    if values and not is_number(values[0]):
        stamps = stamp_array(values, key, topic, what, file)
        if stamps is None:
            raise InputError(
                f"mapping key {key}: topic {topic!r} message 1: {what} is neither "
                f"a number nor a time (sec, nanosec): {describe_value(values[0])}",
                file=file,
            )
        return stamps, True
    return numbers(values, key, topic, what, file) * seconds_per_unit, False


def part_times(spec: TimeSpec, part: TopicPart, topic: str, file: str) -> np.ndarray:
    """The time base (s, shape (n,)) of one part: its record times, or ``spec.field``."""
    if spec.field is None:
        return ns_to_seconds(part.record_ns)
    key = spec.key + ".field"
    values = extract(part.messages, spec.field, key, topic, file)
    return seconds_of(values, key, topic, repr(spec.field), spec.seconds_per_unit, file)[0]


def channel_values(
    messages: list[Any],
    spec: ChannelSpec,
    topic: str,
    file: str,
    describe: Callable[[int], str] | None = None,
) -> np.ndarray:
    """One channel's values in SI units (shape (n,)); a packet timestamp in seconds."""
    assert spec.field is not None
    key = spec.key + ".field"
    what = repr(spec.field) + (f" of joint {spec.joint!r}" if spec.joint else "")
    values = extract(messages, spec.field, key, topic, file, spec.joint)
    if spec.is_stamp:
        seconds, is_time = seconds_of(values, key, topic, what, 1.0, file)
        # A ROS time is seconds whatever the stamp's unit: only its offset_s applies.
        return check_values(seconds, replace(spec, scale=1.0) if is_time else spec, file, describe)
    return check_values(
        numbers(values, key, topic, what, file, keep_integers=True), spec, file, describe
    )


def topic_series(
    source: SourceSpec,
    topic: str,
    specs: Sequence[ChannelSpec],
    parts: Sequence[TopicPart],
    file: str,
    order: str = "file order",
) -> dict[str, Series]:
    """The mapped channels ``specs`` of one topic from its decoded ``parts``, sorted by
    time (the source's time base), one :class:`Series` per channel. ``order`` says in
    messages how the messages were numbered (``file order``, ``bag order``)."""
    assert source.time is not None
    times: list[np.ndarray] = []
    columns: dict[str, list[np.ndarray]] = {s.name: [] for s in specs}

    def describe(i: int) -> str:
        return f"message {i + 1} ({order})"

    for part in parts:
        times.append(part_times(source.time, part, topic, file))
        for spec in specs:
            columns[spec.name].append(channel_values(part.messages, spec, topic, file, describe))
    t = np.concatenate(times)
    names = list(columns)
    stacked = [np.concatenate(columns[n]) for n in names]
    t, ordered = check_times(
        t, file, f"{source.key}: topic {topic!r}", sort=True, values=stacked, describe=describe
    )
    return {name: Series(t, v) for name, v in zip(names, ordered, strict=True)}
