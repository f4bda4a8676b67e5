"""The words of a selection (:mod:`dsest.estimators.selection`): its channels, its units,
its tokens, and the error that names a position in it.

A number may carry a unit (:data:`UNITS`): atoms joined by ``*``, ``·`` or ``/`` with no
space, each with an optional power ``^n``, ``²`` or ``³`` (``mm/s``, ``m/s^2``, ``N*m``);
it is converted to SI exactly (``2 mm`` is 2/1000 correctly rounded; ``deg`` is pi/180).
A dimension (:data:`Dims`) is the exponents of m, N, s and rad, so that a unit can be
checked against the channel it is compared with (:data:`CHANNELS`).
"""

from __future__ import annotations

import math
import re
from collections.abc import Callable
from fractions import Fraction
from typing import NamedTuple

from dsest.errors import ConfigError, excerpt

__all__ = [
    "CHANNELS",
    "COMPARISONS",
    "KEY",
    "KEYWORDS",
    "UNITS",
    "Dims",
    "SelectionError",
    "Token",
    "fail",
    "spelled",
    "tokens",
]

#: The parameter a selection is given as (``--select`` on the command line).
KEY = "select"

#: A dimension: the exponents of m, N, s and rad.
Dims = tuple[int, int, int, int]

_M: Dims = (1, 0, 0, 0)
_N: Dims = (0, 1, 0, 0)
_S: Dims = (0, 0, 1, 0)
_RAD: Dims = (0, 0, 0, 1)
_NM: Dims = (1, 1, 0, 0)

#: The channels an expression may name, with their dimension on a linear trial and on a
#: rotary one (``t`` is time from the trial's start).
CHANNELS: dict[str, tuple[Dims, Dims]] = {
    "t": (_S, _S),
    "x1": (_M, _RAD),
    "x2_hat": (_M, _RAD),
    "x1_tilde": (_M, _RAD),
    "x2": (_M, _RAD),
    "f1": (_N, _NM),
    "f2": (_N, _NM),
    "v1": ((1, 0, -1, 0), (0, 0, -1, 1)),
    "v2": ((1, 0, -1, 0), (0, 0, -1, 1)),
    "a2": ((1, 0, -2, 0), (0, 0, -2, 1)),
}

#: The unit atoms a number may carry: (SI value of one, power of pi, dimension). A
#: number with a unit is converted exactly (``2 mm`` is 2/1000, correctly rounded).
UNITS: dict[str, tuple[Fraction, int, Dims]] = {
    "m": (Fraction(1), 0, _M),
    "cm": (Fraction(1, 100), 0, _M),
    "mm": (Fraction(1, 1000), 0, _M),
    "um": (Fraction(1, 10**6), 0, _M),
    "µm": (Fraction(1, 10**6), 0, _M),
    "μm": (Fraction(1, 10**6), 0, _M),
    "N": (Fraction(1), 0, _N),
    "mN": (Fraction(1, 1000), 0, _N),
    "Nm": (Fraction(1), 0, _NM),
    "s": (Fraction(1), 0, _S),
    "ms": (Fraction(1, 1000), 0, _S),
    "rad": (Fraction(1), 0, _RAD),
    "mrad": (Fraction(1, 1000), 0, _RAD),
    "deg": (Fraction(1, 180), 1, _RAD),
    "°": (Fraction(1, 180), 1, _RAD),
}

_NUMBER = re.compile(r"(?:\d+(?:\.\d*)?|\.\d+)(?:[eE][+-]?\d+)?")
_NAME = re.compile(r"[A-Za-z_][A-Za-z0-9_]*")
_ATOM = re.compile(r"[A-Za-zµμ°]+")
_POWER = re.compile(r"\^(-?\d+)|([²³])")
_OPERATORS = ("<=", ">=", "==", "!=", "<", ">", "+", "-", "*", "(", ")")
#: What a user may have meant by a character that is not an operator here.
_HINTS = {
    "&": "use 'and'",
    "|": "use 'or'",
    "!": "use 'not' (or '!=')",
    "=": "use '==' to compare",
    "/": "there is no division",
    "^": "a power is written only in a unit (m/s^2)",
    ",": "a decimal point is '.'",
}
KEYWORDS = ("and", "or", "not", "abs")
COMPARISONS = ("<", "<=", ">", ">=", "==", "!=")


class SelectionError(ConfigError):
    """A selection that cannot be read or applied (exit code 2, key ``select``).

    ``message`` quotes the expression and names the 1-based ``position`` of the offending
    token and the token; ``column`` is the channel a trial lacks (:meth:`Selection.mask`),
    else None.
    """

    def __init__(self, message: str, position: int, *, column: str | None = None) -> None:
        self.position = position
        self.column = column
        super().__init__(message, key=KEY)

    def __reduce__(self) -> tuple[Callable[..., SelectionError], tuple[str | None, ...]]:
        # Keep the position and column across processes (worker pools pickle exceptions).
        return (_selection_error, (self.problem, str(self.position), self.column))


def _selection_error(message: str, position: str, column: str | None) -> SelectionError:
    return SelectionError(message, int(position), column=column)


def fail(text: str, start: int, token: str, what: str, column: str | None = None) -> SelectionError:
    """The error at 0-based ``start`` of ``text`` (``token`` empty at the end)."""
    shown = repr(token) if token else "the end of the expression"
    return SelectionError(
        f"{excerpt(text, 120)} at position {start + 1}, {shown}: {what}", start + 1, column=column
    )


def spelled(dims: Dims | None) -> str:
    """A dimension as its SI unit: ``m``, ``N·m``, ``m/s²``, ``no unit``."""
    if dims is None or not any(dims):
        return "no unit"
    names = ("N", "m", "rad", "s")
    powers = (dims[1], dims[0], dims[3], dims[2])
    supers = {2: "²", 3: "³"}

    def atom(name: str, power: int) -> str:
        return name if power == 1 else name + supers.get(power, f"^{power}")

    top = "·".join(atom(n, p) for n, p in zip(names, powers, strict=True) if p > 0) or "1"
    bottom = "·".join(atom(n, -p) for n, p in zip(names, powers, strict=True) if p < 0)
    return top + ("/" + bottom if bottom else "")


# ------------------------------------------------------------------ tokens


class Token(NamedTuple):
    """One token: its kind, its text, where it starts, and a number's SI value and
    dimension (None: a bare number)."""

    kind: str  # "number", "name", "op" or "end"
    text: str
    start: int  # 0-based
    value: float = 0.0
    dims: Dims | None = None


def _unit(text: str, at: int) -> tuple[int, Fraction, int, Dims] | None:
    """The unit starting at ``at`` (end, scale, power of pi, dimension), None if none."""
    end, scale, pi_power, dims = at, Fraction(1), 0, (0, 0, 0, 0)
    sign = 1
    while True:
        atom = _ATOM.match(text, end)
        if atom is None or atom[0] not in UNITS:
            return None  # only at ``at``: a joiner is taken only before a known atom
        one, pi, unit = UNITS[atom[0]]
        end = atom.end()
        power = _POWER.match(text, end)
        exponent = sign
        if power is not None:
            exponent *= int(power[1]) if power[1] is not None else {"²": 2, "³": 3}[power[2]]
            end = power.end()
        scale *= one**exponent
        pi_power += pi * exponent
        a, b, c, d = (d + u * exponent for d, u in zip(dims, unit, strict=True))
        dims = (a, b, c, d)
        nxt = _ATOM.match(text, end + 1) if end < len(text) and text[end] in "*·/" else None
        if nxt is None or nxt[0] not in UNITS:
            return end, scale, pi_power, dims
        sign = -1 if text[end] == "/" else 1
        end += 1


def tokens(text: str) -> list[Token]:
    """The tokens of ``text``, ending with an ``end`` token; SelectionError on a stray
    character."""
    out: list[Token] = []
    i = 0
    while i < len(text):
        if text[i].isspace():
            i += 1
            continue
        number = _NUMBER.match(text, i)
        if number is not None:
            after = number.end()
            j = after
            while j < len(text) and text[j] == " ":
                j += 1
            unit = _unit(text, j)
            if unit is None:
                word = _NAME.match(text, j) or _ATOM.match(text, j)
                if word is not None and word[0] not in KEYWORDS and word[0] not in CHANNELS:
                    raise fail(text, j, word[0], f"unknown unit (units: {', '.join(UNITS)})")
                out.append(Token("number", number[0], i, float(number[0])))
                i = after
                continue
            end, scale, pi_power, dims = unit
            value = float(Fraction(number[0]) * scale) * math.pi**pi_power
            out.append(Token("number", text[i:end], i, value, dims))
            i = end
            continue
        name = _NAME.match(text, i)
        if name is not None:
            out.append(Token("name", name[0], i))
            i = name.end()
            continue
        op = next((o for o in _OPERATORS if text.startswith(o, i)), None)
        if op is None:
            hint = _HINTS.get(text[i], "not part of a selection")
            raise fail(text, i, text[i], f"unexpected character ({hint})")
        out.append(Token("op", op, i))
        i += len(op)
    out.append(Token("end", "", len(text)))
    return out
