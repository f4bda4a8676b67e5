"""Reading dsest tables row group by row group: :func:`open_source` opens a Parquet file,
an Arrow IPC file or an Arrow IPC stream (sniffed from its magic bytes; ``-`` reads stdin)
and :meth:`TableSource.iter_trials` yields it one trial at a time, its memory bounded by
a few trials. The string columns constant within a trial are read as dictionaries
(:func:`_parquet_file`); a file modified while being read is refused
(:mod:`dsest.pinnedfile`).
"""

from __future__ import annotations

import io
import os
import shutil
import stat
import sys
import tempfile
from collections.abc import Iterable, Iterator, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import IO, Any

import numpy as np
import pyarrow as pa
import pyarrow.ipc as ipc
import pyarrow.parquet as pq

from dsest import provenance
from dsest.arrays import to_numpy
from dsest.errors import InputError
from dsest.parallel import background
from dsest.pinnedfile import MODIFIED, FileIdentity, HashingReader, PinnedFile, first_line
from dsest.tableformat import STDIO, Format, sniff

TRIAL_KEY = "trial_id"
_DICTIONARY_COLUMNS = ("trial_id", "axis", "method")


@dataclass
class TableSource:
    """An opened input table. Use :func:`open_source`; read with :meth:`iter_trials`.

    ``metadata`` is the file's key-value metadata, ``provenance`` its decoded
    ``dsest`` entry (or None), ``schema`` the Arrow schema.
    """

    name: str
    format: Format
    schema: pa.Schema
    metadata: dict[bytes, bytes]
    _parquet: pq.ParquetFile | None = None
    _batches: Iterator[pa.RecordBatch] | None = None
    _hasher: HashingReader | None = None
    _file: PinnedFile | None = field(default=None, repr=False)
    #: string columns read as dictionaries only because each row group holds one value of
    #: them (see _parquet_file): read_all gives them back as strings, as the file has them
    _constants: tuple[str, ...] = ()

    @property
    def provenance(self) -> dict[str, Any] | None:
        return provenance.decode(self.metadata)

    @property
    def parquet_metadata(self) -> pq.FileMetaData | None:
        """The Parquet footer (row groups, their statistics), None for Arrow inputs."""
        return None if self._parquet is None else self._parquet.metadata

    @property
    def num_row_groups(self) -> int | None:
        """Number of Parquet row groups (usually the number of trials), None for streams."""
        return None if self._parquet is None else self._parquet.num_row_groups

    def sha256(self) -> str:
        """SHA-256 of the input's bytes (for stdin: of what has been read so far).

        For a file, raises :class:`InputError` if it was modified while being read.
        """
        if self._hasher is not None:
            return self._hasher.digest.hexdigest()
        assert self._file is not None
        return self._file.sha256()

    def identity(self) -> FileIdentity | None:
        """The file's :class:`FileIdentity` when it was opened (None for stdin or a pipe)."""
        return None if self._file is None or self._hasher is not None else self._file.identity

    def check_identity(self, expected: FileIdentity) -> None:
        """Raise :class:`InputError` unless this is the version ``expected`` of the file
        (the one the other parts of a file split across workers read)."""
        if self.identity() != expected:
            raise InputError(
                "the file was modified while dsest was reading it (its trials "
                "were read from two versions of it); run again once whatever "
                "writes it has finished",
                file=self.name,
            )

    def sha256_ready(self) -> bool:
        """Whether :meth:`sha256` would return at once (a file's hash runs in the background)."""
        return self._file is None or not self._file.hashing

    def input_record(self) -> dict[str, str]:
        """This input's entry in a provenance step."""
        return provenance.input_record(self.name, self.sha256())

    def close(self) -> None:
        """Release the file (also done when the source is garbage-collected)."""
        if self._file is not None:
            self._file.close()

    def __enter__(self) -> TableSource:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def _chunks(
        self, columns: Sequence[str] | None, jobs: int, row_groups: range | None = None
    ) -> Iterator[pa.Table]:
        if self._parquet is not None:
            pf = self._parquet
            cols = list(pf.schema_arrow.names) if columns is None else list(columns)
            groups = range(pf.num_row_groups) if row_groups is None else row_groups

            # Row group by row group, read (and decompressed) by one background thread up
            # to two row groups ahead, so that it overlaps the caller's work on a trial:
            # memory stays bounded by a few trials. One reader thread only: a
            # ParquetFile must not be read from several threads at once.
            def read(i: int) -> pa.Table:
                return pf.read_row_group(i, columns=cols, use_threads=jobs > 1)

            yield from background(read(i) for i in groups)
            return
        if row_groups is not None:
            raise ValueError(f"{self.name} is not a Parquet file: it has no row groups")
        assert self._batches is not None
        for batch in self._batches:
            table = pa.Table.from_batches([batch])
            yield table if columns is None else table.select(list(columns))

    def iter_trials(
        self,
        columns: Sequence[str] | None = None,
        jobs: int = 1,
        row_groups: range | None = None,
    ) -> Iterator[pa.Table]:
        """Yield one table per trial, in file order, reading only ``columns``.

        A Parquet file is read one row group at a time, by a background thread a
        little ahead of the caller, so memory is bounded by a few trials, not by the
        file; ``jobs > 1`` also lets pyarrow decode the columns of a row group on
        several threads. Rows of a
        trial must be contiguous; a trial id that reappears after another trial is
        an :class:`InputError`. ``columns`` must include ``trial_id`` (added if not).
        ``row_groups``: read only these row groups of a Parquet file (a part of a file
        split across workers; the trials must not cross its ends).
        """
        if columns is not None and TRIAL_KEY not in columns:
            columns = [TRIAL_KEY, *columns]
        try:
            yield from split_trials(self._chunks(columns, jobs, row_groups), self.name)
        except (pa.ArrowException, OSError, InputError) as exc:
            self._check_unchanged(exc)
            if isinstance(exc, InputError):
                raise
            raise InputError(f"cannot read table data: {first_line(exc)}", file=self.name) from exc
        if self._file is not None:
            self._file.check_unchanged()

    def _check_unchanged(self, exc: BaseException) -> None:
        """Raise the "modified while being read" error, from ``exc`` (a decoding error),
        if the file changed since it was opened: its new bytes are why it did not decode."""
        if self._file is not None and self._hasher is None and self._file.changed():
            raise InputError(MODIFIED, file=self.name) from exc

    def read_all(self, columns: Sequence[str] | None = None) -> pa.Table:
        """The whole table (for small files such as results)."""
        try:
            tables = list(self._chunks(columns, 1))
        except (pa.ArrowException, OSError) as exc:
            self._check_unchanged(exc)
            raise InputError(f"cannot read table data: {first_line(exc)}", file=self.name) from exc
        if not tables:
            table = (
                self.schema.empty_table()
                if columns is None
                else pa.table({c: pa.array([], self.schema.field(c).type) for c in columns})
            )
        else:
            table = pa.concat_tables(tables)
        for name in self._constants:
            if name in table.column_names:
                i = table.schema.get_field_index(name)
                column = table.column(i)
                table = table.set_column(
                    i,
                    table.schema.field(i).with_type(column.type.value_type),
                    column.cast(column.type.value_type),
                )
        return table


def trial_runs(chunk: pa.Table, name: str | None = None) -> Iterator[tuple[str, pa.Table]]:
    """Split a table into its contiguous runs of ``trial_id``: ``(trial_id, rows)`` in order.

    O(1) when the chunk holds one trial read as a dictionary (one row group per trial).
    """
    ids = chunk.column(TRIAL_KEY)
    if ids.null_count:
        raise InputError("trial_id is null in some rows", file=name, column=TRIAL_KEY)
    if chunk.num_rows == 0:
        return
    # Work on integer dictionary codes: a string column to numpy makes Python objects, and
    # pyarrow's Array.to_numpy imports pandas when it is installed (0.6 s); arrays.to_numpy
    # does not.
    coded = ids if pa.types.is_dictionary(ids.type) else ids.dictionary_encode()
    if coded.num_chunks == 1 and len(coded.chunk(0).dictionary) == 1:
        yield str(coded.chunk(0).dictionary[0].as_py()), chunk
        return
    combined = coded.combine_chunks()
    codes = to_numpy(combined.indices)
    labels = combined.dictionary.to_pylist()
    change = np.flatnonzero(codes[1:] != codes[:-1]) + 1
    starts = np.concatenate([[0], change])
    ends = np.concatenate([change, [len(codes)]])
    for a, b in zip(starts, ends, strict=True):
        yield str(labels[codes[a]]), chunk.slice(int(a), int(b - a))


def split_trials(chunks: Iterable[pa.Table], name: str) -> Iterator[pa.Table]:
    """Regroup a sequence of tables into one table per contiguous run of ``trial_id``."""
    seen: set[str] = set()
    pending: list[pa.Table] = []
    pending_id: str | None = None
    for chunk in chunks:
        for tid, part in trial_runs(chunk, name):
            if tid == pending_id:
                pending.append(part)
                continue
            if pending:
                yield pa.concat_tables(pending) if len(pending) > 1 else pending[0]
            if tid in seen:
                raise InputError(
                    "rows of this trial are not contiguous (sort by trial_id, then t)",
                    file=name,
                    trial=tid,
                    column=TRIAL_KEY,
                )
            seen.add(tid)
            pending, pending_id = [part], tid
    if pending:
        yield pa.concat_tables(pending) if len(pending) > 1 else pending[0]


def open_source(
    name: str | Path, stdin: IO[bytes] | None = None, *, hashing: bool = True
) -> TableSource:
    """Open a Parquet file, Arrow IPC file or Arrow IPC stream; ``-`` reads stdin.

    The file is opened once: its samples, metadata and SHA-256 come from the same
    bytes. A named pipe (``<(command)``) is read like stdin. Raises
    :class:`InputError` (exit 3) for a missing, empty or non-table input.
    ``hashing=False``: a file's SHA-256 is not computed (for a part of a file split
    across workers: the process that gathers the parts hashes it, once);
    :meth:`TableSource.sha256` then raises ValueError.
    """
    name = str(name)
    if name == STDIO:
        return _open_stream_input(stdin if stdin is not None else sys.stdin.buffer, "<stdin>")
    try:
        fd = os.open(name, os.O_RDONLY)
    except FileNotFoundError:
        raise InputError("no such file", file=name) from None
    except IsADirectoryError:
        raise InputError("is a folder, not a table file", file=name) from None
    except OSError as exc:
        raise InputError(f"cannot open: {exc.strerror}", file=name) from None
    mode = os.fstat(fd).st_mode
    if stat.S_ISFIFO(mode) or stat.S_ISCHR(mode):
        return _open_stream_input(os.fdopen(fd, "rb"), name)
    if stat.S_ISDIR(mode):
        os.close(fd)
        raise InputError("is a folder, not a table file", file=name)
    return _open_pinned(PinnedFile(name, fd, hashing))


def _open_pinned(pinned: PinnedFile) -> TableSource:
    """The table of the pinned file; the file is closed when it cannot be read as one."""
    try:
        return _read_pinned(pinned)
    except BaseException:
        pinned.close()
        raise


def _arrow_source(
    name: str,
    fmt: Format,
    schema: pa.Schema,
    batches: Iterator[pa.RecordBatch],
    *,
    file: PinnedFile | None = None,
    hasher: HashingReader | None = None,
) -> TableSource:
    """An Arrow IPC input (a file or a stream) of ``schema``, read batch by batch."""
    return TableSource(
        name, fmt, schema, dict(schema.metadata or {}), _batches=batches, _hasher=hasher, _file=file
    )


def _read_pinned(pinned: PinnedFile) -> TableSource:
    name = pinned.name
    head = os.pread(pinned.fd, 8, 0)
    if not head:
        raise InputError("the file is empty", file=name)
    fmt = sniff(head)
    if fmt is None:
        raise InputError("not a Parquet or Arrow IPC file (unknown magic bytes)", file=name)
    try:
        mapped = pa.OSFile(pinned.reopen_path)
        if fmt == "parquet":
            pf, constants = _parquet_file(mapped)
            meta = dict(pf.schema_arrow.metadata or {})
            meta.update(pf.metadata.metadata or {})
            return TableSource(
                name, fmt, pf.schema_arrow, meta, _parquet=pf, _file=pinned, _constants=constants
            )
        if fmt == "arrow_file":
            reader = ipc.open_file(mapped)
            batches = (reader.get_batch(i) for i in range(reader.num_record_batches))
            return _arrow_source(name, fmt, reader.schema, batches, file=pinned)
        stream = ipc.open_stream(mapped)
        return _arrow_source(name, fmt, stream.schema, iter(stream), file=pinned)
    except (pa.ArrowException, OSError) as exc:
        if pinned.changed():
            raise InputError(MODIFIED, file=name) from exc
        raise InputError(f"not a readable {fmt} file: {first_line(exc)}", file=name) from exc


def _parquet_file(source: Any) -> tuple[pq.ParquetFile, tuple[str, ...]]:
    """The ParquetFile of ``source`` and the string columns it reads as dictionaries only
    because they are one value in every row group.

    String columns that are constant within a trial are read as dictionaries: a trial's
    row group then holds a one-entry dictionary, which makes the per-trial checks O(1)
    and saves decoding 60 000 copies of a string per row group (1.3 ms for one column of
    a network-protocol trial, 0.1 ms as a dictionary). Those are the named key columns and
    any string column whose statistics say it is one value in every row group.
    """
    probe = pq.ParquetFile(source)
    strings = [
        f.name
        for f in probe.schema_arrow
        if pa.types.is_string(f.type) or pa.types.is_large_string(f.type)
    ]
    named = [n for n in strings if n in _DICTIONARY_COLUMNS]
    constants = tuple(
        n for n in strings if n not in named and row_group_values(probe.metadata, n) is not None
    )
    if not named and not constants:
        return probe, ()
    return pq.ParquetFile(
        source, metadata=probe.metadata, read_dictionary=[*named, *constants]
    ), constants


def row_group_values(meta: pq.FileMetaData, name: str) -> list[Any] | None:
    """The one value of the top-level column ``name`` in each row group, from the row-group
    statistics (min equal to max, no nulls); None if the file has no row groups, no such
    column, or a row group that is empty or whose statistics do not say one value (or
    cannot be decoded)."""
    if meta.num_row_groups == 0:
        return None
    first = meta.row_group(0)
    index = next(
        (j for j in range(first.num_columns) if first.column(j).path_in_schema == name), None
    )
    if index is None:
        return None
    values = []
    try:
        for i in range(meta.num_row_groups):
            rg = meta.row_group(i)
            stats = rg.column(index).statistics
            if (
                rg.num_rows == 0
                or stats is None
                or not stats.has_min_max
                or stats.null_count != 0
                or stats.min != stats.max
            ):
                return None
            values.append(stats.min)
    except (pa.ArrowException, ValueError):  # statistics pyarrow cannot decode
        return None
    return values


def _open_stream_input(raw: IO[bytes], name: str) -> TableSource:
    hasher = HashingReader(raw)
    buffered = io.BufferedReader(hasher, buffer_size=1 << 20)
    head = buffered.peek(8)[:8]
    if not head:
        raise InputError("the input is empty", file=name)
    fmt = sniff(head)
    try:
        if fmt == "arrow_stream":
            reader = ipc.open_stream(buffered)
            return _arrow_source(name, fmt, reader.schema, iter(reader), hasher=hasher)
        if fmt in ("parquet", "arrow_file"):
            # Both need random access: spool the input to an unnamed temporary file (memory
            # stays bounded by a trial, as for a file) and read it as a file.
            spool = tempfile.TemporaryFile(prefix="dsest-stdin-")
            shutil.copyfileobj(buffered, spool, 1 << 20)
            spool.flush()
            pinned = PinnedFile(name, os.dup(spool.fileno()))
            spool.close()
            source = _open_pinned(pinned)
            source._hasher = hasher  # the digest of what came through the pipe
            return source
    except (pa.ArrowException, OSError) as exc:
        raise InputError(f"not a readable {fmt} input: {first_line(exc)}", file=name) from exc
    raise InputError("not a Parquet or Arrow IPC stream (unknown magic bytes)", file=name)


__all__ = [
    "TRIAL_KEY",
    "TableSource",
    "open_source",
    "row_group_values",
    "split_trials",
    "trial_runs",
]
