"""The record a results (tracks) partition carries in its Parquet key-value metadata
(:data:`PARTITION_KEY`: what it was made from and how), whether a partition is up to date
with its input, and the partitions no input of the study made (:func:`orphans`)."""

from __future__ import annotations

import json
import os
from pathlib import Path, PurePosixPath
from typing import Any

import pyarrow.parquet as pq

import dsest
from dsest import provenance
from dsest.jobs.study_job import job
from dsest.jobs.study_tasks import PartitionTask

#: Key of the partition record in a results partition's Parquet key-value metadata.
PARTITION_KEY = b"dsest_partition"
PARTITION_VERSION = 1
RESULTS_SUFFIX = ".parquet"


def partition_record(task: PartitionTask, sha256: str, trials: int) -> dict[str, Any]:
    """The record stored in a results partition: what it was made from and how."""
    return {
        "version": PARTITION_VERSION,
        "dsest_version": dsest.__version__,
        "input": {"path": task.relative, "sha256": sha256},
        "job": task.job,
        "options": job(task.job).options(task.config),
        "keys": [list(k) for k in task.keys],
        "trials": trials,
    }


def read_record(path: str | Path) -> dict[str, Any] | None:
    """The partition record of a results file, or None (no file, not Parquet, no record)."""
    try:
        meta = pq.read_metadata(path).metadata or {}
        value = json.loads(meta[PARTITION_KEY])
    except (OSError, KeyError, ValueError, UnicodeDecodeError):
        return None
    return value if isinstance(value, dict) else None


def _same(record: dict[str, Any], task: PartitionTask) -> bool:
    """Whether a record matches a task in everything but the input's bytes."""
    # Through JSON, so that tuples and lists (and float spellings) compare alike.
    expected = json.loads(json.dumps(partition_record(task, "", 0)))
    return (
        all(
            record.get(k) == expected[k]
            for k in ("version", "dsest_version", "job", "options", "keys")
        )
        and record.get("input", {}).get("path") == task.relative
    )


def up_to_date(task: PartitionTask) -> int | None:
    """The trial count of the task's results partition if it is up to date, else None.

    Up to date: its record names the same input path, options, keys (and types) and
    dsest version, and the SHA-256 of the input's bytes now. The hash is computed
    only when everything else matches. An unreadable input is not up to date (its
    task will say what is wrong with it).
    """
    if task.force:
        return None
    record = read_record(task.output)
    if record is None or not _same(record, task):
        return None
    try:
        sha = provenance.sha256_file(task.input)
    except OSError:
        return None
    return int(record.get("trials", 0)) if record["input"].get("sha256") == sha else None


def orphans(out: Path, expected: set[str]) -> list[str]:
    """Results partitions (files with a partition record) under ``out`` that no task wrote."""
    found = []
    for folder, dirs, names in os.walk(out):
        dirs[:] = sorted(d for d in dirs if not d.startswith((".", "_")))
        for name in sorted(names):
            path = os.path.join(folder, name)
            if (
                name.endswith(RESULTS_SUFFIX)
                and not name.startswith((".", "_"))
                and path not in expected
                and read_record(path) is not None
            ):
                found.append(PurePosixPath(Path(os.path.relpath(path, out)).as_posix()).as_posix())
    return found


__all__ = [
    "PARTITION_KEY",
    "PARTITION_VERSION",
    "RESULTS_SUFFIX",
    "orphans",
    "partition_record",
    "read_record",
    "up_to_date",
]
