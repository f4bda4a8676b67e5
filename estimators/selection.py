"""Which samples of a trial carry the stiffness: a small expression over its channels.

``--select EXPR`` (``dsest estimate``, ``dsest track``) and ``select = "EXPR"`` in a
mapping keep the samples where ``EXPR`` holds, e.g. ``x2 > 0`` (the samples in contact
with a wall at x2 = 0) or ``abs(f2) > 0.05 N and t > 500 ms``.

The grammar, from the loosest to the tightest binding::

    selection  := or
    or         := and ("or" and)*
    and        := not ("and" not)*
    not        := "not" not | comparison
    comparison := sum (("<" | "<=" | ">" | ">=" | "==" | "!=") sum)*
    sum        := product (("+" | "-") product)*
    product    := unary ("*" unary)*
    unary      := ("-" | "+") unary | atom
    atom       := NUMBER [UNIT] | CHANNEL | "abs" "(" or ")" | "(" or ")"

* ``CHANNEL`` is one of :data:`CHANNELS`: ``t`` (s), the positions ``x1``, ``x2_hat``,
  ``x1_tilde``, ``x2`` (m), the forces ``f1``, ``f2`` (N), the velocities ``v1``, ``v2``
  (m/s) and the acceleration ``a2`` (m/s²); for a rotary joint (``units="rotary"``) the
  positions are in rad, the forces are torques in N·m, ``v`` in rad/s, ``a2`` in rad/s².
* ``NUMBER`` is a decimal number (``2``, ``0.05``, ``.5``, ``1e-3``). Without a unit it
  is in the SI unit of what it is compared with or added to (``x2 > 0.002`` is 2 mm); with
  a unit (:data:`UNITS`, e.g. ``0.05 N``, ``2 mm``, ``3 deg``, ``10 ms``, ``1.5 N*m``,
  ``20 mm/s``, ``2 m/s^2``; atoms joined by ``*``, ``·`` or ``/`` with no space, a power by
  ``^n``, ``²`` or ``³``) it is converted to SI, and its unit must fit the other side: a
  comparison, a sum or a difference needs one unit on both sides (``x2 > 3 deg`` is an
  error on a linear trial, right on a rotary one), a product multiplies the units.
* A comparison holds where it is true; a chain ``0 < x2 < 20 mm`` is
  ``0 < x2 and x2 < 20 mm``. ``and``, ``or``, ``not`` combine conditions; ``abs`` is the
  absolute value. There is no division (a channel that passes through zero would make
  infinities and NaNs of its samples).
* The whole expression must be a condition that uses at least one channel, of at most 200
  tokens and 32 levels of nesting. A sample where a channel it uses is NaN is never
  selected.

The text is read by a hand-written tokenizer and a recursive-descent parser, never by
``eval`` or by Python's own parser: the language is nine rules long, each error can name
its position and its token, units and dimensions are checked before any data is read, and
nothing but these operators can run. A mistake raises :class:`SelectionError` (a
:class:`~dsest.errors.ConfigError` of the key ``select``, exit code 2) whose message
quotes the expression, the 1-based position and the token and says what was expected;
:meth:`Selection.mask` raises it too, naming the column, when the trial lacks a channel.
"""

from __future__ import annotations

import dataclasses
from abc import ABC, abstractmethod
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field

import numpy as np
import numpy.typing as npt

from dsest.errors import ConfigError, InputError
from dsest.estimators.selection_tokens import (
    CHANNELS,
    COMPARISONS,
    KEY,
    KEYWORDS,
    UNITS,
    Dims,
    SelectionError,
    Token,
    fail,
    spelled,
    tokens,
)

__all__ = ["CHANNELS", "KEY", "UNITS", "Dims", "Selection", "SelectionError", "parse"]

#: Deepest nesting of parentheses, ``not``, signs and ``abs`` (a guard, not a limit anyone
#: should meet).
_MAX_DEPTH = 32
#: Most tokens in a selection (the tree is evaluated recursively: this bounds its height).
_MAX_TOKENS = 200

_Floats = npt.NDArray[np.float64]
_Bools = npt.NDArray[np.bool_]

_ARITHMETIC: dict[str, np.ufunc] = {"+": np.add, "-": np.subtract, "*": np.multiply}
_COMPARE: dict[str, np.ufunc] = {
    "<": np.less,
    "<=": np.less_equal,
    ">": np.greater,
    ">=": np.greater_equal,
    "==": np.equal,
    "!=": np.not_equal,
}


# ------------------------------------------------------------------ the tree


@dataclass(frozen=True)
class _Node(ABC):
    start: int
    end: int


@dataclass(frozen=True)
class _Num(_Node):
    """A number per sample; ``dims`` None: a bare number, in the unit of the other side."""

    dims: Dims | None

    @abstractmethod
    def value(self, channels: Mapping[str, _Floats]) -> _Floats:
        """The node's value per sample, in SI units."""


@dataclass(frozen=True)
class _Literal(_Num):
    number: float

    def value(self, channels: Mapping[str, _Floats]) -> _Floats:
        return np.asarray(self.number, dtype=np.float64)


@dataclass(frozen=True)
class _Channel(_Num):
    name: str

    def value(self, channels: Mapping[str, _Floats]) -> _Floats:
        return channels[self.name]


@dataclass(frozen=True)
class _Unary(_Num):
    op: str  # "-" or "abs"
    arg: _Num

    def value(self, channels: Mapping[str, _Floats]) -> _Floats:
        inner = self.arg.value(channels)
        out: _Floats = np.negative(inner) if self.op == "-" else np.abs(inner)
        return out


@dataclass(frozen=True)
class _Arithmetic(_Num):
    op: str
    left: _Num
    right: _Num

    def value(self, channels: Mapping[str, _Floats]) -> _Floats:
        out: _Floats = _ARITHMETIC[self.op](self.left.value(channels), self.right.value(channels))
        return out


@dataclass(frozen=True)
class _Cond(_Node):
    """A condition per sample."""

    @abstractmethod
    def holds(self, channels: Mapping[str, _Floats]) -> _Bools:
        """Whether the condition holds, per sample."""


@dataclass(frozen=True)
class _Compare(_Cond):
    ops: tuple[str, ...]
    terms: tuple[_Num, ...]  # one more than ops

    def holds(self, channels: Mapping[str, _Floats]) -> _Bools:
        values = [term.value(channels) for term in self.terms]
        out: _Bools = _COMPARE[self.ops[0]](values[0], values[1])
        for k, op in enumerate(self.ops[1:], start=1):
            out = np.logical_and(out, _COMPARE[op](values[k], values[k + 1]))
        return out


@dataclass(frozen=True)
class _Not(_Cond):
    arg: _Cond

    def holds(self, channels: Mapping[str, _Floats]) -> _Bools:
        out: _Bools = np.logical_not(self.arg.holds(channels))
        return out


@dataclass(frozen=True)
class _Logic(_Cond):
    op: str  # "and" or "or"
    args: tuple[_Cond, ...]

    def holds(self, channels: Mapping[str, _Floats]) -> _Bools:
        combine = np.logical_and if self.op == "and" else np.logical_or
        out: _Bools = self.args[0].holds(channels)
        for arg in self.args[1:]:
            out = combine(out, arg.holds(channels))
        return out


# ------------------------------------------------------------------ the parser


class _Parser:
    """Recursive descent over the tokens, one method per rule of the grammar."""

    def __init__(self, text: str, units: str) -> None:
        self.text = text
        self.rotary = units == "rotary"
        self.tokens = tokens(text)
        if len(self.tokens) > _MAX_TOKENS + 1:  # the end token is not the user's
            raise self.fail(self.tokens[_MAX_TOKENS], f"longer than {_MAX_TOKENS} tokens")
        self.i = 0
        self.depth = 0
        self.uses: dict[str, int] = {}  # channel -> 0-based start of its first use

    # helpers
    def peek(self) -> Token:
        return self.tokens[self.i]

    def take(self) -> Token:
        token = self.tokens[self.i]
        self.i += 1
        return token

    def at(self, *ops: str) -> bool:
        token = self.peek()
        return token.kind in ("op", "name") and token.text in ops

    def fail(self, token: Token, what: str) -> SelectionError:
        return fail(self.text, token.start, token.text, what)

    def source(self, node: _Node) -> str:
        return self.text[node.start : node.end]

    def fail_at(self, node: _Node, what: str) -> SelectionError:
        """The error at ``node``, quoting its text."""
        return fail(self.text, node.start, self.source(node), what)

    def number(self, node: _Num | _Cond, op: Token) -> _Num:
        if isinstance(node, _Cond):
            what = f"needs a number here, not the condition {self.source(node)!r}"
            raise self.fail_at(node, f"{op.text!r} {what}")
        return node

    def condition(self, node: _Num | _Cond, op: Token) -> _Cond:
        if isinstance(node, _Num):
            what = f"needs a condition here (e.g. x2 > 0), not the number {self.source(node)!r}"
            raise self.fail_at(node, f"{op.text!r} {what}")
        return node

    def same_dims(self, left: _Num, op: Token, right: _Num, verb: str) -> Dims | None:
        if left.dims is None:
            return right.dims
        if right.dims is None or right.dims == left.dims:
            return left.dims
        raise self.fail_at(
            right,
            f"{self.source(left)!r} is in {spelled(left.dims)} and {self.source(right)!r} "
            f"in {spelled(right.dims)}: {verb} needs one unit on both sides",
        )

    def nested(self, token: Token) -> None:
        self.depth += 1
        if self.depth > _MAX_DEPTH:
            raise self.fail(token, f"nested more than {_MAX_DEPTH} deep")

    # the rules
    def selection(self) -> _Cond:
        if self.peek().kind == "end":
            raise self.fail(self.peek(), "the selection is empty (e.g. x2 > 0)")
        node = self.or_()
        if self.peek().kind != "end":
            raise self.fail(self.peek(), "expected 'and', 'or', an operator or the end")
        if isinstance(node, _Num):
            raise self.fail_at(
                node, "the selection must be a condition (e.g. x2 > 0), not a number"
            )
        if not self.uses:
            raise self.fail_at(node, "the selection uses no channel")
        return node

    def or_(self) -> _Num | _Cond:
        return self.logic("or", self.and_)

    def and_(self) -> _Num | _Cond:
        return self.logic("and", self.not_)

    def logic(self, word: str, operand: Callable[[], _Num | _Cond]) -> _Num | _Cond:
        first = operand()
        if not self.at(word):
            return first
        args = [self.condition(first, self.peek())]
        while self.at(word):
            op = self.take()
            args.append(self.condition(operand(), op))
        return _Logic(first.start, args[-1].end, word, tuple(args))

    def not_(self) -> _Num | _Cond:
        if not self.at("not"):
            return self.comparison()
        op = self.take()
        self.nested(op)
        arg = self.condition(self.not_(), op)
        self.depth -= 1
        return _Not(op.start, arg.end, arg)

    def comparison(self) -> _Num | _Cond:
        first = self.sum_()
        if not self.at(*COMPARISONS):
            return first
        ops: list[str] = []
        terms = [self.number(first, self.peek())]
        while self.at(*COMPARISONS):
            op = self.take()
            right = self.number(self.sum_(), op)
            self.same_dims(terms[-1], op, right, f"the comparison {op.text!r}")
            ops.append(op.text)
            terms.append(right)
        return _Compare(first.start, terms[-1].end, tuple(ops), tuple(terms))

    def sum_(self) -> _Num | _Cond:
        node = self.product()
        while self.at("+", "-"):
            op = self.take()
            left = self.number(node, op)
            right = self.number(self.product(), op)
            verb = "a sum" if op.text == "+" else "a difference"
            dims = self.same_dims(left, op, right, verb)
            node = _Arithmetic(left.start, right.end, dims, op.text, left, right)
        return node

    def product(self) -> _Num | _Cond:
        node = self.unary()
        while self.at("*"):
            op = self.take()
            left = self.number(node, op)
            right = self.number(self.unary(), op)
            if left.dims is None and right.dims is None:
                dims = None
            else:
                a, b = left.dims or (0, 0, 0, 0), right.dims or (0, 0, 0, 0)
                dims = (a[0] + b[0], a[1] + b[1], a[2] + b[2], a[3] + b[3])
            node = _Arithmetic(left.start, right.end, dims, "*", left, right)
        return node

    def unary(self) -> _Num | _Cond:
        if not self.at("-", "+"):
            return self.atom()
        op = self.take()
        self.nested(op)
        arg = self.number(self.unary(), op)
        self.depth -= 1
        if op.text == "+":
            return arg
        return _Unary(op.start, arg.end, arg.dims, "-", arg)

    def atom(self) -> _Num | _Cond:
        token = self.take()
        if token.kind == "number":
            return _Literal(token.start, token.start + len(token.text), token.dims, token.value)
        if token.kind == "name" and token.text in CHANNELS:
            self.uses.setdefault(token.text, token.start)
            dims = CHANNELS[token.text][1 if self.rotary else 0]
            return _Channel(token.start, token.start + len(token.text), dims, token.text)
        if token.text == "abs" and token.kind == "name":
            opening = self.take()
            if opening.text != "(" or opening.kind != "op":
                raise self.fail(opening, "expected '(' after abs")
            self.nested(token)
            arg = self.number(self.or_(), token)
            self.depth -= 1
            closing = self.take()
            if closing.text != ")" or closing.kind != "op":
                raise self.fail(closing, "expected ')' to close abs(")
            return _Unary(token.start, closing.start + 1, arg.dims, "abs", arg)
        if token.kind == "op" and token.text == "(":
            self.nested(token)
            inner = self.or_()
            self.depth -= 1
            closing = self.take()
            if closing.text != ")" or closing.kind != "op":
                raise self.fail(closing, f"expected ')' to close the '(' at {token.start + 1}")
            # the span of a parenthesised expression includes its parentheses (for the messages)
            return dataclasses.replace(inner, start=token.start, end=closing.start + 1)
        if token.kind == "name" and token.text not in KEYWORDS:
            raise self.fail(token, f"unknown channel (channels: {', '.join(CHANNELS)})")
        raise self.fail(token, "expected a number, a channel, 'abs' or '('")


# ------------------------------------------------------------------ the selection


@dataclass(frozen=True)
class Selection:
    """A parsed selection: ``text`` as given, ``columns`` the channels it uses (in the order
    of their first use), ``units`` ``"linear"`` or ``"rotary"``."""

    text: str
    columns: tuple[str, ...]
    units: str
    _root: _Cond = field(repr=False, compare=False)
    _uses: Mapping[str, int] = field(repr=False, compare=False)

    def __str__(self) -> str:
        return self.text

    def mask(self, channels: Mapping[str, npt.ArrayLike | None]) -> _Bools:
        """The samples where the selection holds: a bool array of shape (n,).

        ``channels`` maps channel names to 1-D arrays of one length n in SI units (a
        missing or None channel that the selection uses raises :class:`SelectionError`
        naming it; arrays of other shapes raise :class:`~dsest.errors.InputError`). A
        sample where a used channel is NaN is not selected.
        """
        arrays: dict[str, _Floats] = {}
        n = -1
        for name in self.columns:
            given = channels.get(name)
            if given is None:
                present = ", ".join(k for k, v in channels.items() if v is not None) or "none"
                raise fail(
                    self.text,
                    self._uses[name],
                    name,
                    f"the trial has no column {name!r} (its channels: {present})",
                    column=name,
                )
            array = np.asarray(given, dtype=np.float64)
            if array.ndim != 1:
                raise InputError(
                    f"must be 1-D for a selection, got shape {array.shape}", column=name
                )
            if n >= 0 and array.shape[0] != n:
                raise InputError(
                    f"has {array.shape[0]} samples and {self.columns[0]!r} has {n}", column=name
                )
            n = array.shape[0]
            arrays[name] = array
        with np.errstate(over="ignore", invalid="ignore"):
            held = self._root.holds(arrays)
        out = np.array(np.broadcast_to(held, (n,)), dtype=np.bool_)
        for array in arrays.values():
            out &= ~np.isnan(array)
        return out


def parse(text: str, *, units: str = "linear") -> Selection:
    """Read a selection (the grammar of this module); :class:`SelectionError` naming the
    position and the token of the first mistake. ``units``: ``"linear"`` (positions in m,
    forces in N) or ``"rotary"`` (rad, N·m)."""
    if units not in ("linear", "rotary"):
        raise ConfigError(f"must be 'linear' or 'rotary', got {units!r}", key="units")
    parser = _Parser(text, units)
    root = parser.selection()
    return Selection(text, tuple(parser.uses), units, root, dict(parser.uses))
