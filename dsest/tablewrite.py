"""Writing dsest tables: :class:`TableSink` (and :func:`write_table`) write Parquet, an
Arrow IPC file, CSV or a MATLAB file by the destination's extension, atomically
(:func:`dsest.publish.atomic_file`), or an Arrow IPC stream to stdout for ``-``.
Binary is never written to a terminal."""

from __future__ import annotations

import base64
import contextlib
import sys
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from types import TracebackType
from typing import IO, Any

import numpy as np
import pyarrow as pa
import pyarrow.csv as pacsv
import pyarrow.ipc as ipc
import pyarrow.parquet as pq

from dsest import provenance, publish
from dsest.arrays import as_dictionary
from dsest.errors import name_os_error
from dsest.outputs import check_not_terminal, check_output
from dsest.tableformat import STDIO, OutputFormat, output_format


@dataclass(frozen=True)
class ParquetOptions:
    """How a :class:`TableSink` encodes Parquet.

    ``dictionary``: columns to dictionary-encode (None: every string column; the
    per-trial constants are what pays for it, float signals only cost encoding
    time). ``statistics``: columns whose min/max go in the row-group metadata
    (None: all). ``compression``: a Parquet codec name or "none".
    ``compression_level``: the codec's level (None: its default).
    ``uncompressed``: columns written without the codec (noise-dominated signals
    that it would shrink by a few per cent at the full cost of compressing them).
    ``byte_stream_split``: float columns written with the BYTE_STREAM_SPLIT
    encoding (it helps a codec on noisy doubles).
    ``data_page_size`` (bytes) and ``max_rows_per_page`` bound a data page (None:
    pyarrow's defaults, 1 MB and, from pyarrow 20 or so, 20 000 rows; the row
    bound is left out on a pyarrow too old to know it).
    """

    compression: str = "zstd"
    compression_level: int | None = None
    uncompressed: tuple[str, ...] = ()
    dictionary: tuple[str, ...] | None = None
    statistics: tuple[str, ...] | None = None
    byte_stream_split: tuple[str, ...] = ()
    write_batch_size: int = 65536
    data_page_size: int | None = None
    max_rows_per_page: int | None = None


def _name_output(exc: OSError, dest: str) -> None:
    """Let an OSError of a writer name the output it was writing (pyarrow's say no path)."""
    if dest != STDIO:
        name_os_error(exc, dest)


class TableSink:
    """Write tables atomically to a file, or as an Arrow IPC stream to stdout (``-``).

    The format comes from the destination's extension
    (:data:`dsest.tableformat.EXTENSIONS`):
    Parquet (each :meth:`write` call becomes its own row group, so one trial per
    call gives one row group per trial), an Arrow IPC file, CSV (flat tables; a
    list column is written as its items joined by ``;``, dictionary columns as
    their values; no metadata) or a MATLAB file (``scipy.io.savemat``: one struct
    ``results`` of column vectors, strings as cell arrays, nulls as NaN or ``''``,
    the provenance JSON as the string variable ``dsest_provenance``). Use as a
    context manager: if the block raises, the temporary file is removed and the
    destination is untouched (:func:`dsest.publish.atomic_file`).
    """

    def __init__(
        self,
        dest: str | Path,
        schema: pa.Schema,
        metadata: Mapping[bytes, bytes] | None = None,
        stdout: IO[bytes] | None = None,
        options: ParquetOptions = ParquetOptions(),
        kind: str | None = None,
    ) -> None:
        self.dest = str(dest)
        self.schema = schema.with_metadata({**(schema.metadata or {}), **(metadata or {})})
        self._bare_schema = self.schema.remove_metadata()
        self._dictionary_columns: list[str] = []  # Parquet: written from dictionary arrays
        self._stdout = stdout
        self.options = options
        # The kind's formats are checked by the job (check_output) before any work.
        self.format: OutputFormat = output_format(dest, kind or "results")
        self._writer: Any = None
        self._publish: contextlib.AbstractContextManager[Path] | None = None
        self._pending: list[pa.Table] = []
        self.rows = 0

    def __enter__(self) -> TableSink:
        if self.format == "arrow_stream":
            out = self._stdout if self._stdout is not None else sys.stdout.buffer
            check_not_terminal(out)
            self._writer = ipc.new_stream(out, self.schema)
            return self
        check_output(self.dest, "results")
        self._publish = publish.atomic_file(self.dest)
        tmp = str(self._publish.__enter__())
        try:
            if self.format == "parquet":
                self._writer = self._parquet_writer(tmp)
            elif self.format == "arrow_file":
                self._writer = ipc.new_file(tmp, self.schema)
            elif self.format == "csv":
                self._writer = pacsv.CSVWriter(tmp, _flat_schema(self._bare_schema))
            else:
                self._writer = _MatWriter(tmp, self.schema)
        except BaseException as exc:
            if isinstance(exc, OSError):
                _name_output(exc, self.dest)
            self._publish.__exit__(*sys.exc_info())
            self._publish = None
            raise
        return self

    def _parquet_writer(self, tmp: str) -> pq.ParquetWriter:
        opts = self.options
        names = self.schema.names
        dictionary = (
            [
                f.name
                for f in self.schema
                if pa.types.is_string(f.type) or pa.types.is_large_string(f.type)
            ]
            if opts.dictionary is None
            else [c for c in opts.dictionary if c in names]
        )
        plain = [c for c in opts.uncompressed if c in names]
        # Byte-stream split only helps a codec: not for the columns written without one.
        split = [
            c
            for c in opts.byte_stream_split
            if c in names and c not in dictionary and c not in plain
        ]
        compression: str | dict[str, str] = opts.compression
        level: int | dict[str, int] | None = opts.compression_level
        if plain and opts.compression != "none":
            compression = {c: "none" if c in plain else opts.compression for c in names}
            if opts.compression_level is not None:  # a level is refused for "none" columns
                level = {c: opts.compression_level for c in names if c not in plain}
        kwargs: dict[str, Any] = dict(
            compression=compression,
            compression_level=level,
            use_dictionary=dictionary or False,
            write_statistics=True
            if opts.statistics is None
            else [c for c in opts.statistics if c in names] or False,
            use_byte_stream_split=split or False,
            write_batch_size=opts.write_batch_size,
            data_page_size=opts.data_page_size,
        )
        if opts.max_rows_per_page is not None:
            kwargs["max_rows_per_page"] = opts.max_rows_per_page
        # The dictionary-encoded string columns are handed to the writer as dictionary
        # arrays (arrays.as_dictionary): a per-trial constant then costs one dictionary
        # entry instead of hashing and comparing 60 000 strings, which was a quarter of the
        # network protocol's write time. The file's Arrow schema (ARROW:schema) must still
        # say string, so the writer does not store its own (it would say dictionary) and
        # the declared schema is stored at the close, as pyarrow stores it (identical
        # bytes; see __exit__).
        self._dictionary_columns = [
            c for c in dictionary if pa.types.is_string(self.schema.field(c).type)
        ]
        writer_schema = self._writer_schema = pa.schema(
            [
                f.with_type(pa.dictionary(pa.int32(), f.type))
                if f.name in self._dictionary_columns
                else f
                for f in self.schema
            ],
            metadata=self.schema.metadata,
        )
        if self._dictionary_columns:
            kwargs["store_schema"] = False
        try:
            return pq.ParquetWriter(tmp, writer_schema, **kwargs)
        except TypeError:  # a pyarrow without max_rows_per_page (it has no such bound)
            kwargs.pop("max_rows_per_page", None)
            return pq.ParquetWriter(tmp, writer_schema, **kwargs)

    def write(self, table: pa.Table) -> None:
        """Append ``table`` (cast to the sink's schema) as one row group / stream batch."""
        assert self._writer is not None, "use TableSink as a context manager"
        if not table.schema.equals(self._bare_schema, check_metadata=False):
            table = table.select(self.schema.names).cast(self._bare_schema)
        try:
            self._write(table)
        except OSError as exc:  # a full disk, say: the error names the output
            _name_output(exc, self.dest)
            raise
        self.rows += table.num_rows

    def _write(self, table: pa.Table) -> None:
        if self.format == "csv":
            self._writer.write_table(_flat_table(table))
        elif self.format == "parquet":
            if self._dictionary_columns:
                table = pa.Table.from_arrays(
                    [
                        as_dictionary(table.column(f.name))
                        if f.name in self._dictionary_columns
                        else table.column(f.name)
                        for f in self._writer_schema
                    ],
                    schema=self._writer_schema,
                )
            else:
                table = table.replace_schema_metadata(self.schema.metadata)
            self._writer.write_table(table, row_group_size=max(table.num_rows, 1))
        else:
            self._writer.write_table(table.replace_schema_metadata(self.schema.metadata))

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        writer, self._writer = self._writer, None
        published, self._publish = self._publish, None
        try:
            if writer is not None:
                if self.format == "parquet" and self._dictionary_columns:
                    writer.add_key_value_metadata(_stored_schema(self.schema))
                writer.close()
        except BaseException as error:
            if isinstance(error, OSError):
                _name_output(error, self.dest)
            if published is not None:
                published.__exit__(*sys.exc_info())
            raise
        if published is not None:
            try:
                published.__exit__(exc_type, exc, tb)
            except OSError as error:
                _name_output(error, self.dest)
                raise
        if self.format == "arrow_stream" and exc_type is None:
            out = self._stdout if self._stdout is not None else sys.stdout.buffer
            out.flush()


def _stored_schema(schema: pa.Schema) -> dict[str, str]:
    """The key-value metadata pyarrow's Parquet writer stores for ``schema``: its metadata
    and ``ARROW:schema``, the schema (with its metadata) as a base64 IPC message."""
    meta = {k.decode(): v.decode() for k, v in (schema.metadata or {}).items()}
    meta["ARROW:schema"] = base64.b64encode(schema.serialize().to_pybytes()).decode("ascii")
    return meta


def _flat_schema(schema: pa.Schema) -> pa.Schema:
    """The schema a flat-table writer (CSV) gets: dictionaries decoded, lists as strings."""
    fields = []
    for f in schema:
        t = f.type
        if pa.types.is_dictionary(t):
            t = t.value_type
        if pa.types.is_list(t) or pa.types.is_large_list(t):
            t = pa.string()
        fields.append(pa.field(f.name, t, f.nullable))
    return pa.schema(fields)


def _flat_table(table: pa.Table) -> pa.Table:
    columns = []
    for col in table.columns:
        if pa.types.is_dictionary(col.type):
            col = col.cast(col.type.value_type)
        if pa.types.is_list(col.type) or pa.types.is_large_list(col.type):
            col = pa.array(
                [None if v is None else ";".join(map(str, v)) for v in col.to_pylist()], pa.string()
            )
        columns.append(col)
    return pa.table(columns, schema=_flat_schema(table.schema.remove_metadata()))


class _MatWriter:
    """Collect tables and write one MATLAB struct of column vectors at close."""

    def __init__(self, path: str, schema: pa.Schema) -> None:
        self.path = path
        self.schema = schema
        self.tables: list[pa.Table] = []

    def write_table(self, table: pa.Table) -> None:
        self.tables.append(table)

    def close(self) -> None:
        from scipy.io import savemat  # start-up time: 0.6 s, for .mat outputs only

        table = pa.concat_tables(self.tables) if self.tables else self.schema.empty_table()
        struct: dict[str, np.ndarray] = {}
        for name, col in zip(table.column_names, _flat_table(table).columns, strict=True):
            if pa.types.is_string(col.type) or pa.types.is_large_string(col.type):
                cells = np.empty((len(col), 1), dtype=object)
                cells[:, 0] = ["" if v is None else v for v in col.to_pylist()]
                struct[name] = cells
            elif pa.types.is_boolean(col.type) and not col.null_count:
                struct[name] = np.asarray(col.to_pylist(), dtype=bool).reshape(-1, 1)
            else:
                values = col.cast(pa.float64()).to_numpy(zero_copy_only=False)
                struct[name] = np.asarray(values, dtype=np.float64).reshape(-1, 1)
        meta = self.schema.metadata or {}
        variables: dict[str, Any] = {"results": struct}
        if provenance.METADATA_KEY in meta:
            variables["dsest_provenance"] = meta[provenance.METADATA_KEY].decode()
        savemat(self.path, variables, long_field_names=True, do_compression=True)


def write_table(
    dest: str | Path,
    table: pa.Table,
    metadata: Mapping[bytes, bytes] | None = None,
    stdout: IO[bytes] | None = None,
    kind: str | None = None,
) -> None:
    """Write one table atomically (a single row group), or to stdout for ``-``."""
    with TableSink(dest, table.schema, metadata, stdout=stdout, kind=kind) as sink:
        sink.write(table)


__all__ = ["ParquetOptions", "TableSink", "write_table"]
