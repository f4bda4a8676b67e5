"""What an engine's worker runs for a study (:func:`run_task`): a whole input file into
its partition (:func:`estimate_partition`), or the per-trial step on a group of a big
file's trials (:func:`estimate_group`); and, in the process that gathers them, a split
file's partition written from its groups (:func:`gather_partition`)."""

from __future__ import annotations

import io
import json
import os
import time
from collections.abc import Sequence
from dataclasses import replace

import pyarrow as pa
import pyarrow.ipc as ipc

from dsest import dataset, provenance, tableio
from dsest.errors import DegenerateFitError, InputError
from dsest.jobs.context import JobContext
from dsest.jobs.study_job import job
from dsest.jobs.study_records import PARTITION_KEY, partition_record
from dsest.jobs.study_tasks import GroupOutcome, GroupTask, PartitionOutcome, PartitionTask, Parts


def _bad_input(exc: InputError | DegenerateFitError, task: PartitionTask) -> InputError:
    """A task's bad input as the InputError of its file (named as the study shows it)."""
    if isinstance(exc, InputError):
        return exc.located(file=task.name)
    return InputError(str(exc), file=task.name)


def estimate_partition(task: PartitionTask, parts: Parts | None = None) -> PartitionOutcome:
    """Estimate (track) one input file into its partition: the task of a file kept whole.

    ``parts``: the outcomes of the file's group tasks, gathered (:func:`gather_partition`);
    the partition is then written from them, the same bytes. Bad input comes back as a
    ``failed`` outcome (the batch goes on); anything else raises.
    """
    start = time.perf_counter()
    messages: list[str] = []
    out = io.BytesIO()
    work = job(task.job)
    try:
        context = JobContext(task.command, warn=messages.append, stdout=out)
        count = work.run(task.input, task.config, context, task.name, parts)
    except (InputError, DegenerateFitError) as exc:
        return PartitionOutcome(
            task.relative, "failed", warnings=tuple(messages), error=_bad_input(exc, task)
        )
    reader = ipc.open_stream(out.getvalue())
    batches = list(reader)
    clash = [name for name, _, _ in task.keys if name in reader.schema.names]
    if clash:
        return PartitionOutcome(
            task.relative,
            "failed",
            error=InputError(
                f"the partition key {clash[0]!r} is also a results column; rename that folder "
                "level",
                file=task.name,
            ),
        )
    meta = dict(reader.schema.metadata or {})
    prov = provenance.decode(meta) or {}
    sha = prov["steps"][-1]["inputs"][0]["sha256"]  # of the bytes the estimate read
    meta[PARTITION_KEY] = json.dumps(partition_record(task, sha, count), sort_keys=True).encode()
    fields = [dataset.key_field(name, kind) for name, kind, _ in task.keys]
    values = {name: value for name, _, value in task.keys}
    os.makedirs(os.path.dirname(task.output), exist_ok=True)
    # One row group per batch of the job's output, as the job writes its own file.
    keyed_schema = pa.schema([*fields, *reader.schema]).remove_metadata()
    with tableio.TableSink(task.output, keyed_schema, meta, kind=work.kind) as sink:
        for batch in batches:
            sink.write(dataset.with_keys(pa.Table.from_batches([batch]), fields, values))
    return PartitionOutcome(
        task.relative, "estimated", count, time.perf_counter() - start, tuple(messages)
    )


def estimate_group(group: GroupTask) -> GroupOutcome:
    """Estimate (track) the trials of one group of a big file: the task of a file split
    into groups. Nothing is written; a bad trial comes back as the outcome's ``error``."""
    start = time.perf_counter()
    task = group.task
    try:
        outcomes, identity = job(task.job).run_part(
            task.input, task.config, task.name, group.row_groups, group.identity
        )
    except (InputError, DegenerateFitError) as exc:
        return GroupOutcome(
            group.part, seconds=time.perf_counter() - start, error=_bad_input(exc, task)
        )
    return GroupOutcome(group.part, outcomes, identity, time.perf_counter() - start)


def run_task(item: PartitionTask | GroupTask) -> PartitionOutcome | GroupOutcome:
    """The one function every engine runs: a whole file (:func:`estimate_partition`) or a
    group of a big file's trials (:func:`estimate_group`)."""
    if isinstance(item, GroupTask):
        return estimate_group(item)
    return estimate_partition(item)


def gather_partition(task: PartitionTask, groups: Sequence[GroupOutcome]) -> PartitionOutcome:
    """Write the partition of a file split into groups, from its groups' outcomes (in
    file order), as :func:`estimate_partition` writes a whole file's: the same rows, row
    groups, schema, provenance and record. Runs in the process that gathers the groups;
    the input is hashed here, once. A failed group fails the file (its first error); so
    do groups read from different versions of the file, or a file that is another
    version now than the one the groups read.
    """
    seconds = sum(g.seconds for g in groups)
    failed = next((g for g in groups if g.error is not None), None)
    if failed is not None:
        return PartitionOutcome(task.relative, "failed", seconds=seconds, error=failed.error)
    identities = {g.identity for g in groups}
    if len(identities) != 1 or None in identities:  # (each group checked it already)
        return PartitionOutcome(
            task.relative,
            "failed",
            seconds=seconds,
            error=InputError(
                "the file was modified while dsest was reading it (its groups of trials were "
                "read from different versions of it); run again once whatever writes it has "
                "finished",
                file=task.name,
            ),
        )
    (identity,) = identities
    assert identity is not None
    parts = Parts([o for g in groups for o in g.outcomes], identity)
    outcome = estimate_partition(task, parts)
    return replace(outcome, seconds=outcome.seconds + seconds)


__all__ = ["estimate_group", "estimate_partition", "gather_partition", "run_task"]
