"""A minimal decoder of Thrift's compact protocol (the encoding of Parquet page headers).

Only decoding, and only into plain Python values: a struct becomes a dict keyed by
field id, a list or set a list, a map a dict, binary ``bytes``. Enough to read a
Parquet ``PageHeader`` without a Thrift library; see
https://github.com/apache/thrift/blob/master/doc/specs/thrift-compact-protocol.md
"""

from __future__ import annotations

import struct
from typing import Any

_STOP, _TRUE, _FALSE, _BYTE, _I16, _I32, _I64, _DOUBLE, _BINARY, _LIST, _SET, _MAP, _STRUCT = (
    range(13)
)


#: Deepest nesting of structs, lists and maps accepted (a Parquet page header nests 3).
MAX_DEPTH = 64


class ThriftError(ValueError):
    """The bytes are not a well-formed compact-protocol struct."""


def read_varint(buf: bytes, pos: int) -> tuple[int, int]:
    """An unsigned LEB128 varint at ``buf[pos]``; returns ``(value, end)``."""
    value = shift = 0
    while True:
        if pos >= len(buf):
            raise ThriftError("truncated varint")
        byte = buf[pos]
        pos += 1
        value |= (byte & 0x7F) << shift
        if byte < 0x80:
            return value, pos
        shift += 7
        if shift > 70:
            raise ThriftError("varint too long")


def _zigzag(buf: bytes, pos: int) -> tuple[int, int]:
    value, pos = read_varint(buf, pos)
    return (value >> 1) ^ -(value & 1), pos


def _value(buf: bytes, pos: int, kind: int, depth: int) -> tuple[Any, int]:
    if depth > MAX_DEPTH:
        raise ThriftError(f"values nested deeper than {MAX_DEPTH}")
    if kind in (_I16, _I32, _I64):
        return _zigzag(buf, pos)
    if kind == _STRUCT:
        return read_struct(buf, pos, depth + 1)
    if kind == _BINARY:
        size, pos = read_varint(buf, pos)
        if pos + size > len(buf):
            raise ThriftError("truncated binary")
        return bytes(buf[pos:pos + size]), pos + size
    if kind in (_TRUE, _FALSE):  # a bool inside a list or map: one byte
        if pos >= len(buf):
            raise ThriftError("truncated bool")
        return buf[pos] == _TRUE, pos + 1
    if kind == _BYTE:
        if pos >= len(buf):
            raise ThriftError("truncated byte")
        return int.from_bytes(buf[pos:pos + 1], "little", signed=True), pos + 1
    if kind == _DOUBLE:
        if pos + 8 > len(buf):
            raise ThriftError("truncated double")
        return struct.unpack_from("<d", buf, pos)[0], pos + 8
    if kind in (_LIST, _SET):
        if pos >= len(buf):
            raise ThriftError("truncated list")
        head = buf[pos]
        pos += 1
        size, element = head >> 4, head & 0x0F
        if size == 15:
            size, pos = read_varint(buf, pos)
        items = []
        for _ in range(size):
            item, pos = _value(buf, pos, element, depth + 1)
            items.append(item)
        return items, pos
    if kind == _MAP:
        size, pos = read_varint(buf, pos)
        if size == 0:
            return {}, pos
        if pos >= len(buf):
            raise ThriftError("truncated map")
        key_kind, value_kind = buf[pos] >> 4, buf[pos] & 0x0F
        pos += 1
        out = {}
        for _ in range(size):
            key, pos = _value(buf, pos, key_kind, depth + 1)
            out[key], pos = _value(buf, pos, value_kind, depth + 1)
        return out, pos
    raise ThriftError(f"unknown compact type {kind}")


def read_struct(buf: bytes, pos: int = 0, depth: int = 0) -> tuple[dict[int, Any], int]:
    """Decode the struct starting at ``buf[pos]``; returns ``({field id: value}, end)``.

    Raises :class:`ThriftError` on truncated or malformed input, including
    nesting deeper than :data:`MAX_DEPTH` (``depth`` is the current nesting).
    """
    if depth > MAX_DEPTH:
        raise ThriftError(f"structs nested deeper than {MAX_DEPTH}")
    fields: dict[int, Any] = {}
    last = 0
    while True:
        if pos >= len(buf):
            raise ThriftError("truncated struct")
        head = buf[pos]
        pos += 1
        if head == _STOP:
            return fields, pos
        kind, delta = head & 0x0F, head >> 4
        if delta:
            field = last + delta
        else:
            field, pos = _zigzag(buf, pos)
        last = field
        if kind in (_TRUE, _FALSE):  # a bool field carries its value in the type nibble
            fields[field] = kind == _TRUE
        else:
            fields[field], pos = _value(buf, pos, kind, depth)
