"""Declarative checks of a TOML file's tables: each key with its kind, range, unit, default
and help, and every problem an error naming the key in the words of its file.

A :class:`Table` lists its :class:`Key` s. :meth:`Table.read` refuses a key it does not
list and reads the keys it lists, in their order: a key's :class:`Kind` checks and
converts its value; a missing key takes its default, or is refused with the key's
``required`` text. Adding a key to a file is one line in its table::

    SAMPLE = Table(
        Key("n", Integer(minimum=1), required="must be an integer >= 1, got None",
            help="random configurations drawn"),
        Key("seed", Integer(minimum=0), default=0, help="seed of the draws"),
    )

How a file words its problems and which error it raises is its :class:`Dialect`: the
same kinds give ``mapping key source 'expert'.x1.index: must be >= 0, got -1`` in a
mapping file and ``grid: g.toml: [sample] n: must be an integer >= 1, got
0`` in a grid file. Rules across keys (one key's default from another's value, two
exclusive keys) stay in the file's parser, beside the reads they order.

Why ours and not msgspec 0.23 or pydantic 2.14 (the same bad files through models of
both, side by side): they name a key by its position, not its source's name
(``$.source[0].x1.scale``, ``source.0.x1.scale``); an unknown key without the known ones
(``Object contains unknown field `scael```, ``Extra inputs are not permitted``); a missing
one without the file's hint (``Object missing required field `column```, ``Field
required`` for ``missing: the CSV column holding the time``); msgspec a refused value
without it (``Expected `int` >= 1``). Keys that depend on another's value (a format's
location keys, a default format from the command) would need tagged unions, and either
would be a new dependency.
"""

from __future__ import annotations

import copy
import enum
import math
from abc import ABC, abstractmethod
from collections.abc import Callable, Iterator, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any, Final, Generic, TypeVar

T = TypeVar("T")


class _Missing(enum.Enum):
    MISSING = enum.auto()


#: A key's default when it has none: an absent key is then left out of what is read.
MISSING: Final = _Missing.MISSING

#: The default wording of each problem, as :meth:`str.format` templates of ``got`` (the
#: value as the dialect shows a value of the wrong kind), ``quoted`` (as it shows a value
#: of the right kind), ``value``, ``minimum``, ``unit``, ``choices`` and ``known`` (both
#: comma-separated).
WORDS: Final[Mapping[str, str]] = {
    "unknown": "unknown key (known: {known})",
    "table": "must be a table, got {got}",
    "array": "must be an array, got {got}",
    "text": "must be a non-empty string, got {got}",
    "char": "must be one character, got {got}",
    "number": "must be a number, got {got}",
    "finite": "must be finite, got {got}",
    "nonzero": "must not be 0",
    "integer": "must be an integer, got {got}",
    "integer_minimum": "must be an integer, got {got}",
    "minimum": "must be >= {minimum}{unit}, got {got}",
    "choice": "must be one of {choices}, got {got}",
    "bool": "must be true or false, got {got}",
}


@dataclass(frozen=True)
class Dialect:
    """How one file's problems read: ``fail(path, problem)`` makes the error to raise
    (its type and how it names the file and the key), ``separator`` joins a table's
    path and a key's name (``source 'expert'`` + ``.`` + ``scale``), ``words`` replace
    entries of :data:`WORDS`, ``got`` shows a value of the wrong kind and ``quote`` one
    of the right kind that is refused (out of range, not a choice)."""

    fail: Callable[[str, str], Exception]
    separator: str = "."
    words: Mapping[str, str] = field(default_factory=dict)
    got: Callable[[object], str] = repr
    quote: Callable[[object], str] = repr

    def path(self, where: str, name: str) -> str:
        """The path of key ``name`` in the table at ``where`` (``""``: the document)."""
        return f"{where}{self.separator}{name}" if where else name

    def word(self, problem: str) -> str:
        """The template of ``problem`` in this dialect (its ``words`` may add problems of
        the file's own kinds to those of :data:`WORDS`)."""
        return self.words[problem] if problem in self.words else WORDS[problem]


@dataclass(frozen=True)
class At:
    """Where a value is (its key's ``path``) and how to refuse it there: the dialect, the
    key's unit and the key's own wording of a value of the wrong kind (``wrong``)."""

    path: str
    dialect: Dialect
    unit: str = ""
    wrong: str | None = None

    def refuse(self, problem: str, value: object, **fields: object) -> Exception:
        """The error refusing ``value`` for ``problem`` (a key of :data:`WORDS`)."""
        return self.error(self._say(self.dialect.word(problem), value, fields))

    def refuse_kind(self, problem: str, value: object, **fields: object) -> Exception:
        """The error refusing ``value`` as not of the key's kind: the key's own wording
        when it has one, else the dialect's of ``problem``."""
        template = self.wrong if self.wrong is not None else self.dialect.word(problem)
        return self.error(self._say(template, value, fields))

    def error(self, text: str) -> Exception:
        """The error saying ``text`` of this key."""
        return self.dialect.fail(self.path, text)

    def _say(self, template: str, value: object, fields: Mapping[str, object]) -> str:
        return template.format(
            got=self.dialect.got(value),
            quoted=self.dialect.quote(value),
            value=value,
            unit=self.unit,
            **fields,
        )


class Kind(ABC, Generic[T]):
    """What a key's value must be: :meth:`read` checks a value and converts it."""

    @abstractmethod
    def read(self, value: object, at: At) -> T:
        """``value`` converted, or the error of :class:`At` raised."""


class Anything(Kind[object]):
    """Any value: the file's own code checks it (e.g. a constructor that raises)."""

    def read(self, value: object, at: At) -> object:
        return value


class Subtable(Kind[dict[str, Any]]):
    """A table (``[name]`` or an inline ``{...}``), copied."""

    def read(self, value: object, at: At) -> dict[str, Any]:
        if not isinstance(value, Mapping):
            raise at.refuse_kind("table", value)
        return dict(value)


@dataclass(frozen=True)
class Array(Kind[list[Any]]):
    """An array; ``nonempty``: with at least one element; ``tables``: of tables."""

    nonempty: bool = False
    tables: bool = False

    def read(self, value: object, at: At) -> list[Any]:
        if (
            not isinstance(value, list)
            or (self.nonempty and not value)
            or (self.tables and not all(isinstance(v, Mapping) for v in value))
        ):
            raise at.refuse_kind("array", value)
        return list(value)


class Text(Kind[str]):
    """A non-empty string."""

    def read(self, value: object, at: At) -> str:
        if not isinstance(value, str) or not value:
            raise at.refuse_kind("text", value)
        return value


class Char(Kind[str]):
    """One character (a delimiter)."""

    def read(self, value: object, at: At) -> str:
        if not isinstance(value, str) or len(value) != 1:
            raise at.refuse_kind("char", value)
        return value


@dataclass(frozen=True)
class Number(Kind[float]):
    """A finite number (an integer or a float, not a boolean), as a float; ``nonzero``:
    not 0."""

    nonzero: bool = False

    def read(self, value: object, at: At) -> float:
        if isinstance(value, bool) or not isinstance(value, int | float):
            raise at.refuse_kind("number", value)
        number = float(value)
        if not math.isfinite(number):
            raise at.refuse("finite", value)
        if self.nonzero and number == 0:
            raise at.refuse("nonzero", value)
        return number


@dataclass(frozen=True)
class Integer(Kind[int]):
    """An integer (not a boolean), at least ``minimum`` when given."""

    minimum: int | None = None

    def read(self, value: object, at: At) -> int:
        if isinstance(value, bool) or not isinstance(value, int):
            raise at.refuse_kind(
                "integer" if self.minimum is None else "integer_minimum",
                value,
                minimum=self.minimum,
            )
        if self.minimum is not None and value < self.minimum:
            raise at.refuse("minimum", value, minimum=self.minimum)
        return value


@dataclass(frozen=True)
class Choice(Kind[str]):
    """One of ``options`` (strings)."""

    options: tuple[str, ...]

    def read(self, value: object, at: At) -> str:
        if not isinstance(value, str) or value not in self.options:
            raise at.refuse("choice", value, choices=", ".join(self.options))
        return value


class Flag(Kind[bool]):
    """``true`` or ``false``."""

    def read(self, value: object, at: At) -> bool:
        if not isinstance(value, bool):
            raise at.refuse_kind("bool", value)
        return value


@dataclass(frozen=True)
class Key(Generic[T]):
    """One key of a table: its ``name``, its ``kind``, its ``default`` (:data:`MISSING`:
    none), the problem said when it is absent (``required``; None: it is optional), its
    own wording of a value of the wrong kind (``wrong``, a template as in :data:`WORDS`),
    its ``unit`` (as messages write it after a number, e.g. ``" s"``) and ``help``."""

    name: str
    kind: Kind[T]
    default: T | _Missing = MISSING
    required: str | None = None
    wrong: str | None = None
    unit: str = ""
    help: str = ""

    def read(self, table: Mapping[str, object], where: str, dialect: Dialect) -> T | _Missing:
        """This key's value in ``table`` (the table at ``where``) checked and converted; when
        absent, a copy of its default, or the dialect's error saying ``required``."""
        if self.name not in table:
            if self.required is not None:
                raise dialect.fail(dialect.path(where, self.name), self.required)
            return copy.copy(self.default)  # a table or list default is the reader's own
        return self.check(table[self.name], where, dialect)

    def get(self, table: Mapping[str, object], where: str, dialect: Dialect) -> T:
        """As :meth:`read`, for a key that is required or has a default (KeyError for one
        that has neither and is absent: the caller asked for a value that may not be)."""
        value = self.read(table, where, dialect)
        if value is MISSING:
            raise KeyError(self.name)
        return value

    def check(self, value: object, where: str, dialect: Dialect) -> T:
        """``value`` checked and converted as this key's, in the table at ``where``."""
        at = At(dialect.path(where, self.name), dialect, self.unit, self.wrong)
        return self.kind.read(value, at)


class Table:
    """The keys of one table, in the order they are read (and listed in messages)."""

    def __init__(self, *keys: Key[Any], unknown: str | None = None) -> None:
        # Any: the keys are of different kinds; each converts to its own type.
        self.keys: tuple[Key[Any], ...] = keys
        #: this table's wording of an unknown key (None: the dialect's)
        self.unknown = unknown

    @property
    def names(self) -> tuple[str, ...]:
        """The keys' names, in order."""
        return tuple(k.name for k in self.keys)

    def __getitem__(self, name: str) -> Key[Any]:
        for key in self.keys:
            if key.name == name:
                return key
        raise KeyError(name)

    def __iter__(self) -> Iterator[Key[Any]]:
        return iter(self.keys)

    def __add__(self, other: Table) -> Table:
        return Table(*self.keys, *other.keys, unknown=self.unknown)

    def check_known(
        self, table: Mapping[str, object], where: str, dialect: Dialect, also: Sequence[str] = ()
    ) -> None:
        """Refuse the first key of ``table`` that is neither this table's nor in
        ``also`` (names read by other code, listed after this table's)."""
        known = (*self.names, *also)
        for name in table:
            if name not in known:
                template = self.unknown or dialect.word("unknown")
                raise dialect.fail(
                    dialect.path(where, name), template.format(known=", ".join(known))
                )

    def read(
        self, table: Mapping[str, object], where: str, dialect: Dialect, *, known: bool = True
    ) -> dict[str, object]:
        """The keys of ``table`` (the table at ``where``) checked and converted, in this
        table's order, with the defaults of the absent ones (absent ones without a
        default left out); ``known``: refuse keys this table does not list first."""
        if known:
            self.check_known(table, where, dialect)
        out: dict[str, object] = {}
        for key in self.keys:
            value = key.read(table, where, dialect)
            if value is not MISSING:
                out[key.name] = value
        return out


#: The kinds that take no parameter.
ANYTHING: Final = Anything()
TABLE: Final = Subtable()
TEXT: Final = Text()
CHAR: Final = Char()
NUMBER: Final = Number()
FLAG: Final = Flag()

__all__ = [
    "ANYTHING",
    "CHAR",
    "FLAG",
    "MISSING",
    "NUMBER",
    "TABLE",
    "TEXT",
    "WORDS",
    "Anything",
    "Array",
    "At",
    "Char",
    "Choice",
    "Dialect",
    "Flag",
    "Integer",
    "Key",
    "Kind",
    "Number",
    "Subtable",
    "Table",
    "Text",
]
