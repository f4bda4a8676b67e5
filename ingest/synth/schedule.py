"""Stiffness schedules: a novice stiffness k0(t) that steps or ramps during a trial.

A schedule is written as text, in the config file (``protocol.k0 = [60, "60>120@30"]``)
or on the command line:

* ``60``: constant 60 N/m;
* ``60>120@30``: 60 N/m, then a step to 120 N/m at t = 30 s;
* ``60>120@20:40``: a linear ramp from 60 N/m at 20 s to 120 N/m at 40 s;
* ``60>120@30>60@45:50``: changes chain, in time order.

k0(t) is right-continuous (at a step time it already has the new value) and
constant before the first and after the last change. Pure: text in,
schedules out; arrays of times in, arrays of stiffness out.
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass

import numpy as np

from dsest.errors import ConfigError

__all__ = [
    "Change",
    "K0Schedule",
    "parse_schedule",
    "per_step",
    "validate",
]

_NUMBER = r"[0-9]+(?:\.[0-9]*)?(?:[eE][+-]?[0-9]+)?"
_CHANGE = re.compile(rf"^>({_NUMBER})@({_NUMBER})(?::({_NUMBER}))?")


@dataclass(frozen=True)
class Change:
    """A change from the previous value to ``k0`` (N/m) between ``start_s`` and ``end_s``.

    ``start_s == end_s`` is a step.
    """

    k0: float
    start_s: float
    end_s: float


@dataclass(frozen=True)
class K0Schedule:
    """k0(t): ``initial`` (N/m), then each of ``changes`` in time order."""

    initial: float
    changes: tuple[Change, ...] = ()

    @property
    def constant(self) -> bool:
        """Whether k0 never changes."""
        return not self.changes

    @property
    def values(self) -> tuple[float, ...]:
        """Every level the schedule visits, in order (N/m)."""
        return (self.initial, *(c.k0 for c in self.changes))

    @property
    def text(self) -> str:
        """The canonical text form (parses back to the same schedule)."""
        out = f"{self.initial:g}"
        for c in self.changes:
            when = f"{c.start_s:g}" if c.start_s == c.end_s else f"{c.start_s:g}:{c.end_s:g}"
            out += f">{c.k0:g}@{when}"
        return out

    def id_label(self, width: int = 3) -> str:
        """A trial-id fragment such as ``060to120at30`` (k0 zero-padded to ``width`` digits)."""

        def k(v: float) -> str:
            whole = int(math.floor(v))
            frac = f"{v - whole:.6f}"[1:].rstrip("0").rstrip(".")
            return f"{whole:0{width}d}{frac}"

        out = k(self.initial)
        for c in self.changes:
            when = f"{c.start_s:g}" if c.start_s == c.end_s else f"{c.start_s:g}-{c.end_s:g}"
            out += f"to{k(c.k0)}at{when}"
        return out

    def at(self, t_s: np.ndarray) -> np.ndarray:
        """k0 (N/m) at the times ``t_s`` (s, any shape); right-continuous at steps."""
        t = np.asarray(t_s, dtype=np.float64)
        k = np.full(t.shape, self.initial)
        previous = self.initial
        for c in self.changes:
            if c.end_s > c.start_s:
                share = np.clip((t - c.start_s) / (c.end_s - c.start_s), 0.0, 1.0)
            else:
                share = (t >= c.start_s).astype(np.float64)
            k += (c.k0 - previous) * share
            previous = c.k0
        return k


def parse_schedule(
    value: object, key: str = "protocol.k0", what: str = "stiffness", unit: str = "N/m"
) -> K0Schedule:
    """A schedule from a number (constant) or its text form (any other value is read as its
    ``str``); :class:`ConfigError` naming ``key``.

    ``what`` and ``unit`` name the scheduled quantity in messages (a limb's tone is a
    dimensionless factor: ``what="tone factor", unit=""``).
    """
    if isinstance(value, bool):
        raise ConfigError(f"expected a {what} or a schedule, got {value!r}", key=key)
    if isinstance(value, int | float):
        schedule = K0Schedule(float(value))
    else:
        text = str(value).strip().replace(" ", "")
        head = re.match(rf"^{_NUMBER}", text)
        if head is None:
            examples = "60, 60>120@30, 60>120@20:40" if unit else "1, 1>1.5@30, 1>1.5@20:40"
            raise ConfigError(
                f"cannot read {value!r} as a {what} schedule (e.g. {examples})", key=key
            )
        initial = float(head.group(0))
        rest = text[head.end() :]
        changes = []
        while rest:
            m = _CHANGE.match(rest)
            if m is None:
                raise ConfigError(
                    f"cannot read {rest!r} in {value!r}: a change is "
                    ">K0@T (a step at T s) or >K0@T1:T2 (a ramp)",
                    key=key,
                )
            start = float(m.group(2))
            end = float(m.group(3)) if m.group(3) is not None else start
            changes.append(Change(float(m.group(1)), start, end))
            rest = rest[m.end() :]
        schedule = K0Schedule(initial, tuple(changes))
    validate(schedule, key, what, unit)
    return schedule


def validate(
    schedule: K0Schedule, key: str = "protocol.k0", what: str = "stiffness", unit: str = "N/m"
) -> None:
    """Positive finite levels; changes in time order, each ending before the next."""
    for v in schedule.values:
        if not (math.isfinite(v) and v > 0):
            of = f" of {unit}" if unit else ""
            raise ConfigError(f"{what} must be a positive number{of}, got {v:g}", key=key)
    last = 0.0
    for c in schedule.changes:
        if not (math.isfinite(c.start_s) and math.isfinite(c.end_s)):
            raise ConfigError("change times must be finite", key=key)
        if c.start_s < last or c.end_s < c.start_s:
            raise ConfigError(
                f"changes must be in time order and not overlap ({schedule.text})", key=key
            )
        last = c.end_s


def per_step(
    schedules: list[K0Schedule], scale: np.ndarray, step_s: float, n_steps: int
) -> np.ndarray:
    """The plant's k0 array, shape (n_steps, n): ``scale[i] * k0_i(j * step_s)``.

    ``scale`` (shape (n,)) is each trial's realised/nominal ratio (the
    trial-to-trial spread), applied to the whole schedule.
    """
    t = np.arange(n_steps) * float(step_s)
    out = np.empty((n_steps, len(schedules)))
    for i, s in enumerate(schedules):
        out[:, i] = s.at(t) * float(scale[i])
    return out
