"""The kinds of the simulator configuration's values (:mod:`dsest.tomlschema`), chosen by
the type of each field of its dataclasses (:mod:`dsest.ingest.synth.config_types`).

:func:`kind_of` maps a field's type to the kind that reads it from TOML-shaped data:
``bool``, ``int`` (an integral float too), ``float`` (an integer too), ``str``, a
``tuple[X, ...]`` (a list, or one value for a list of one) of any of them, and a schedule
(``Annotated[float | str, Schedule(...)]``: a number, or a schedule's text kept as its
canonical text). The kinds check types only; the ranges and the rules across keys are
:func:`dsest.ingest.synth.config_checks.validate`'s, which also sees the presets' values.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Annotated, Any, get_args, get_origin

from dsest.errors import ConfigError
from dsest.ingest.synth.schedule import parse_schedule
from dsest.tomlschema import FLAG, At, Dialect, Kind

__all__ = [
    "DIALECT",
    "REAL",
    "STRING",
    "WHOLE",
    "ListOf",
    "Real",
    "Schedule",
    "String",
    "Whole",
    "kind_of",
]


def _fail(path: str, problem: str) -> ConfigError:
    return ConfigError(problem, key=path)


#: The configuration's wording: ``axis.y.m1: must be a number, got 'a'`` (ConfigError, key
#: the dotted path).
DIALECT = Dialect(
    _fail,
    words={"string": "must be a string, got {got}", "list": "must be a list, got {got}"},
)


class Real(Kind[float]):
    """A number (an integer or a float, not a boolean), as a float; inf and nan too (the
    range checks refuse them in their own words)."""

    def read(self, value: object, at: At) -> float:
        if isinstance(value, bool) or not isinstance(value, int | float):
            raise at.refuse_kind("number", value)
        return float(value)


class Whole(Kind[int]):
    """An integer (not a boolean), or a float with an integral value, as an int."""

    def read(self, value: object, at: At) -> int:
        if isinstance(value, bool) or not isinstance(value, int):
            if isinstance(value, float) and value.is_integer():
                return int(value)
            raise at.refuse_kind("integer", value)
        return value


class String(Kind[str]):
    """A string (empty too: the choices are checked by name)."""

    def read(self, value: object, at: At) -> str:
        if not isinstance(value, str):
            raise at.refuse_kind("string", value)
        return value


@dataclass(frozen=True)
class Schedule(Kind[float | str]):
    """A number or a schedule (:func:`~dsest.ingest.synth.schedule.parse_schedule`, its
    ``what`` and ``unit`` in its messages): a constant as a float, else its canonical text."""

    what: str = "stiffness"
    unit: str = "N/m"

    def read(self, value: object, at: At) -> float | str:
        schedule = parse_schedule(value, key=at.path, what=self.what, unit=self.unit)
        return schedule.initial if schedule.constant else schedule.text


@dataclass(frozen=True)
class ListOf(Kind[tuple[Any, ...]]):
    """A list of ``item`` values as a tuple; a lone number or string is a list of one."""

    # Any: the items' type is the item kind's.
    item: Kind[Any]

    def read(self, value: object, at: At) -> tuple[Any, ...]:
        if isinstance(value, str | int | float) and not isinstance(value, bool):
            value = [value]
        if not isinstance(value, list | tuple):
            raise at.refuse_kind("list", value)
        return tuple(self.item.read(v, at) for v in value)


REAL = Real()
WHOLE = Whole()
STRING = String()

_PLAIN: dict[object, Kind[Any]] = {bool: FLAG, int: WHOLE, float: REAL, str: STRING}


def kind_of(hint: object) -> Kind[Any]:
    """The kind that reads a field of type ``hint`` (from
    ``typing.get_type_hints(cls, include_extras=True)``); KeyError for a type it has none
    for."""
    if get_origin(hint) is Annotated:
        (kind,) = [m for m in getattr(hint, "__metadata__", ()) if isinstance(m, Kind)]
        return kind
    if get_origin(hint) is tuple:
        return ListOf(kind_of(get_args(hint)[0]))
    return _PLAIN[hint]
