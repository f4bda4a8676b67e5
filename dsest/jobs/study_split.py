"""A big trials file split into tasks of whole consecutive trials (:func:`trial_groups`,
:func:`split`), from its Parquet footer alone: by samples (:data:`SAMPLES_PER_TASK`, the
default) or by a number of trials per task."""

from __future__ import annotations

import os
from pathlib import Path

import pyarrow as pa
import pyarrow.parquet as pq

from dsest import tableio
from dsest.jobs.study_tasks import GroupTask, PartitionTask

#: By default (``trials_per_task="auto"``) a file of more samples than this is split into
#: groups of whole consecutive trials of about this many samples each, one task per group
#: (:func:`trial_groups`): about 1 s of estimate work and 200 MB of trials, so a task is
#: well above a worker's start-up and a group's overhead (3-6 ms). The paper protocol's
#: file (9.6 M samples) is one task; the network protocol's (51.8 M) six.
SAMPLES_PER_TASK = 10_000_000
#: The default splitting rule: by samples (:data:`SAMPLES_PER_TASK`).
AUTO = "auto"


def trial_groups(path: str | Path, trials_per_task: int | str | None = AUTO) -> list[range] | None:
    """The groups of row groups a file is split into, or None to keep it one task.

    With ``trials_per_task="auto"`` (the default) a file of more than
    :data:`SAMPLES_PER_TASK` samples is split into ``ceil(samples / SAMPLES_PER_TASK)``
    groups, as if ``trials_per_task`` were ``ceil(trials / that)``. With a number,
    a Parquet file is split when its footer shows more than ``trials_per_task`` trials,
    each in whole row groups (the ``trial_id`` statistics of every row group give one
    value, and a trial's row groups are contiguous): into ``ceil(trials /
    trials_per_task)`` groups of consecutive trials, of sizes that differ by one trial
    at most. Anything else (another format, an unreadable footer, a row group of
    several trials or without statistics, ``trials_per_task`` None) is kept whole (its
    task reports what is wrong with it, as ever).
    """
    return _footer_groups(path, trials_per_task)[0]


def _footer_groups(
    path: str | Path, trials_per_task: int | str | None
) -> tuple[list[range] | None, tableio.FileIdentity | None]:
    """:func:`trial_groups` of ``path`` and the version of the file whose footer made them,
    both from one open file (None, None when the file is kept whole or unreadable)."""
    if trials_per_task is None:
        return None, None
    try:
        with open(path, "rb") as fh:
            st = os.fstat(fh.fileno())
            groups = _groups(pq.read_metadata(fh), trials_per_task)
    except (OSError, pa.ArrowException, ValueError):
        return None, None
    return groups, tableio.FileIdentity.of(st)


def _groups(meta: pq.FileMetaData, trials_per_task: int | str) -> list[range] | None:
    """:func:`trial_groups` of a file's footer."""
    if trials_per_task == AUTO and meta.num_rows <= SAMPLES_PER_TASK:
        return None
    ids = tableio.row_group_values(meta, tableio.TRIAL_KEY)  # one trial per row group
    if ids is None:
        return None
    starts = [i for i in range(len(ids)) if i == 0 or ids[i] != ids[i - 1]]
    if len(set(ids)) != len(starts):  # a trial in two places: its task says so
        return None
    trials = len(starts)
    if trials_per_task == AUTO:
        count = min(trials, -(-meta.num_rows // SAMPLES_PER_TASK))
    elif trials <= int(trials_per_task):
        return None
    else:
        count = -(-trials // int(trials_per_task))
    if count < 2:
        return None
    base, extra = divmod(trials, count)
    bounds = [*starts, len(ids)]
    groups = []
    first = 0
    for g in range(count):
        last = first + base + (g < extra)
        groups.append(range(bounds[first], bounds[last]))
        first = last
    return groups


def split(
    task: PartitionTask, trials_per_task: int | str | None
) -> list[PartitionTask | GroupTask]:
    """A stale file's tasks: itself, or one :class:`GroupTask` per group of its trials
    (:func:`trial_groups`)."""
    groups, identity = _footer_groups(task.input, trials_per_task)
    if groups is None or identity is None:
        return [task]
    return [GroupTask(task, rows, i, len(groups), identity) for i, rows in enumerate(groups)]


__all__ = ["AUTO", "SAMPLES_PER_TASK", "split", "trial_groups"]
