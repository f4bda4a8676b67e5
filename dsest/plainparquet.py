"""Read row groups of uncompressed Parquet straight into numpy, one copy per page.

dsest's trials files (``schema.TRIALS_PARQUET``) are uncompressed: float64 signals
PLAIN-encoded, per-trial constants dictionary-encoded. For such a file the values
of a page are already the bytes of a little-endian array, so this reader parses
each page header (Thrift compact) and reads the page's values with one
``preadv`` into the destination numpy array. pyarrow instead reads the chunk and
decodes it into fresh buffers: reading the paper protocol's 160 trials (538 MB)
took it 0.56-0.59 CPU-s, this 0.24 (medians of 7, same process).

Only a subset of Parquet is read here: flat columns of DOUBLE, FLOAT, INT64,
INT32 (no logical type) or UTF-8 BYTE_ARRAY; no compression; v1 data pages,
PLAIN or dictionary-encoded; in each column either every value or none present.
Anything else raises :class:`NotPlain` and the caller reads that row group with
pyarrow, so a file outside the subset is read correctly, only not faster.
"""

from __future__ import annotations

import functools
import os
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq

from dsest.thrift_compact import ThriftError, read_struct, read_varint

# parquet.thrift enums and field ids
_DATA_PAGE, _DICTIONARY_PAGE = 0, 2
_PLAIN, _PLAIN_DICTIONARY, _RLE, _RLE_DICTIONARY = 0, 2, 3, 8
_HEADER_READ = 512  # bytes read to parse a page header (pages with long statistics re-read)
_MAX_DICTIONARY = 4096  # larger string dictionaries are left to pyarrow

_NUMERIC = {
    ("DOUBLE", "double"): np.dtype("<f8"),
    ("FLOAT", "float"): np.dtype("<f4"),
    ("INT64", "int64"): np.dtype("<i8"),
    ("INT32", "int32"): np.dtype("<i4"),
}


#: Logical types whose values are the physical values unchanged.
_PLAIN_LOGICAL = ("None", "Int(bitWidth=64, isSigned=true)", "Int(bitWidth=32, isSigned=true)")


class NotPlain(Exception):
    """This row group is outside the subset this module reads; use pyarrow."""


@dataclass(frozen=True)
class ColumnPlan:
    """How to read one column: its Parquet column index, numpy dtype (None for a
    dictionary-encoded string column) and maximum definition level (0 or 1)."""

    name: str
    index: int
    dtype: np.dtype | None
    max_def: int


@dataclass(frozen=True)
class Plan:
    """The columns to read and the Arrow schema of the tables :func:`read_row_group` builds."""

    columns: tuple[ColumnPlan, ...]
    schema: pa.Schema
    #: Per column, the last page header parsed ({"bytes", "header"}). A compact-protocol
    #: struct is self-delimiting, so bytes that start with a known header's bytes decode
    #: to it: a signal's pages have the same header in every trial, parsed once.
    headers: dict[str, dict[str, Any]] = field(
        default_factory=dict, compare=False, repr=False)


def plan(pf: pq.ParquetFile, columns: list[str], dictionary: tuple[str, ...]) -> Plan | None:
    """A :class:`Plan` for reading ``columns`` of ``pf``, or None when a column's type is
    outside the subset. String columns must be in ``dictionary`` (they are read as
    dictionary<int32, string>, as ``ParquetFile(read_dictionary=...)`` reads them)."""
    arrow = pf.schema_arrow
    parquet = pf.schema
    index = {parquet.column(i).path: i for i in range(len(parquet))}
    plans, fields = [], []
    for name in columns:
        if name not in index or arrow.get_field_index(name) < 0:
            return None
        i = index[name]
        col = parquet.column(i)
        field = arrow.field(name)
        if col.max_repetition_level != 0 or col.max_definition_level > 1:
            return None
        if pa.types.is_dictionary(field.type):  # a ParquetFile opened with read_dictionary
            if not pa.types.is_string(field.type.value_type):
                return None
            field = field.with_type(field.type.value_type)
        if pa.types.is_string(field.type) and name in dictionary:
            if col.physical_type != "BYTE_ARRAY" or str(col.logical_type) != "String":
                return None
            dtype = None
            field = field.with_type(pa.dictionary(pa.int32(), pa.string()))
        else:
            dtype = _NUMERIC.get((col.physical_type, str(field.type)))
            if dtype is None or str(col.logical_type) not in _PLAIN_LOGICAL:
                return None
        plans.append(ColumnPlan(name, i, dtype, col.max_definition_level))
        fields.append(field)
    return Plan(tuple(plans), pa.schema(fields, metadata=arrow.metadata))


def read_row_group(fd: int, row_group: pq.RowGroupMetaData, plan: Plan) -> pa.Table:
    """Row group ``row_group`` of the file open on ``fd``, as a table of ``plan.schema``.

    Raises :class:`NotPlain` when the row group is outside the subset (or malformed:
    pyarrow then reports it).
    """
    n = row_group.num_rows
    try:
        arrays = [_read_column(fd, row_group.column(c.index), n, c, f.type, plan.headers)
                  for c, f in zip(plan.columns, plan.schema, strict=True)]
    except (ThriftError, IndexError, ValueError, KeyError, TypeError) as exc:
        raise NotPlain(str(exc)) from exc
    return pa.Table.from_arrays(arrays, schema=plan.schema)


def _read_column(fd: int, meta: Any, n: int, col: ColumnPlan, arrow_type: pa.DataType,
                 headers: dict[str, dict[str, Any]]):
    if meta.compression != "UNCOMPRESSED":
        raise NotPlain(f"{col.name}: compressed ({meta.compression})")
    start = meta.dictionary_page_offset if meta.has_dictionary_page else meta.data_page_offset
    end = start + meta.total_compressed_size
    dtype = col.dtype if col.dtype is not None else np.dtype(np.int32)  # strings: indices
    values: np.ndarray | None = None  # allocated once a page is not one repeated index
    constant: int | None = None  # the dictionary index of every value so far, if one
    dictionary: Any = None
    filled = nulls = 0
    pos = start
    while pos < end:
        head = os.pread(fd, min(_HEADER_READ, end - pos), pos)
        header, size_h = _page_header(fd, head, pos, end, headers.setdefault(col.name, {}))
        body, size = pos + size_h, header[3]
        pos = body + size
        if pos > end:
            raise NotPlain(f"{col.name}: page runs past its column chunk")
        if header[1] == _DICTIONARY_PAGE:
            page = header[7]
            if page[2] not in (_PLAIN, _PLAIN_DICTIONARY) or dictionary is not None:
                raise NotPlain(f"{col.name}: dictionary page encoding {page[2]}")
            dictionary = _plain_dictionary(os.pread(fd, size, body), page[1], col)
            continue
        if header[1] != _DATA_PAGE:
            raise NotPlain(f"{col.name}: page type {header[1]}")
        page = header[5]
        count, encoding = page[1], page[2]
        if filled + nulls + count > n:
            raise NotPlain(f"{col.name}: more values than rows")
        data = head[size_h:size_h + size]
        if len(data) < min(size, 4):  # a header that filled the first read
            data = os.pread(fd, min(size, _HEADER_READ), body)
        levels = 0
        if col.max_def:
            if page[3] != _RLE:
                raise NotPlain(f"{col.name}: definition levels not RLE")
            levels = 4 + int.from_bytes(data[:4], "little")
            if levels > len(data):
                data = os.pread(fd, levels, body)
            defined = _rle_hybrid(data[4:levels], 1, count)
            if not isinstance(defined, int):
                raise NotPlain(f"{col.name}: some values are null")
            if not defined:
                nulls += count
                continue
        if encoding == _PLAIN and col.dtype is not None:
            nbytes = size - levels
            if nbytes != count * dtype.itemsize:
                raise NotPlain(f"{col.name}: page size does not match its values")
            if values is None:
                values = _materialise(n, dtype, filled, constant, dictionary, col)
            view = memoryview(values[filled:filled + count]).cast("B")
            if os.preadv(fd, [view], body + levels) != nbytes:
                raise NotPlain(f"{col.name}: short read")
        elif encoding in (_PLAIN_DICTIONARY, _RLE_DICTIONARY) and dictionary is not None:
            if len(data) < size:
                data = os.pread(fd, size, body)
            indices = _rle_hybrid(data[levels + 1:size], data[levels], count)
            if isinstance(indices, int) and values is None and constant in (None, indices):
                constant = indices  # still one repeated index: nothing to write yet
            else:
                if values is None:
                    values = _materialise(n, dtype, filled, constant, dictionary, col)
                values[filled:filled + count] = _decode(indices, dictionary, col)
        else:
            raise NotPlain(f"{col.name}: encoding {encoding}")
        filled += count
    if nulls:
        if filled:
            raise NotPlain(f"{col.name}: some values are null")
        return pa.nulls(n, arrow_type)
    if filled != n:
        raise NotPlain(f"{col.name}: {filled} values for {n} rows")
    if values is None:  # one dictionary value throughout: the per-trial constants
        if constant is None or not 0 <= constant < len(dictionary):
            raise NotPlain(f"{col.name}: dictionary index out of range")
        value = constant if col.dtype is None else dictionary[constant]
        values = _constant_array(dtype.str, np.asarray(value, dtype=dtype).tobytes(), n)
    elif col.dtype is None and n and not (0 <= values.min() and values.max() < len(dictionary)):
        raise NotPlain(f"{col.name}: dictionary index out of range")
    buffers = [None, pa.py_buffer(values)]
    if col.dtype is None:
        return pa.DictionaryArray.from_arrays(pa.Array.from_buffers(pa.int32(), n, buffers),
                                              dictionary, safe=False)  # indices checked
    return pa.Array.from_buffers(arrow_type, n, buffers)


def _materialise(n: int, dtype: np.dtype, filled: int, constant: int | None,
                 dictionary: Any, col: ColumnPlan) -> np.ndarray:
    """The column's value array, its first ``filled`` rows set to the repeated index
    ``constant`` seen so far (decoded)."""
    values = np.empty(n, dtype=dtype)
    if filled:
        values[:filled] = _decode(constant, dictionary, col)
    return values


def _decode(indices: int | np.ndarray, dictionary: Any, col: ColumnPlan):
    """Dictionary indices as the column's values (indices themselves for strings)."""
    if col.dtype is None:
        return indices
    return dictionary[indices] if isinstance(indices, int) else np.take(dictionary, indices)


@functools.lru_cache(maxsize=16)  # at most 16 trial-length columns held
def _constant_array(dtype: str, value: bytes, n: int) -> np.ndarray:
    """A read-only array of ``n`` copies of the value whose bytes are ``value``, shared by
    every trial that needs it (a trial's constants repeat across trials: delays,
    stiffnesses, repeat numbers). Keyed on the bytes, so -0.0 is not 0.0."""
    out = np.full(n, np.frombuffer(value, dtype=np.dtype(dtype))[0], dtype=np.dtype(dtype))
    out.setflags(write=False)
    return out


def _page_header(fd: int, head: bytes, pos: int, end: int,
                 known: dict[str, Any]) -> tuple[dict, int]:
    """The page header at the start of ``head`` (read at ``pos``) and its length;
    ``known`` holds the column's last header (see :attr:`Plan.headers`)."""
    if known and head.startswith(known["bytes"]):
        return known["header"], len(known["bytes"])
    try:
        header, size = read_struct(head)
    except ThriftError:  # a header longer than the first read (long statistics)
        head = os.pread(fd, end - pos, pos)
        header, size = read_struct(head)
    known["bytes"], known["header"] = head[:size], header
    return header, size


def _plain_dictionary(data: bytes, count: int, col: ColumnPlan):
    """A dictionary page's values: a numpy array, or a string array for BYTE_ARRAY."""
    if col.dtype is not None:
        if len(data) != count * col.dtype.itemsize:
            raise NotPlain(f"{col.name}: dictionary page size")
        return np.frombuffer(data, dtype=col.dtype, count=count)
    if count > _MAX_DICTIONARY:
        raise NotPlain(f"{col.name}: {count} dictionary entries")
    offsets = np.empty(count + 1, dtype=np.int32)
    offsets[0] = 0
    chunks, pos = [], 0
    for i in range(count):
        size = int.from_bytes(data[pos:pos + 4], "little")
        pos += 4
        if pos + size > len(data):
            raise NotPlain(f"{col.name}: truncated dictionary")
        chunks.append(data[pos:pos + size])
        pos += size
        offsets[i + 1] = offsets[i] + size
    strings = pa.StringArray.from_buffers(count, pa.py_buffer(offsets),
                                          pa.py_buffer(b"".join(chunks)))
    strings.validate(full=True)  # the bytes must be UTF-8
    return strings


def _rle_hybrid(data: bytes, width: int, count: int) -> int | np.ndarray:
    """The first ``count`` values of an RLE / bit-packed hybrid run sequence of
    ``width``-bit values: an int when all are equal RLE runs, else an int32 array."""
    value_bytes = (width + 7) // 8
    runs: list[int | np.ndarray] = []
    lengths: list[int] = []
    got = pos = 0
    while got < count:
        header, pos = read_varint(data, pos)
        if header & 1 == 0:
            length = min(header >> 1, count - got)
            if length == 0 or pos + value_bytes > len(data):
                raise NotPlain("malformed RLE run")
            runs.append(int.from_bytes(data[pos:pos + value_bytes], "little"))
            pos += value_bytes
        else:
            groups = header >> 1
            nbytes = groups * width
            if groups == 0 or pos + nbytes > len(data):
                raise NotPlain("malformed bit-packed run")
            length = min(8 * groups, count - got)
            if width == 0:
                runs.append(np.zeros(length, dtype=np.int32))
            else:
                bits = np.unpackbits(np.frombuffer(data, np.uint8, nbytes, pos),
                                     bitorder="little").reshape(-1, width)
                runs.append((bits @ (1 << np.arange(width))).astype(np.int32)[:length])
            pos += nbytes
        lengths.append(length)
        got += length
    if all(isinstance(r, int) for r in runs) and len(set(runs)) == 1:
        return runs[0]  # type: ignore[return-value]
    return np.concatenate([np.full(k, r, dtype=np.int32) if isinstance(r, int) else r
                           for r, k in zip(runs, lengths, strict=True)])
