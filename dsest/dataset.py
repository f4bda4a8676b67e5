"""Datasets: many table files under a folder (hive-partitioned) or matched by a glob.

A study is kept as one trials file per session, in folders that name what the
session belongs to, hive style::

    STUDY/site=A/subject=S01/session=3/trials.parquet

:func:`discover` finds the table files (recursively under a folder, or matching a
glob such as ``'STUDY/**/*.parquet'``) and reads the ``key=value`` folder levels
of each file's path below the root as its *partition keys*. Folder levels that
are not ``key=value`` are allowed and ignored; files and folders whose name starts
with ``.`` or ``_`` are skipped (temporaries, ``_SUCCESS``-style markers), as
pyarrow and Spark do.

Each key gets one type over the whole dataset: ``int64`` when every value is an
integer (``session=3``), else ``float64`` when every value is a finite decimal
number (``delay=0.08``), else ``string`` (``subject=S01``). A file whose path does
not name a key that others do has a null there; ``__HIVE_DEFAULT_PARTITION__`` is
a null too (as Hive and pyarrow write it); names and values are URL-decoded.
"""

from __future__ import annotations

import glob
import math
import os
import re
from collections.abc import Iterable, Iterator, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path, PurePosixPath
from urllib.parse import unquote

import pyarrow as pa

from dsest import tableio
from dsest.arrays import repeated
from dsest.errors import InputError

__all__ = [
    "KEY_TYPES",
    "LOCAL_ID",
    "NULL_VALUE",
    "TABLE_SUFFIXES",
    "Dataset",
    "DatasetFile",
    "KeyValue",
    "discover",
    "glob_root",
    "infer_keys",
    "infer_type",
    "is_dataset",
    "key_field",
    "typed_value",
    "value_text",
    "with_keys",
]

#: The file names a dataset is made of: the extensions a trials table can be read from.
TABLE_SUFFIXES: tuple[str, ...] = tuple(
    ext for ext, fmt in tableio.EXTENSIONS.items() if fmt in tableio.KIND_FORMATS["trials"]
)
#: How Hive (and pyarrow) write a null partition value.
NULL_VALUE = "__HIVE_DEFAULT_PARTITION__"
#: The Arrow type of each kind of partition key.
KEY_TYPES: dict[str, pa.DataType] = {
    "int64": pa.int64(),
    "float64": pa.float64(),
    "string": pa.string(),
}
#: Column of a frame read from a dataset that holds each trial's id as its own file writes
#: it (the frame's ``trial_id`` is then qualified with the partition keys:
#: ``subject=S01/session=1/c0``; see :mod:`dsest.jobs.report_data`).
LOCAL_ID = "_trial_id_in_file"
_SKIPPED_PREFIXES = (".", "_")
_INTEGER = re.compile(r"^[+-]?\d+$")
_GLOB_MAGIC = re.compile(r"[*?[]")

KeyValue = int | float | str | None


@dataclass(frozen=True)
class DatasetFile:
    """One table file of a dataset.

    ``path``: the file as found (relative to the working folder when the dataset
    was given so); ``relative``: its path below the dataset's root, with ``/``;
    ``raw``: its partition keys as written in the path (name -> text), in path order.
    """

    path: Path
    relative: PurePosixPath
    raw: tuple[tuple[str, str], ...]


@dataclass(frozen=True)
class Dataset:
    """The files of a dataset, sorted by their relative path, and the types of its keys.

    ``root``: the folder the relative paths and the partition keys start from (the
    folder given, or a glob's leading folders); ``keys``: key name -> one of
    :data:`KEY_TYPES`, in the order the keys first appear (outer levels first).
    """

    source: str
    root: Path
    files: tuple[DatasetFile, ...]
    keys: dict[str, str] = field(default_factory=dict)

    def key_fields(self) -> list[pa.Field]:
        """The Arrow fields of the partition keys (nullable), in key order."""
        return [key_field(name, kind) for name, kind in self.keys.items()]

    def values(self, file: DatasetFile) -> dict[str, KeyValue]:
        """The typed partition keys of ``file`` (every key of the dataset; None where absent)."""
        raw = dict(file.raw)
        return {name: typed_value(raw.get(name), kind) for name, kind in self.keys.items()}


def is_dataset(source: str | Path) -> bool:
    """Whether ``source`` names a dataset (a folder, a path ending in ``/``, or a glob
    pattern that is not a file) rather than one table file or ``-``."""
    text = str(source)
    if text == tableio.STDIO:
        return False
    if os.path.isdir(text) or text.endswith(("/", os.sep)):
        return True
    return not os.path.exists(text) and _GLOB_MAGIC.search(text) is not None


def discover(source: str | Path, exclude: Iterable[str | Path] = ()) -> Dataset:
    """The table files of a folder (recursively) or of a glob pattern, with their keys.

    ``exclude``: folders whose files are left out (a results folder inside the
    study). Raises :class:`InputError` naming ``source`` when it matches no table
    file, and naming the file when its path repeats a key or holds an empty key name.
    """
    text = str(source)
    skip = [os.path.realpath(p) for p in exclude]
    if os.path.isdir(text):
        root = Path(text)
        found = _walk(root)
        looked = f"no table files ({', '.join('*' + s for s in TABLE_SUFFIXES)}) in this folder"
    elif _GLOB_MAGIC.search(text):
        root = glob_root(text)
        found = (Path(p) for p in glob.glob(text, recursive=True) if os.path.isfile(p))
        looked = "no files match this pattern"
    else:
        raise InputError("no such folder", file=text)
    files: list[DatasetFile] = []
    for path in found:
        real = os.path.realpath(path)
        if any(real == s or real.startswith(s + os.sep) for s in skip):
            continue
        relative = PurePosixPath(Path(os.path.relpath(path, root)).as_posix())
        if any(part.startswith(_SKIPPED_PREFIXES) for part in relative.parts):
            continue
        files.append(DatasetFile(path, relative, _partition(relative, str(path))))
    if not files:
        raise InputError(looked, file=text)
    files.sort(key=lambda f: f.relative.as_posix())
    return Dataset(text, root, tuple(files), infer_keys(f.raw for f in files))


def _walk(root: Path) -> Iterator[Path]:
    for folder, dirs, names in os.walk(root):
        dirs[:] = sorted(d for d in dirs if not d.startswith(_SKIPPED_PREFIXES))
        for name in sorted(names):
            if name.lower().endswith(TABLE_SUFFIXES) and not name.startswith(_SKIPPED_PREFIXES):
                yield Path(folder) / name


def glob_root(pattern: str) -> Path:
    """The folders of a glob pattern before its first wildcard (``.`` when there are none)."""
    parts = Path(pattern).parts
    fixed: list[str] = []
    for part in parts[:-1]:
        if _GLOB_MAGIC.search(part):
            break
        fixed.append(part)
    return Path(*fixed) if fixed else Path(".")


def _partition(relative: PurePosixPath, file: str) -> tuple[tuple[str, str], ...]:
    """The ``key=value`` folder levels of a relative path, URL-decoded, in order."""
    keys: list[tuple[str, str]] = []
    for part in relative.parts[:-1]:
        if "=" not in part:
            continue
        name, _, value = part.partition("=")
        name = unquote(name)
        if not name.strip():
            raise InputError(f"the folder level {part!r} has an empty key name", file=file)
        if any(name == k for k, _ in keys):
            raise InputError(f"the partition key {name!r} appears twice in the path", file=file)
        keys.append((name, unquote(value)))
    return tuple(keys)


def infer_keys(raws: Iterable[Sequence[tuple[str, str]]]) -> dict[str, str]:
    """Key name -> type (``int64``, ``float64`` or ``string``) over every file's raw keys."""
    values: dict[str, list[str]] = {}
    for raw in raws:
        for name, value in raw:
            values.setdefault(name, [])
            if value != NULL_VALUE:
                values[name].append(value)
    return {name: infer_type(vals) for name, vals in values.items()}


def infer_type(values: Sequence[str]) -> str:
    """The narrowest of ``int64``, ``float64``, ``string`` that holds every value."""
    if values and all(_INTEGER.match(v) and -(2**63) <= int(v) < 2**63 for v in values):
        return "int64"
    if values and all(_finite_float(v) for v in values):
        return "float64"
    return "string"


def _finite_float(text: str) -> bool:
    try:
        return math.isfinite(float(text))
    except ValueError:
        return False


def value_text(value: KeyValue) -> str:
    """A typed partition value as its folder level writes it (the inverse of
    :func:`typed_value`): None as :data:`NULL_VALUE`, a float by its shortest repr."""
    if value is None:
        return NULL_VALUE
    return repr(value) if isinstance(value, float) else str(value)


def key_field(name: str, kind: str) -> pa.Field:
    """The (nullable) Arrow field of a partition key of type ``kind`` (:data:`KEY_TYPES`)."""
    return pa.field(name, KEY_TYPES[kind], nullable=True)


def typed_value(raw: str | None, kind: str) -> KeyValue:
    """A raw partition value as the key's type (None for a missing or null value)."""
    if raw is None or raw == NULL_VALUE:
        return None
    if kind == "int64":
        return int(raw)
    if kind == "float64":
        return float(raw)
    return raw


def with_keys(
    table: pa.Table, fields: Sequence[pa.Field], values: Mapping[str, KeyValue]
) -> pa.Table:
    """``table`` with one constant column per partition key in front (types from ``fields``)."""
    n = table.num_rows
    columns = [repeated(values[f.name], f.type, n) for f in fields]
    keyed = pa.Table.from_arrays(
        [*columns, *table.columns], schema=pa.schema([*fields, *table.schema])
    )
    return keyed.replace_schema_metadata(table.schema.metadata)
