"""Times given as text (command-line options): seconds, or with a unit, ``0.08``, ``0.08s``
or ``80ms``.

One parser for every delay a user types (``--delay`` of ``dsest ingest csv|mcap|mat|rosbag``
and of ``dsest plan``, ``--delays`` of ``dsest ingest synth`` and ``dsest run``,
``--max-delay``) and for the trial lengths of ``dsest plan --duration``, so that they all
accept the same units and refuse a bad value (not a number, nan, inf, negative) with the
same :class:`~dsest.errors.ConfigError`, naming the parameter.
"""

from __future__ import annotations

import math

from dsest.errors import ConfigError

__all__ = ["FORM", "UNITS", "parse_delay", "parse_delays", "parse_durations"]

#: The units a time may carry, as the number of them in a second, longest name first; a
#: plain number is seconds. (80ms is 80 / 1000, correctly rounded: 0.08 exactly as typed.)
UNITS: dict[str, float] = {"ms": 1000.0, "s": 1.0}

#: How a time is written, for the messages.
FORM = "e.g. 0.08, 0.08s or 80ms"


def _seconds(text: str) -> float | None:
    """The seconds ``text`` says (``0.08``, ``0.08s``, ``80ms``, ``80 ms``), None if it is
    not a number with a known unit (nan and inf are numbers here: the callers refuse them)."""
    number, per_second = text.strip().lower(), 1.0
    for unit, count in UNITS.items():
        if number.endswith(unit):
            number, per_second = number[: -len(unit)].rstrip(), count
            break
    try:
        return float(number) / per_second
    except ValueError:
        return None


def parse_delay(text: str, key: str, *, auto: bool = False) -> float:
    """A one-way delay in seconds from ``text`` (``0.08``, ``0.08s``, ``80ms``).

    ConfigError naming ``key`` for anything else and for a delay that is not finite or
    is negative. ``auto``: say in the message that ``auto`` is also accepted (the caller
    handles it before calling).
    """
    value = _seconds(text)
    if value is None:
        choices = (
            "a number of seconds or 'auto' (e.g. 0.08, 80ms or auto)"
            if auto
            else f"a number of seconds ({FORM})"
        )
        raise ConfigError(f"must be {choices}, got {text!r}", key=key)
    if not (math.isfinite(value) and value >= 0):
        raise ConfigError(
            f"must be a finite number of seconds >= 0 ({FORM}), got {text!r}", key=key
        )
    return value + 0.0  # -0.0 -> 0.0


def parse_delays(text: str, key: str) -> list[float]:
    """Comma-separated delays (``0,80ms,0.16``), each as :func:`parse_delay` reads it."""
    items = [item.strip() for item in text.split(",") if item.strip()]
    if not items:
        raise ConfigError(f"needs at least one delay ({FORM})", key=key)
    return [parse_delay(item, key) for item in items]


def parse_durations(text: str, key: str) -> list[float]:
    """Comma-separated trial lengths in seconds (``10,20,40``, ``500ms``), each finite and
    > 0; ConfigError naming ``key`` otherwise."""
    items = [item.strip() for item in text.split(",") if item.strip()]
    if not items:
        raise ConfigError(f"needs at least one length ({FORM})", key=key)
    out = []
    for item in items:
        value = _seconds(item)
        if value is None:
            raise ConfigError(f"must be a number of seconds ({FORM}), got {item!r}", key=key)
        if not (math.isfinite(value) and value > 0):
            raise ConfigError(
                f"must be a finite number of seconds > 0 ({FORM}), got {item!r}", key=key
            )
        out.append(value)
    return out
