"""The tasks a study batch sends to its engine's workers and what comes back (all
picklable): a whole input file (:class:`PartitionTask`) or a group of a big file's trials
(:class:`GroupTask`), their outcomes, and the batch's :class:`StudySummary`."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

from dsest import dataset, tableio
from dsest.errors import InputError


@dataclass(frozen=True)
class PartitionTask:
    """One input file to estimate (or track) into one partition (picklable: it goes to
    workers).

    ``input``: the absolute path read; ``name``: the input as shown in messages and
    provenance; ``relative``: its path below the study root; ``output``: the
    absolute path of its results partition; ``keys``: (name, type, value) of each
    partition key.
    """

    input: str
    name: str
    relative: str
    output: str
    keys: tuple[tuple[str, str, dataset.KeyValue], ...]
    config: Any
    command: str
    force: bool = False
    job: str = "estimate"


@dataclass(frozen=True)
class GroupTask:
    """One group of trials of a big input file (picklable: it goes to workers).

    ``row_groups``: the Parquet row groups it reads (whole trials), ``part`` its index
    among the file's ``parts`` groups, in file order; ``identity``: the version of the
    file whose footer made the groups (the group fails on another). Its outcome is
    gathered with the file's other groups into the one partition of ``task``
    (:func:`dsest.jobs.study_worker.gather_partition`).
    """

    task: PartitionTask
    row_groups: range
    part: int
    parts: int
    identity: tableio.FileIdentity


@dataclass(frozen=True)
class GroupOutcome:
    """What a :class:`GroupTask` gives: the per-trial outcomes of its trials in file order
    (the job's :meth:`~dsest.jobs.study_job.Job.run_part`) and the identity of the file
    they were read from, or the error of its first bad trial; ``seconds``: its time in
    the task."""

    part: int
    outcomes: list[Any] = field(default_factory=list)
    identity: tableio.FileIdentity | None = None
    seconds: float = 0.0
    error: InputError | None = None


@dataclass(frozen=True)
class Parts:
    """The gathered outcomes of every trial of a file, and the identity of the file they
    were all read from (what :meth:`~dsest.jobs.study_job.Job.run` takes instead of
    reading the samples)."""

    outcomes: list[Any]
    identity: tableio.FileIdentity


@dataclass(frozen=True)
class PartitionOutcome:
    """What became of one task: ``status`` is ``estimated`` or ``failed``."""

    relative: str
    status: str
    trials: int = 0
    seconds: float = 0.0
    warnings: tuple[str, ...] = ()
    error: InputError | None = None


@dataclass
class StudySummary:
    """The outcome of a batch: counts of input files, trials, and the failures."""

    files: int = 0
    estimated: int = 0
    skipped: int = 0
    trials: int = 0
    failed: list[InputError] = field(default_factory=list)
    #: results partitions in the output with no input in this study (kept as they are)
    orphans: list[str] = field(default_factory=list)
    #: wall time of the whole batch, and task time summed over the estimated files, in s
    seconds: float = 0.0
    estimate_seconds: float = 0.0


__all__ = [
    "GroupOutcome",
    "GroupTask",
    "PartitionOutcome",
    "PartitionTask",
    "Parts",
    "StudySummary",
]
