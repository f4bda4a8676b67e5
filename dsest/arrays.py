"""numpy <-> Arrow conversion without pandas.

``pyarrow.array(ndarray)`` and ``Array.to_numpy()`` import pandas when it is
installed (to check for a Series), which costs about 0.3 s per process; these
build the arrays from their buffers instead, zero-copy where the layout allows.
"""

from __future__ import annotations

import functools
from collections.abc import Sequence
from typing import Any

import numpy as np
import pyarrow as pa

__all__ = [
    "as_dictionary",
    "from_numpy",
    "from_pylist",
    "repeated",
    "repeated_string",
    "same_bytes_throughout",
    "table_from_rows",
    "to_numpy",
]


def from_numpy(values: np.ndarray, nan_is_null: bool = False) -> pa.Array:
    """A 1-D float64 or int64 numpy array as an Arrow array (zero-copy when contiguous).

    Other numeric dtypes become float64. With ``nan_is_null``, NaN entries of a float
    array become nulls (validity bitmap).
    """
    values = np.ascontiguousarray(values)
    if values.dtype != np.int64 and values.dtype != np.float64:
        values = values.astype(np.float64)
    kind = pa.int64() if values.dtype == np.int64 else pa.float64()
    validity, nulls = None, 0
    if nan_is_null and kind == pa.float64():
        missing = np.isnan(values)
        nulls = int(missing.sum())
        if nulls:
            validity = pa.py_buffer(np.packbits(~missing, bitorder="little"))
            values = np.where(missing, 0.0, values)
    return pa.Array.from_buffers(
        kind, len(values), [validity, pa.py_buffer(values)], null_count=nulls
    )


@functools.lru_cache(maxsize=16)
def _offsets(n: int, width: int, start: int = 0) -> pa.Buffer:
    """The offsets of ``n`` strings of ``width`` bytes, the first at byte ``start``."""
    return pa.py_buffer(np.arange(n + 1, dtype=np.int32) * width + start)


def repeated_string(value: str, n: int) -> pa.Array:
    """``n`` copies of ``value`` as a string array, built from buffers (no Python list)."""
    data = value.encode()
    return pa.StringArray.from_buffers(n, _offsets(n, len(data)), pa.py_buffer(data * n))


@functools.lru_cache(maxsize=16)
def _zero_codes(n: int) -> pa.Array:
    return pa.Array.from_buffers(pa.int32(), n, [None, pa.py_buffer(np.zeros(n, np.int32))])


def same_bytes_throughout(array: pa.Array) -> bool:
    """Whether a string or fixed-width (float, int) array without nulls holds one value,
    byte for byte, throughout (False for an empty array, one with nulls or another type).

    Its buffers are compared with memcmp (``pyarrow.Buffer.equals``), without temporaries:
    the values repeat one value iff they equal themselves shifted by one value, and the
    offsets of a string array are then those of equal-width strings. A float column of
    0.0 and -0.0, or of NaNs with different payloads, is not one value in bytes.
    (``pyarrow.compute.min_max`` or ``count_distinct`` answer too, but take ten times as
    long on a trial's 60 000 ids: 690 or 820 µs against 65 µs, on the writer's path.)
    """
    n = len(array)
    if n == 0 or array.null_count:
        return False
    if array.type == pa.string():
        _, offsets, data = array.buffers()
        start, end = np.frombuffer(offsets, dtype=np.int32, count=n + 1, offset=array.offset * 4)[
            [0, -1]
        ]
        width, rest = divmod(int(end - start), n)
        if rest or not _offsets(n, width, int(start)).equals(
            offsets.slice(array.offset * 4, (n + 1) * 4)
        ):
            return False
        values = data.slice(int(start), n * width) if width else None
    elif pa.types.is_integer(array.type) or pa.types.is_floating(array.type):
        width = array.type.bit_width // 8
        values = array.buffers()[1].slice(array.offset * width, n * width)
    else:
        return False
    return values is None or values.slice(width).equals(values.slice(0, (n - 1) * width))


def as_dictionary(array: pa.Array | pa.ChunkedArray) -> pa.Array:
    """A string column as a dictionary array (int32 codes), as a Parquet writer takes it.

    A column that is one value throughout (a trial's id or axis: a per-trial constant) gets
    a one-entry dictionary and shared zero codes, found by comparing its bytes, without
    hashing each value; any other column (and one with nulls) is dictionary-encoded by
    pyarrow. The values are unchanged either way.
    """
    if isinstance(array, pa.ChunkedArray):
        array = array.chunk(0) if array.num_chunks == 1 else array.combine_chunks()
    if pa.types.is_dictionary(array.type):
        return array
    if array.type == pa.string() and same_bytes_throughout(array):
        return pa.DictionaryArray.from_arrays(
            _zero_codes(len(array)), repeated_string(array[0].as_py(), 1)
        )
    return array.dictionary_encode()


def to_numpy(array: pa.Array | pa.ChunkedArray) -> np.ndarray:
    """A numpy view of a numeric Arrow array without nulls (zero-copy for one chunk).

    Booleans, strings and arrays with nulls are converted by pyarrow instead.
    """
    if isinstance(array, pa.ChunkedArray):
        array = array.chunk(0) if array.num_chunks == 1 else array.combine_chunks()
    if pa.types.is_dictionary(array.type):
        array = array.dictionary_decode()
    if array.null_count or not (
        pa.types.is_integer(array.type) or pa.types.is_floating(array.type)
    ):
        converted: np.ndarray = array.to_numpy(zero_copy_only=False)  # pyarrow is untyped
        return converted
    kind = (
        "f"
        if pa.types.is_floating(array.type)
        else "i"
        if pa.types.is_signed_integer(array.type)
        else "u"
    )
    dtype = np.dtype(f"{kind}{array.type.bit_width // 8}")
    return np.frombuffer(
        array.buffers()[1], dtype=dtype, count=len(array), offset=array.offset * dtype.itemsize
    )


def from_pylist(values: Sequence[Any], type_: pa.DataType) -> pa.Array:
    """Python floats, ints or strings (None is null) as an Arrow array of ``type_``.

    ``type_`` is float64, int64 or string. ``pyarrow.array(list)`` would import pandas.
    """
    n = len(values)
    present = np.fromiter((v is not None for v in values), dtype=bool, count=n)
    nulls = n - int(present.sum())
    validity = pa.py_buffer(np.packbits(present, bitorder="little")) if nulls else None
    if type_ == pa.string():
        data = [b"" if v is None else str(v).encode() for v in values]
        offsets = np.zeros(n + 1, dtype=np.int32)
        np.cumsum(np.fromiter(map(len, data), dtype=np.int64, count=n), out=offsets[1:])
        return pa.StringArray.from_buffers(
            n, pa.py_buffer(offsets), pa.py_buffer(b"".join(data)), validity, nulls
        )
    if type_ == pa.float64() or type_ == pa.int64():
        dtype = np.float64 if type_ == pa.float64() else np.int64
        array = np.fromiter((0 if v is None else v for v in values), dtype=dtype, count=n)
        return pa.Array.from_buffers(type_, n, [validity, pa.py_buffer(array)], null_count=nulls)
    raise TypeError(f"from_pylist: unsupported type {type_}")


def table_from_rows(rows: Sequence[dict[str, Any]], schema: pa.Schema) -> pa.Table:
    """A table of ``schema`` from dicts keyed by its column names (missing keys are null),
    built column by column without pandas (see :func:`from_pylist`)."""
    columns = [from_pylist([row.get(f.name) for row in rows], f.type) for f in schema]
    return pa.Table.from_arrays(columns, schema=schema)


def repeated(value: Any, type_: pa.DataType, n: int) -> pa.Array:
    """``n`` copies of ``value`` (None: nulls) as an array of ``type_`` (string, float64 or
    int64), without pandas (``pyarrow.repeat(pyarrow.scalar(...))`` imports it)."""
    if value is None:
        return pa.nulls(n, type_)
    if type_ == pa.string():
        return repeated_string(str(value), n)
    if type_ == pa.float64() or type_ == pa.int64():
        return from_numpy(
            np.full(n, value, dtype=np.float64 if type_ == pa.float64() else np.int64)
        )
    raise TypeError(f"repeated: unsupported type {type_}")
