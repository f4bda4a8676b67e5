"""Reading and writing dsest tables: Parquet on disk, an Arrow IPC stream through a pipe.

A reader sniffs the format from the magic bytes, so a Parquet file, an Arrow IPC
file or an Arrow IPC stream works anywhere, and ``-`` means stdin / stdout.

Writers are atomic: a file is written to a hidden temporary file in the
destination folder and renamed over the destination only when complete, so a
failed or interrupted run leaves no partial file and never clobbers a good one.
Binary is never written to a terminal.
"""

from __future__ import annotations

import base64
import contextlib
import hashlib
import io
import os
import shutil
import stat
import sys
import tempfile
import threading
import time
from collections.abc import Iterable, Iterator, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import IO, Any, Literal, NamedTuple

import numpy as np
import pyarrow as pa
import pyarrow.ipc as ipc
import pyarrow.parquet as pq

from dsest import provenance, publish
from dsest.arrays import as_dictionary, to_numpy
from dsest.errors import (
    ConfigError,
    InputError,
    excerpt,
    name_limits,
    name_os_error,
    os_problem,
    short_path,
)
from dsest.parallel import background

Format = Literal["parquet", "arrow_file", "arrow_stream"]
OutputFormat = Literal["parquet", "arrow_file", "arrow_stream", "csv", "mat"]
STDIO = "-"
TRIAL_KEY = "trial_id"
_DICTIONARY_COLUMNS = ("trial_id", "axis", "method")

_PARQUET_MAGIC = b"PAR1"
_ARROW_FILE_MAGIC = b"ARROW1"
_STREAM_CONTINUATION = b"\xff\xff\xff\xff"


def sniff(head: bytes) -> Format | None:
    """The table format whose magic bytes start ``head`` (at least 8 bytes), or None."""
    if head.startswith(_PARQUET_MAGIC):
        return "parquet"
    if head.startswith(_ARROW_FILE_MAGIC):
        return "arrow_file"
    if head.startswith(_STREAM_CONTINUATION) and len(head) >= 8:
        return "arrow_stream"
    return None


class _HashingReader(io.RawIOBase):
    """A read-only stream that hashes every byte it passes on (for stdin's SHA-256)."""

    def __init__(self, raw: IO[bytes]) -> None:
        self._raw = raw
        self.digest = hashlib.sha256()

    def readable(self) -> bool:
        return True

    def readinto(self, buffer: Any) -> int:
        data = self._raw.read(len(buffer))
        n = len(data)
        buffer[:n] = data
        self.digest.update(data)
        return n


#: SHA-256 of the files this process has hashed, by (device, inode, size, mtime, ctime):
#: ``dsest run`` reads its trials file twice (estimate, then report) and hashes it once.
#: The change time cannot be set by a user and moves with every write, so a file
#: rewritten in between never matches its old entry.
_DIGESTS: dict[tuple[int, int, int, int, int], str] = {}

#: The problem of a file that changed while it was read (its size, modification time or
#: inode moved): reported instead of whatever decoding error the new bytes gave.
MODIFIED = ("the file was modified while dsest was reading it; run again once whatever "
            "writes it has finished")


def _identity(st: os.stat_result) -> tuple[int, int, int, int, int]:
    return (st.st_dev, st.st_ino, st.st_size, st.st_mtime_ns, st.st_ctime_ns)


class FileIdentity(NamedTuple):
    """What tells two versions of a file apart without reading it: its size (bytes),
    modification time (ns) and inode, as :meth:`_PinnedFile.check_unchanged` compares
    them (the device is left out: it differs between the machines of a cluster that
    mount the same shared filesystem)."""

    size: int
    mtime_ns: int
    inode: int

    @classmethod
    def of(cls, st: os.stat_result) -> FileIdentity:
        """The identity of a file from its ``os.stat``/``os.fstat``."""
        return cls(st.st_size, st.st_mtime_ns, st.st_ino)


class _PinnedFile:
    """One open file descriptor that both the reader and the SHA-256 use.

    The reader maps the file through ``/proc/self/fd/N`` (the same inode, whatever
    happens to the path meanwhile) and the hash is read from the descriptor in a
    background thread (hashlib and ``os.preadv`` release the GIL), so samples,
    metadata and SHA-256 all come from the same bytes even if the file is replaced
    by a rename. An in-place rewrite is caught by comparing ``fstat`` before and
    after (size, modification time, inode).
    """

    def __init__(self, name: str, fd: int, hashing: bool = True) -> None:
        self.name = name
        self.fd = fd
        self._stat = os.fstat(fd)
        self._value: str | None = _DIGESTS.get(_identity(self._stat))
        self._error: BaseException | None = None
        self._thread = threading.Thread(target=self._hash, daemon=True)
        self._hashed = hashing
        if self._value is None and hashing:
            self._thread.start()

    @property
    def identity(self) -> FileIdentity:
        """Size, modification time and inode of the file when it was opened."""
        return FileIdentity.of(self._stat)

    @property
    def hashing(self) -> bool:
        """Whether the background hash is still running."""
        return self._thread.is_alive()

    def _join(self) -> None:
        if self._thread.ident is not None:  # not started when the digest was known
            self._thread.join()

    @property
    def reopen_path(self) -> str:
        """A path that opens this very file (Linux ``/proc/self/fd``), else the name."""
        proc = f"/proc/self/fd/{self.fd}"
        return proc if os.path.exists(proc) else self.name

    def _hash(self) -> None:
        try:
            digest = hashlib.sha256()
            buffer = bytearray(1 << 20)
            view = memoryview(buffer)
            offset = 0
            while n := os.preadv(self.fd, [buffer], offset):
                digest.update(view[:n])
                offset += n
            self._value = digest.hexdigest()
        except BaseException as exc:  # noqa: BLE001 - re-raised in sha256()
            self._error = exc

    def sha256(self) -> str:
        """The digest, after checking that the file did not change while it was read."""
        self._join()
        if self._error is not None:
            raise InputError(f"cannot read the file: {_first_line(self._error)}",
                             file=self.name)
        self.check_unchanged()
        if self._value is None and not self._hashed:
            raise ValueError(f"{self.name} was opened with hashing=False: no SHA-256")
        assert self._value is not None
        _DIGESTS[_identity(self._stat)] = self._value
        return self._value

    def changed(self) -> bool:
        """Whether the file's size, modification time or inode differ from when it was
        opened (it was rewritten in place meanwhile)."""
        try:
            now = os.fstat(self.fd)
        except OSError:
            return False
        before = self._stat
        return (now.st_size, now.st_mtime_ns, now.st_ino) != (
            before.st_size, before.st_mtime_ns, before.st_ino)

    def check_unchanged(self) -> None:
        if self.changed():
            raise InputError(MODIFIED, file=self.name)

    def close(self) -> None:
        self._join()
        if self.fd >= 0:
            os.close(self.fd)
            self.fd = -1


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
    _hasher: _HashingReader | None = None
    _file: _PinnedFile | None = field(default=None, repr=False)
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
            raise InputError("the file was modified while dsest was reading it (its trials "
                             "were read from two versions of it); run again once whatever "
                             "writes it has finished", file=self.name)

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

    def _chunks(self, columns: Sequence[str] | None, jobs: int,
                row_groups: range | None = None) -> Iterator[pa.Table]:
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
        self, columns: Sequence[str] | None = None, jobs: int = 1,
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
            raise InputError(f"cannot read table data: {_first_line(exc)}", file=self.name) from exc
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
            raise InputError(f"cannot read table data: {_first_line(exc)}", file=self.name) from exc
        if not tables:
            table = self.schema.empty_table() if columns is None else pa.table(
                {c: pa.array([], self.schema.field(c).type) for c in columns})
        else:
            table = pa.concat_tables(tables)
        for name in self._constants:
            if name in table.column_names:
                i = table.schema.get_field_index(name)
                column = table.column(i)
                table = table.set_column(i, table.schema.field(i).with_type(
                    column.type.value_type), column.cast(column.type.value_type))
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
                    file=name, trial=tid, column=TRIAL_KEY,
                )
            seen.add(tid)
            pending, pending_id = [part], tid
    if pending:
        yield pa.concat_tables(pending) if len(pending) > 1 else pending[0]


def _first_line(exc: BaseException) -> str:
    text = str(exc).strip().splitlines()
    return excerpt(text[0], 200) if text else type(exc).__name__


def open_source(name: str | Path, stdin: IO[bytes] | None = None, *,
                hashing: bool = True) -> TableSource:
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
    pinned = _PinnedFile(name, fd, hashing)
    try:
        return _open_pinned(pinned)
    except BaseException:
        pinned.close()
        raise


def _open_pinned(pinned: _PinnedFile) -> TableSource:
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
            return TableSource(name, fmt, pf.schema_arrow, meta, _parquet=pf, _file=pinned,
                               _constants=constants)
        if fmt == "arrow_file":
            reader = ipc.open_file(mapped)
            batches = (reader.get_batch(i) for i in range(reader.num_record_batches))
            return TableSource(name, fmt, reader.schema, dict(reader.schema.metadata or {}),
                               _batches=batches, _file=pinned)
        stream = ipc.open_stream(mapped)
        return TableSource(name, fmt, stream.schema, dict(stream.schema.metadata or {}),
                           _batches=iter(stream), _file=pinned)
    except (pa.ArrowException, OSError) as exc:
        if pinned.changed():
            raise InputError(MODIFIED, file=name) from exc
        raise InputError(f"not a readable {fmt} file: {_first_line(exc)}", file=name) from exc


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
    strings = [f.name for f in probe.schema_arrow
               if pa.types.is_string(f.type) or pa.types.is_large_string(f.type)]
    named = [n for n in strings if n in _DICTIONARY_COLUMNS]
    constants = tuple(n for n in strings
                      if n not in named and row_group_values(probe.metadata, n) is not None)
    if not named and not constants:
        return probe, ()
    return pq.ParquetFile(source, metadata=probe.metadata,
                          read_dictionary=[*named, *constants]), constants


def row_group_values(meta: pq.FileMetaData, name: str) -> list[Any] | None:
    """The one value of the top-level column ``name`` in each row group, from the row-group
    statistics (min equal to max, no nulls); None if the file has no row groups, no such
    column, or a row group that is empty or whose statistics do not say one value (or
    cannot be decoded)."""
    if meta.num_row_groups == 0:
        return None
    first = meta.row_group(0)
    index = next((j for j in range(first.num_columns)
                  if first.column(j).path_in_schema == name), None)
    if index is None:
        return None
    values = []
    try:
        for i in range(meta.num_row_groups):
            rg = meta.row_group(i)
            stats = rg.column(index).statistics
            if (rg.num_rows == 0 or stats is None or not stats.has_min_max
                    or stats.null_count != 0 or stats.min != stats.max):
                return None
            values.append(stats.min)
    except (pa.ArrowException, ValueError):  # statistics pyarrow cannot decode
        return None
    return values


def _open_stream_input(raw: IO[bytes], name: str) -> TableSource:
    hasher = _HashingReader(raw)
    buffered = io.BufferedReader(hasher, buffer_size=1 << 20)
    head = buffered.peek(8)[:8]
    if not head:
        raise InputError("the input is empty", file=name)
    fmt = sniff(head)
    try:
        if fmt == "arrow_stream":
            reader = ipc.open_stream(buffered)
            return TableSource(name, fmt, reader.schema, dict(reader.schema.metadata or {}),
                               _batches=iter(reader), _hasher=hasher)
        if fmt in ("parquet", "arrow_file"):
            # Both need random access: spool the input to an unnamed temporary file (memory
            # stays bounded by a trial, as for a file) and read it as a file.
            spool = tempfile.TemporaryFile(prefix="dsest-stdin-")
            shutil.copyfileobj(buffered, spool, 1 << 20)
            spool.flush()
            pinned = _PinnedFile(name, os.dup(spool.fileno()))
            spool.close()
            try:
                source = _open_pinned(pinned)
            except BaseException:
                pinned.close()
                raise
            source._hasher = hasher  # the digest of what came through the pipe
            return source
    except (pa.ArrowException, OSError) as exc:
        raise InputError(f"not a readable {fmt} input: {_first_line(exc)}", file=name) from exc
    raise InputError("not a Parquet or Arrow IPC stream (unknown magic bytes)", file=name)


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


#: Output formats by file extension; ``-`` is an Arrow IPC stream on stdout.
EXTENSIONS: dict[str, OutputFormat] = {
    ".parquet": "parquet", ".arrow": "arrow_file", ".ipc": "arrow_file",
    ".csv": "csv", ".mat": "mat",
}
#: What each kind of table may be written as: trials are long (one row per sample) and
#: go to Parquet or Arrow; results and tracks are flat tables that also go to CSV and
#: MATLAB.
KIND_FORMATS: dict[str, tuple[OutputFormat, ...]] = {
    "trials": ("parquet", "arrow_file", "arrow_stream"),
    "results": ("parquet", "arrow_file", "arrow_stream", "csv", "mat"),
    "tracks": ("parquet", "arrow_file", "arrow_stream", "csv", "mat"),
}


def output_format(dest: str | Path, kind: str = "results") -> OutputFormat:
    """The format an output is written in, chosen by its extension (ConfigError if none)."""
    allowed = KIND_FORMATS[kind]
    if str(dest) == STDIO:
        return "arrow_stream"
    fmt = EXTENSIONS.get(Path(dest).suffix.lower())
    if fmt is None or fmt not in allowed:
        names = ", ".join(e for e, f in EXTENSIONS.items() if f in allowed)
        raise ConfigError(f"cannot tell the format of {str(dest)!r} from its extension; "
                          f"a {kind} file is written as {names} (or - for an Arrow IPC "
                          "stream on stdout)", key="output")
    return fmt


def check_output(
    dest: str | Path,
    kind: str = "results",
    inputs: Sequence[str | Path] = (),
    stdout: IO[bytes] | None = None,
) -> OutputFormat:
    """Refuse an output before any work is done (ConfigError, exit 2); returns its format.

    Refused: an extension that says no format ``kind`` can be written in; ``-`` on
    a terminal; a folder given as a file; a missing output folder; an output the file
    system would refuse (:func:`check_writable`); an output that is one of ``inputs``
    (the same path, a symlink to it or a hard link: same device and inode).
    """
    if str(dest) != STDIO and Path(dest).is_dir():
        raise ConfigError(f"{str(dest)!r} is a folder; give a file name", key="output")
    fmt = output_format(dest, kind)
    if fmt == "arrow_stream":
        check_not_terminal(stdout if stdout is not None else sys.stdout.buffer)
        return fmt
    path = Path(dest)
    folder = path.parent if str(path.parent) else Path(".")
    if not folder.is_dir():
        raise ConfigError(f"the output folder {str(folder)!r} does not exist", key="output")
    check_writable(dest)
    try:
        out = os.stat(path)
    except OSError:
        return fmt
    for name in inputs:
        if str(name) == STDIO:
            continue
        try:
            st = os.stat(name)
        except OSError:
            continue
        if (st.st_dev, st.st_ino) == (out.st_dev, out.st_ino):
            raise ConfigError(f"{str(dest)!r} is the input {str(name)!r}; writing it would "
                              "destroy the input; choose another output", key="output")
    return fmt


#: Free space under which an output is refused before any work (:func:`check_writable`):
#: no dsest output fits in less.
MIN_FREE_BYTES = 16 * 1024


def check_writable(dest: str | Path, key: str = "output") -> None:
    """Refuse (ConfigError naming ``key``, exit 2), before any work, an output that the file
    system would refuse once the work is done.

    ``dest`` is a file or a folder output (a report, a sweep); its folder must exist (the
    callers check it). Refused: a name or a path too long for the file system (NAME_MAX,
    PATH_MAX), counting the hidden temporary that is written beside it
    (``.NAME.PID.HEX.staging``); a folder where no file can be created (a real check: a
    temporary file is created there and removed, which catches permissions, a read-only
    file system and a file system without free inodes, for root too); a file system with
    less than :data:`MIN_FREE_BYTES` free. ``-`` (stdout) is not checked. A disk that
    fills up during the work is reported when it does (``dsest.errors.os_problem``).
    """
    if str(dest) == STDIO:
        return
    given = str(dest)
    path = os.path.abspath(given)
    folder = os.path.dirname(path)
    name_max, path_max = name_limits(folder)
    extra = len(publish.temp_name(path, "staging").name) - len(os.path.basename(path))
    name = os.path.basename(path)
    if len(os.fsencode(name)) + extra > name_max:
        raise ConfigError(f"{short_path(given)}: the name is too long for the file system "
                          f"({len(os.fsencode(name))} bytes; at most {name_max - extra} here); "
                          "choose a shorter name", key=key)
    if len(os.fsencode(path)) + extra >= path_max:
        raise ConfigError(f"{short_path(given)}: the path is too long for the file system "
                          f"({len(os.fsencode(path))} bytes; at most {path_max - 1 - extra}); "
                          "choose a shorter path", key=key)
    probe = publish.temp_name(given.rstrip("/") or given)
    try:
        os.close(os.open(probe, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o600))
    except OSError as exc:
        problem = os_problem(exc) or f"{short_path(given)}: cannot be written: {exc.strerror}"
        raise ConfigError(problem, key=key) from None
    try:
        os.unlink(probe)
    except OSError as exc:  # a sticky folder of someone else's, say: it cannot be replaced
        problem = os_problem(exc) or f"{short_path(given)}: cannot be written: {exc.strerror}"
        raise ConfigError(problem, key=key) from None
    try:
        st = os.statvfs(folder)
    except OSError:
        return
    free = (st.f_bfree if os.geteuid() == 0 else st.f_bavail) * st.f_frsize
    if st.f_blocks and free < MIN_FREE_BYTES:  # f_blocks 0: a file system that does not say
        raise ConfigError(f"{short_path(given)}: the file system is full ({free // 1024} KiB "
                          "free); free some space, or choose a folder on another file system",
                          key=key)


def _name_output(exc: OSError, dest: str) -> None:
    """Let an OSError of a writer name the output it was writing (pyarrow's say no path)."""
    if dest != STDIO:
        name_os_error(exc, dest)


class TableSink:
    """Write tables atomically to a file, or as an Arrow IPC stream to stdout (``-``).

    The format comes from the destination's extension (:data:`EXTENSIONS`):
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
                import pyarrow.csv as pacsv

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
            [f.name for f in self.schema if pa.types.is_string(f.type)
             or pa.types.is_large_string(f.type)]
            if opts.dictionary is None else [c for c in opts.dictionary if c in names]
        )
        plain = [c for c in opts.uncompressed if c in names]
        # Byte-stream split only helps a codec: not for the columns written without one.
        split = [c for c in opts.byte_stream_split
                 if c in names and c not in dictionary and c not in plain]
        compression: str | dict[str, str] = opts.compression
        level: int | dict[str, int] | None = opts.compression_level
        if plain and opts.compression != "none":
            compression = {c: "none" if c in plain else opts.compression for c in names}
            if opts.compression_level is not None:  # a level is refused for "none" columns
                level = {c: opts.compression_level for c in names if c not in plain}
        kwargs: dict[str, Any] = dict(
            compression=compression, compression_level=level,
            use_dictionary=dictionary or False,
            write_statistics=True if opts.statistics is None
            else [c for c in opts.statistics if c in names] or False,
            use_byte_stream_split=split or False,
            write_batch_size=opts.write_batch_size, data_page_size=opts.data_page_size,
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
        self._dictionary_columns = [c for c in dictionary
                                    if pa.types.is_string(self.schema.field(c).type)]
        writer_schema = self._writer_schema = pa.schema(
            [f.with_type(pa.dictionary(pa.int32(), f.type))
             if f.name in self._dictionary_columns else f for f in self.schema],
            metadata=self.schema.metadata)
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
                    [as_dictionary(table.column(f.name)) if f.name in self._dictionary_columns
                     else table.column(f.name) for f in self._writer_schema],
                    schema=self._writer_schema)
            else:
                table = table.replace_schema_metadata(self.schema.metadata)
            self._writer.write_table(table, row_group_size=max(table.num_rows, 1))
        else:
            self._writer.write_table(table.replace_schema_metadata(self.schema.metadata))

    def __exit__(self, exc_type: Any, exc: Any, tb: Any) -> None:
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
            col = pa.array([None if v is None else ";".join(map(str, v))
                            for v in col.to_pylist()], pa.string())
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
        from scipy.io import savemat

        table = (pa.concat_tables(self.tables) if self.tables
                 else self.schema.empty_table())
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


def check_not_terminal(stream: IO[bytes]) -> None:
    """Refuse (ConfigError) to write binary to a terminal."""
    isatty = getattr(stream, "isatty", None)
    if isatty is not None and isatty():
        raise ConfigError(
            "refusing to write binary data to a terminal; redirect stdout or give a file",
            key="output",
        )


# ---------------------------------------------------------------- following a live input


class LiveInput(io.RawIOBase):
    """A blocking reader of a pipe or a growing file: ``read(n)`` returns ``n`` bytes or EOF.

    A pipe ends when its writer closes it. A regular file is polled every
    ``poll_s`` at its end until more bytes arrive; with ``idle_timeout_s`` it
    ends after that long without growth (``timed_out`` is then True). Every
    byte read is hashed (``digest``).
    """

    def __init__(self, fd: int, idle_timeout_s: float | None = None, poll_s: float = 0.02,
                 close_fd: bool = False) -> None:
        super().__init__()
        self.fd = fd
        self.regular = stat.S_ISREG(os.fstat(fd).st_mode)
        self.idle_timeout_s = idle_timeout_s
        self.poll_s = poll_s
        self.timed_out = False
        self.digest = hashlib.sha256()
        self._close_fd = close_fd

    def readable(self) -> bool:
        return True

    def read(self, n: int = -1) -> bytes:
        if n is None or n < 0:
            n = sys.maxsize
        chunks: list[bytes] = []
        got = 0
        idle_since: float | None = None
        while got < n:
            data = os.read(self.fd, min(n - got, 1 << 20))
            if data:
                chunks.append(data)
                got += len(data)
                idle_since = None
                continue
            if not self.regular or self.timed_out:
                break
            now = time.monotonic()
            idle_since = now if idle_since is None else idle_since
            if self.idle_timeout_s is not None and now - idle_since >= self.idle_timeout_s:
                self.timed_out = True
                break
            time.sleep(self.poll_s)
        out = b"".join(chunks)
        self.digest.update(out)
        return out

    def readinto(self, buffer: Any) -> int:
        data = self.read(len(buffer))
        buffer[: len(data)] = data
        return len(data)

    def close(self) -> None:
        if self._close_fd and not self.closed:
            os.close(self.fd)
        super().close()


class PrefixedInput(io.RawIOBase):
    """``head`` followed by the rest of ``live`` (the sniffed magic bytes put back)."""

    def __init__(self, head: bytes, live: LiveInput) -> None:
        super().__init__()
        self._head = head
        self._live = live

    def readable(self) -> bool:
        return True

    def read(self, n: int = -1) -> bytes:
        if self._head:
            if n is None or n < 0:
                out, self._head = self._head + self._live.read(), b""
                return out
            out, self._head = self._head[:n], self._head[n:]
            return out + (self._live.read(n - len(out)) if n > len(out) else b"")
        return self._live.read(n)

    def readinto(self, buffer: Any) -> int:
        data = self.read(len(buffer))
        buffer[: len(data)] = data
        return len(data)


def open_live(src: str | Path, idle_timeout_s: float | None = None,
              stdin: IO[bytes] | None = None) -> tuple[str, LiveInput]:
    """Open a file that may still grow, or stdin, for following (``dsest track --follow``).

    Returns the input's name and its :class:`LiveInput`.
    """
    name = str(src)
    if name == STDIO:
        stream = stdin if stdin is not None else sys.stdin.buffer
        try:
            fd = stream.fileno()
        except (AttributeError, OSError, io.UnsupportedOperation):
            raise ConfigError("--follow needs a real stdin (a pipe or a file)",
                              key="follow") from None
        return "<stdin>", LiveInput(fd, idle_timeout_s)
    path = Path(name)
    if not path.exists():
        raise InputError("no such file", file=name)
    if path.is_dir():
        raise InputError("is a directory", file=name)
    fd = os.open(path, os.O_RDONLY)
    return name, LiveInput(fd, idle_timeout_s, close_fd=True)
