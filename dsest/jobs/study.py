"""``dsest estimate STUDY/ -o RESULTS/`` (and ``dsest track STUDY/ -o TRACKS/``): a
dataset of trials files in, a dataset of results (tracks) out, incrementally, one task
per input file on an engine (:mod:`dsest.engine`), or, for a file of more than
:data:`SAMPLES_PER_TASK` samples, one task per group of its trials (:func:`trial_groups`).

Each input file ``STUDY/REL/NAME.EXT`` gives one results partition
``RESULTS/REL/NAME.parquet``: the very table ``dsest estimate`` (``dsest track``)
writes for that file alone (the same function makes it), with
the file's partition keys (:mod:`dsest.dataset`) as constant columns in front (one
row group per batch of the job's output). A partition is published
atomically (:mod:`dsest.publish`), and it is its own marker: its key-value metadata
holds, besides the usual provenance, the record :data:`PARTITION_KEY` (the input's
relative path and SHA-256, the job and its options, the keys and their types, the
dsest version). So:

* an input whose record matches (same bytes, same options, same keys, same dsest)
  is skipped, unless ``force``; anything else is estimated again and replaces the
  old partition. The check runs here, before any task: only the stale files become
  tasks, so a rerun with nothing to do starts no worker;
* a killed batch leaves complete partitions and stale temporaries only (removed by
  the next run); the rerun skips the complete ones and does the rest;
* a partition never mixes runs: it holds one run's results and says which options
  made them. Partitions in RESULTS whose input is not in this run's study are
  kept, and reported.

A bad input file does not stop the batch: it is reported, keeps its old partition if
it had one (which still says what content it came from), and the batch ends with an
:class:`InputError` once the other files are done.

A big file's groups run the job's per-trial step only (:meth:`Job.run_part`: the same
fits, nothing written, the file not hashed); the process that gathers the outcomes (the
one running the batch) hands them, in trial order, to the job's own function
(:meth:`Job.run`), which hashes the file once and writes the partition as for a file
kept whole: the same bytes but timestamps. The groups and that hash must have read one
version of the file (size, modification time, inode), else the file fails. A file is
up to date, stale, written or failed as a whole, never in part.

The parts: :mod:`~dsest.jobs.study_plan` (the checks and the tasks, before any work),
:mod:`~dsest.jobs.study_records` (the partition record, up to date or not),
:mod:`~dsest.jobs.study_split` (a big file's groups), :mod:`~dsest.jobs.study_worker`
(what a worker runs), :mod:`~dsest.jobs.study_job` (the two jobs) and
:mod:`~dsest.jobs.study_tasks` (the tasks and outcomes); this module runs the batch.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Iterator
from dataclasses import replace
from pathlib import Path
from typing import TYPE_CHECKING

from dsest import publish, tableio
from dsest.engine import EngineSpec, check_engine, open_engine
from dsest.errors import ConfigError, InputError
from dsest.jobs.context import JobContext
from dsest.jobs.estimate import EstimateConfig
from dsest.jobs.study_job import NOT_OPTIONS, Job, job
from dsest.jobs.study_plan import CHECK_THREADS, check_partitions, check_study_output, plan
from dsest.jobs.study_records import (
    PARTITION_KEY,
    PARTITION_VERSION,
    RESULTS_SUFFIX,
    orphans,
    partition_record,
    read_record,
    up_to_date,
)
from dsest.jobs.study_split import AUTO, SAMPLES_PER_TASK, split, trial_groups
from dsest.jobs.study_tasks import (
    GroupOutcome,
    GroupTask,
    PartitionOutcome,
    PartitionTask,
    Parts,
    StudySummary,
)
from dsest.jobs.study_worker import estimate_group, estimate_partition, gather_partition, run_task
from dsest.parallel import ordered_map

if TYPE_CHECKING:  # start-up time: an estimate batch does not load the tracker
    from dsest.jobs.track_config import TrackConfig


def estimate_study(
    source: str | Path,
    dest: str | Path,
    config: EstimateConfig,
    context: JobContext,
    engine: EngineSpec | None = None,
    force: bool = False,
    error: Callable[[str], None] | None = None,
    trials_per_task: int | str | None = AUTO,
) -> StudySummary:
    """Estimate every trials file of a study (folder or glob) into the results folder ``dest``.

    ``engine``: where the tasks run (None: inline on this machine). ``force``:
    estimate every file, even those whose results are up to date.
    The context's ``warn`` gets the estimates' warnings (prefixed with their file), its
    ``progress`` counts the files done; ``error`` gets each bad input file as it fails.
    ``trials_per_task``: ``"auto"`` splits a file of
    more than :data:`SAMPLES_PER_TASK` samples into tasks of about that many samples; a
    number, a file with more trials into tasks of groups of about that many trials
    (:func:`trial_groups`); None: one task per file. The results are the same. Raises
    :class:`ConfigError` for a bad ``dest``, engine or ``trials_per_task`` before any
    work, :class:`InputError` for a study with no files or a bad layout (before any work)
    and, after the batch, when some files failed.
    """
    return run_study(
        "estimate", source, dest, config, context, engine, force, error, trials_per_task
    )


def track_study(
    source: str | Path,
    dest: str | Path,
    config: TrackConfig,
    context: JobContext,
    engine: EngineSpec | None = None,
    force: bool = False,
    error: Callable[[str], None] | None = None,
    trials_per_task: int | str | None = AUTO,
) -> StudySummary:
    """Track every trials file of a study into the tracks folder ``dest`` (``config``: a
    :class:`~dsest.jobs.track.TrackConfig`); otherwise as :func:`estimate_study`."""
    return run_study("track", source, dest, config, context, engine, force, error, trials_per_task)


def run_study(
    job_name: str,
    source: str | Path,
    dest: str | Path,
    config: EstimateConfig | TrackConfig,
    context: JobContext,
    engine: EngineSpec | None = None,
    force: bool = False,
    error: Callable[[str], None] | None = None,
    trials_per_task: int | str | None = AUTO,
) -> StudySummary:
    """The job ``job_name`` (:func:`job`) over every trials file of a study."""
    started = time.perf_counter()
    if (
        trials_per_task != AUTO
        and trials_per_task is not None
        and (isinstance(trials_per_task, str) or trials_per_task < 1)
    ):
        raise ConfigError(
            f"must be 'auto', >= 1 or None (one task per file), got {trials_per_task!r}",
            key="trials_per_task",
        )
    out = check_study_output(dest, source)
    _, tasks = plan(source, out, config, context.command, force, job_name)
    spec = engine or EngineSpec()
    check_engine(spec)
    check_partitions(out, tasks)
    summary = StudySummary(files=len(tasks))
    with publish.FolderLock(out):
        # Temporaries of killed runs, next to any partition (the up-to-date ones too,
        # which no task rewrites): removed before the tasks start.
        if out.is_dir():
            publish.remove_dead_temporaries(out)
        # Which partitions are up to date: footers and hashes read here, on a few threads
        # (hashing releases the GIL), so that only stale files become tasks and a rerun
        # with nothing to do starts no worker (and submits no SLURM job).
        checked = list(ordered_map(up_to_date, tasks, min(CHECK_THREADS, len(tasks))))
        todo = [t for t, trials in zip(tasks, checked, strict=True) if trials is None]
        summary.skipped = len(tasks) - len(todo)
        summary.trials = sum(t for t in checked if t is not None)
        if todo:
            # Big files become groups of trials (their footers read here, on a few
            # threads); the tasks of a file are consecutive, in file order.
            items = [
                item
                for tasks_of in ordered_map(
                    lambda t: split(t, trials_per_task), todo, min(CHECK_THREADS, len(todo))
                )
                for item in tasks_of
            ]
            if spec.kind == "local":  # never more processes than tasks
                spec = replace(spec, jobs=min(spec.jobs, len(items)))
            with open_engine(spec) as runner:
                out.mkdir(exist_ok=True)
                _gather(runner.map(run_task, items), items, summary, context, len(todo), error)
    summary.orphans = orphans(out, {t.output for t in tasks})
    if summary.orphans:
        shown = ", ".join(summary.orphans[:3]) + (", …" if len(summary.orphans) > 3 else "")
        context.warning(
            f"{len(summary.orphans)} results files in {dest} have no input in {source} "
            f"(kept as they are): {shown}"
        )
    summary.seconds = time.perf_counter() - started
    if summary.failed:
        ok = summary.files - len(summary.failed)
        raise InputError(
            f"{len(summary.failed)} of {summary.files} input files failed "
            f"(named above); the other {ok} have results; run again once they "
            "are fixed: only those will be estimated",
            file=str(source),
        )
    return summary


def _gather(
    outcomes: Iterator[PartitionOutcome | GroupOutcome],
    items: list[PartitionTask | GroupTask],
    summary: StudySummary,
    context: JobContext,
    files: int,
    error: Callable[[str], None] | None,
) -> None:
    """Tally the tasks' outcomes in order; a split file's partition is written here once
    its last group is in (its hash started when its first group came in)."""
    groups: list[GroupOutcome] = []
    hashing: tableio.TableSource | None = None
    done = 0
    try:
        for item, outcome in zip(items, outcomes, strict=True):
            if isinstance(item, GroupTask):
                assert isinstance(outcome, GroupOutcome)
                if item.part == 0:
                    hashing = _start_hash(item.task.input)
                groups.append(outcome)
                if item.part < item.parts - 1:
                    continue
                if hashing is not None:
                    _finish_hash(hashing)
                    hashing = None
                task = item.task
                outcome, groups = gather_partition(task, groups), []
            else:
                task = item
            assert isinstance(outcome, PartitionOutcome)
            _tally(summary, task, outcome, context, error)
            done += 1
            context.progress(done, files, "files")
    finally:
        if hashing is not None:
            hashing.close()


def _start_hash(path: str) -> tableio.TableSource | None:
    """Open a split file here, which starts its SHA-256 in a background thread while its
    groups run (None if it cannot be opened: its gathering will say why)."""
    try:
        return tableio.open_source(path)
    except InputError:
        return None


def _finish_hash(source: tableio.TableSource) -> None:
    """Wait for the hash :func:`_start_hash` started (it is then known to the gathering's
    own open of the same file version, which does not hash it again)."""
    try:
        source.sha256()
    except InputError:  # modified meanwhile: the gathering hashes what it reads, and fails
        pass
    finally:
        source.close()


def _tally(
    summary: StudySummary,
    task: PartitionTask,
    outcome: PartitionOutcome,
    context: JobContext,
    error: Callable[[str], None] | None,
) -> None:
    """Count one outcome, and pass on its warnings and error."""
    for message in outcome.warnings:
        context.warning(f"{task.name}: {message}")
    if outcome.error is not None:
        summary.failed.append(outcome.error)
        if error is not None:
            error(outcome.error.one_line())
        return
    summary.estimated += 1
    summary.trials += outcome.trials
    summary.estimate_seconds += outcome.seconds


__all__ = [
    "AUTO",
    "NOT_OPTIONS",
    "PARTITION_KEY",
    "PARTITION_VERSION",
    "RESULTS_SUFFIX",
    "SAMPLES_PER_TASK",
    "GroupOutcome",
    "GroupTask",
    "Job",
    "PartitionOutcome",
    "PartitionTask",
    "Parts",
    "StudySummary",
    "check_partitions",
    "check_study_output",
    "estimate_group",
    "estimate_partition",
    "estimate_study",
    "gather_partition",
    "job",
    "orphans",
    "partition_record",
    "plan",
    "read_record",
    "run_study",
    "run_task",
    "split",
    "track_study",
    "trial_groups",
    "up_to_date",
]
