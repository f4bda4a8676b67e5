"""What a dataset holds, for ``dsest info DATASET`` (a folder, searched recursively, or a
glob; see :mod:`dsest.dataset`): its partition keys with their types and values, the
files, trials and rows per kind, and one entry per file. Only each file's schema and
trial ids are read (no samples, no hashing); a file that cannot be read is listed with
its problem. :func:`format_dataset_text` renders it for people, :func:`dataset_json`
for scripts.
"""

from __future__ import annotations

import textwrap
from collections.abc import Sequence
from dataclasses import asdict, dataclass
from typing import Any

import pyarrow as pa

from dsest import dataset
from dsest.errors import InputError
from dsest.jobs.info import KINDS, kind_of
from dsest.jobs.info_format import strict, text_table, value_text
from dsest.tableio import TRIAL_KEY, open_source, row_group_values

__all__ = [
    "SHOWN_VALUES",
    "DatasetFileInfo",
    "DatasetInfo",
    "KeyInfo",
    "KindTotals",
    "dataset_json",
    "describe_dataset",
    "format_dataset_text",
]

#: How many distinct values of a partition key the summary lists.
SHOWN_VALUES = 5


@dataclass(frozen=True)
class KeyInfo:
    """One partition key of a dataset: its type (``int64``, ``float64``, ``string``), its
    number of distinct non-null values, the first :data:`SHOWN_VALUES` of them (sorted) and
    how many files have no value (null)."""

    name: str
    type: str
    distinct: int
    first_values: list[Any]
    nulls: int


@dataclass(frozen=True)
class DatasetFileInfo:
    """One file of a dataset: its path below the root, its kind, trials and rows, or the
    ``problem`` that kept it from being read (then kind is "unreadable", trials and rows
    None)."""

    path: str
    kind: str
    trials: int | None
    rows: int | None
    problem: str | None = None


@dataclass(frozen=True)
class KindTotals:
    """Files of one kind in a dataset, and their trials and rows in total."""

    kind: str
    files: int
    trials: int
    rows: int


@dataclass
class DatasetInfo:
    """What :func:`describe_dataset` found: the dataset as given, its root, its files,
    partition keys, totals per kind and one entry per file (sorted by path)."""

    source: str
    root: str
    files: int
    keys: list[KeyInfo]
    kinds: list[KindTotals]
    entries: list[DatasetFileInfo]

    @property
    def problems(self) -> list[DatasetFileInfo]:
        """The files that could not be read."""
        return [e for e in self.entries if e.problem is not None]


def _file_summary(path: str, relative: str) -> DatasetFileInfo:
    """Kind, trials and rows of one file, read from its schema, its footer (a row group
    per trial: the row-group statistics name the trials) or else its ``trial_id`` column;
    a file that cannot be read gives its problem instead."""
    try:
        # Not hashed: a dataset's listing shows no SHA-256, and hashing would read every
        # byte of every file.
        with open_source(path, hashing=False) as source:
            names = list(source.schema.names)
            kind, _ = kind_of(names)
            meta = source.parquet_metadata
            per_group = (
                row_group_values(meta, TRIAL_KEY)
                if meta is not None and TRIAL_KEY in names
                else None
            )
            if meta is not None and per_group is not None:
                rows, trials = meta.num_rows, len(set(per_group))
            elif "trial_id" in names:
                ids = source.read_all(["trial_id"]).column("trial_id")
                rows, trials = len(ids), len(ids.unique())
            else:
                rows, trials = source.read_all(names[:1]).num_rows if names else 0, None
    except InputError as exc:
        return DatasetFileInfo(relative, "unreadable", None, None, exc.problem)
    except (OSError, pa.ArrowException) as exc:
        return DatasetFileInfo(relative, "unreadable", None, None, str(exc).splitlines()[0])
    return DatasetFileInfo(relative, kind, trials, rows)


def describe_dataset(source: str, exclude: Sequence[str] = ()) -> DatasetInfo:
    """Describe a dataset (a folder, recursively, or a glob; see :mod:`dsest.dataset`).

    Reads each file's schema and its ``trial_id`` column (not its samples). A file
    that cannot be read is an entry with its ``problem``, not an error; a source that
    holds no table file raises :class:`~dsest.errors.InputError`.
    """
    data = dataset.discover(source, exclude=exclude)
    entries = [_file_summary(str(f.path), f.relative.as_posix()) for f in data.files]
    keys = []
    for name, kind in data.keys.items():
        values = [data.values(f)[name] for f in data.files]
        present = sorted({v for v in values if v is not None}, key=lambda v: (str(type(v)), v))
        keys.append(
            KeyInfo(
                name,
                kind,
                len(present),
                present[:SHOWN_VALUES],
                sum(1 for v in values if v is None),
            )
        )
    kinds = []
    for kind in (*KINDS, "unknown"):
        mine = [e for e in entries if e.kind == kind]
        if mine:
            kinds.append(
                KindTotals(
                    kind,
                    len(mine),
                    sum(e.trials or 0 for e in mine),
                    sum(e.rows or 0 for e in mine),
                )
            )
    return DatasetInfo(data.source, str(data.root), len(entries), keys, kinds, entries)


def dataset_json(info: DatasetInfo) -> dict[str, Any]:
    """One dataset of ``dsest info --json`` (the ``datasets`` list): the fields of
    :class:`DatasetInfo` and ``problems``, the count of unreadable files."""
    out: dict[str, Any] = strict(asdict(info))
    out["problems"] = len(info.problems)
    return out


def format_dataset_text(info: DatasetInfo) -> str:
    """A dataset for people: root and files, the partition keys, totals per kind, one
    line per file, and the files that could not be read."""
    lines = [
        f"{info.source}: dataset, {info.files} file{'s' if info.files != 1 else ''} "
        f"under {info.root}"
    ]
    if info.keys:
        lines.append(f"  partition keys  {len(info.keys)}")
        rows = [
            [
                k.name,
                k.type,
                str(k.distinct),
                ", ".join(value_text(v) for v in k.first_values)
                + (", …" if k.distinct > len(k.first_values) else "")
                + (f" (+ null in {k.nulls} file{'s' if k.nulls != 1 else ''})" if k.nulls else ""),
            ]
            for k in info.keys
        ]
        lines += text_table(["name", "type", "values", "first values"], rows, "    ")
    else:
        lines.append("  partition keys  none (no key=value folder levels)")
    lines.append("  kinds")
    lines += text_table(
        ["kind", "files", "trials", "rows"],
        [[k.kind, str(k.files), str(k.trials), str(k.rows)] for k in info.kinds],
        "    ",
    )
    lines.append("  files")
    lines += text_table(
        ["path", "kind", "trials", "rows"],
        [
            [
                e.path,
                e.kind,
                "-" if e.trials is None else str(e.trials),
                "-" if e.rows is None else str(e.rows),
            ]
            for e in info.entries
        ],
        "    ",
    )
    if info.problems:
        lines.append(
            f"  problems  {len(info.problems)} file"
            f"{'s' if len(info.problems) != 1 else ''} could not be read"
        )
        for e in info.problems:
            lines += textwrap.wrap(
                f"{e.path}: {e.problem}",
                100,
                initial_indent="    ",
                subsequent_indent="      ",
                break_on_hyphens=False,
            )
    return "\n".join(lines)
