"""The text and JSON pieces of what ``dsest info`` prints: a value as the file holds it,
aligned columns, a wrapped list, a configuration flattened to dotted keys, and values made
strict JSON. Used by :mod:`dsest.jobs.info` (files) and :mod:`dsest.jobs.info_dataset`.
"""

from __future__ import annotations

import json
import math
from collections.abc import Mapping, Sequence
from typing import Any

__all__ = ["flatten", "is_plain", "strict", "text_table", "value_text", "wrapped"]


def is_plain(value: Any) -> bool:
    """Whether ``value`` is a scalar or a short list of scalars (shown inline)."""
    scalar = (str, int, float, bool, type(None))
    return isinstance(value, scalar) or (
        isinstance(value, list) and len(value) <= 12 and all(isinstance(v, scalar) for v in value)
    )


def strict(value: Any) -> Any:
    """``value`` (nested mappings and sequences) as strict JSON: a non-finite float becomes
    the string "inf", "-inf" or "nan", tuples lists, keys strings."""
    if isinstance(value, float) and not math.isfinite(value):
        return str(value)  # "inf", "-inf", "nan": strict JSON has no such numbers
    if isinstance(value, Mapping):
        return {str(k): strict(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [strict(v) for v in value]
    return value


def value_text(value: Any) -> str:
    """A configuration or cell value for people: floats as their shortest round trip
    (``60`` for 60.0), booleans and None as JSON, short lists inline, the rest as JSON."""
    if isinstance(value, bool) or value is None:
        return json.dumps(value)
    if isinstance(value, float):
        text = repr(value)  # shortest round trip: what the file holds
        return text[:-2] if text.endswith(".0") else text
    if isinstance(value, list) and is_plain(value):
        return "[" + ", ".join(value_text(v) for v in value) + "]"
    if isinstance(value, str):
        return value
    return json.dumps(value, sort_keys=True)


def flatten(config: Mapping[str, Any], prefix: str = "") -> list[tuple[str, Any]]:
    """A nested configuration as (dotted key, value) pairs, sorted by key; an empty mapping
    is a value."""
    out: list[tuple[str, Any]] = []
    for key in sorted(config):
        value = config[key]
        path = f"{prefix}{key}"
        if isinstance(value, Mapping) and value:
            out.extend(flatten(value, f"{path}."))
        else:
            out.append((path, value))
    return out


def text_table(header: Sequence[str], rows: Sequence[Sequence[str]], indent: str) -> list[str]:
    """The lines of a table whose columns are aligned (left, two spaces apart), each line
    starting with ``indent``."""
    widths = [
        max(len(h), *(len(r[i]) for r in rows)) if rows else len(h) for i, h in enumerate(header)
    ]
    lines = [indent + "  ".join(h.ljust(w) for h, w in zip(header, widths, strict=True))]
    lines += [indent + "  ".join(c.ljust(w) for c, w in zip(r, widths, strict=True)) for r in rows]
    return [line.rstrip() for line in lines]


def wrapped(label: str, items: Sequence[str], width: int = 100) -> list[str]:
    """``label`` then the items joined by ", ", wrapped to ``width`` under the first one."""
    pieces = [item + ("," if i < len(items) - 1 else "") for i, item in enumerate(items)]
    lines = [label + pieces[0]]
    for piece in pieces[1:]:
        if len(lines[-1]) + 1 + len(piece) > width:
            lines.append(" " * len(label) + piece)
        else:
            lines[-1] += " " + piece
    return lines
