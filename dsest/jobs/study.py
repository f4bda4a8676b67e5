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
"""

from __future__ import annotations

import io
import json
import os
import time
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass, field, replace
from pathlib import Path, PurePosixPath
from typing import IO, Any

import pyarrow as pa
import pyarrow.ipc as ipc
import pyarrow.parquet as pq

import dsest
from dsest import dataset, provenance, publish, tableio
from dsest.engine import EngineSpec, check_engine, open_engine
from dsest.errors import ConfigError, DegenerateFitError, InputError
from dsest.estimators.schema import RESULT_NAMES
from dsest.jobs.estimate import EstimateConfig, estimate_file
from dsest.parallel import ordered_map
from dsest.progress import Progress, no_progress

#: Key of the partition record in a results partition's Parquet key-value metadata.
PARTITION_KEY = b"dsest_partition"
PARTITION_VERSION = 1
RESULTS_SUFFIX = ".parquet"
#: Options that do not change the results (left out of the record).
NOT_OPTIONS = ("jobs",)
#: Threads that check which partitions are up to date (reading footers, hashing inputs).
_CHECK_THREADS = 4
#: By default (``trials_per_task="auto"``) a file of more samples than this is split into
#: groups of whole consecutive trials of about this many samples each, one task per group
#: (:func:`trial_groups`): about 1 s of estimate work and 200 MB of trials, so a task is
#: well above a worker's start-up and a group's overhead (3-6 ms). The paper protocol's
#: file (9.6 M samples) is one task; the network protocol's (51.8 M) six.
SAMPLES_PER_TASK = 10_000_000
#: The default splitting rule: by samples (:data:`SAMPLES_PER_TASK`).
AUTO = "auto"


@dataclass(frozen=True)
class Job:
    """A per-file job a study runs: ``estimate`` (results) or ``track`` (tracks).

    ``kind``: the output table kind (:data:`dsest.tableio.KIND_FORMATS`);
    ``columns``: its column names, which a partition key must not take.
    """

    name: str
    kind: str
    columns: tuple[str, ...]

    def run(self, src: str, config: Any, command: str, warn: Callable[[str], None],
            stdout: IO[bytes], name: str, parts: Parts | None = None) -> int:
        """The job's own function on one file, its output as an Arrow stream on ``stdout``;
        returns the trial count. ``parts``: the per-trial outcomes of the whole file,
        computed by its group tasks (:meth:`run_part`); the file is then read for its
        schema, provenance and SHA-256 only."""
        fitted = None if parts is None else parts.outcomes
        identity = None if parts is None else parts.identity
        if self.name == "estimate":
            return estimate_file(src, tableio.STDIO, config, command, warn=warn,
                                 stdout=stdout, record_as=name, fitted=fitted,
                                 identity=identity)
        from dsest.jobs.track import track_file

        return track_file(src, tableio.STDIO, config, command, warn=warn, stdout=stdout,
                          tracked=fitted, identity=identity)

    def run_part(self, src: str, config: Any, name: str, row_groups: range,
                 identity: tableio.FileIdentity) -> tuple[list[Any], tableio.FileIdentity]:
        """The job's per-trial step on the row groups ``row_groups`` of one file (a group
        task) of version ``identity``: the trials' outcomes in file order, and the identity
        of the file read."""
        if self.name == "estimate":
            from dsest.jobs.estimate import fit_row_groups

            return fit_row_groups(src, config, row_groups, record_as=name, identity=identity)
        from dsest.jobs.track import track_row_groups

        return track_row_groups(src, config, row_groups, identity)

    def options(self, config: Any) -> dict[str, Any]:
        """The options that make a partition (the config's record without ``jobs``)."""
        record = config.record(False) if self.name == "track" else config.record()
        return {k: v for k, v in record.items() if k not in NOT_OPTIONS}


def _track_names() -> tuple[str, ...]:
    from dsest.estimators.tracks_schema import TRACK_NAMES

    return TRACK_NAMES


def job(name: str) -> Job:
    """The :class:`Job` named ``estimate`` or ``track``."""
    if name == "estimate":
        return Job("estimate", "results", RESULT_NAMES)
    if name == "track":
        return Job("track", "tracks", _track_names())
    raise ValueError(f"no study job {name!r}")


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
    (:func:`gather_partition`).
    """

    task: PartitionTask
    row_groups: range
    part: int
    parts: int
    identity: tableio.FileIdentity


@dataclass(frozen=True)
class GroupOutcome:
    """What a :class:`GroupTask` gives: the per-trial outcomes of its trials in file order
    (the job's :meth:`Job.run_part`) and the identity of the file they were read from,
    or the error of its first bad trial; ``seconds``: its time in the task."""

    part: int
    outcomes: list[Any] = field(default_factory=list)
    identity: tableio.FileIdentity | None = None
    seconds: float = 0.0
    error: InputError | None = None


@dataclass(frozen=True)
class Parts:
    """The gathered outcomes of every trial of a file, and the identity of the file they
    were all read from (what :meth:`Job.run` takes instead of reading the samples)."""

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


def partition_record(task: PartitionTask, sha256: str, trials: int) -> dict[str, Any]:
    """The record stored in a results partition: what it was made from and how."""
    return {"version": PARTITION_VERSION, "dsest_version": dsest.__version__,
            "input": {"path": task.relative, "sha256": sha256}, "job": task.job,
            "options": job(task.job).options(task.config),
            "keys": [list(k) for k in task.keys], "trials": trials}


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
    return all(record.get(k) == expected[k] for k in ("version", "dsest_version", "job",
                                                      "options", "keys")) and \
        record.get("input", {}).get("path") == task.relative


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
        count = work.run(task.input, task.config, task.command, messages.append, out,
                         task.name, parts)
    except (InputError, DegenerateFitError) as exc:
        return PartitionOutcome(task.relative, "failed", warnings=tuple(messages),
                                error=_bad_input(exc, task))
    reader = ipc.open_stream(out.getvalue())
    batches = list(reader)
    clash = [name for name, _, _ in task.keys if name in reader.schema.names]
    if clash:
        return PartitionOutcome(task.relative, "failed", error=InputError(
            f"the partition key {clash[0]!r} is also a results column; rename that folder "
            "level", file=task.name))
    meta = dict(reader.schema.metadata or {})
    prov = provenance.decode(meta) or {}
    sha = prov["steps"][-1]["inputs"][0]["sha256"]  # of the bytes the estimate read
    meta[PARTITION_KEY] = json.dumps(partition_record(task, sha, count),
                                     sort_keys=True).encode()
    fields = [dataset.key_field(name, kind) for name, kind, _ in task.keys]
    values = {name: value for name, _, value in task.keys}
    os.makedirs(os.path.dirname(task.output), exist_ok=True)
    # One row group per batch of the job's output, as the job writes its own file.
    keyed_schema = pa.schema([*fields, *reader.schema]).remove_metadata()
    with tableio.TableSink(task.output, keyed_schema, meta, kind=work.kind) as sink:
        for batch in batches:
            sink.write(dataset.with_keys(pa.Table.from_batches([batch]), fields, values))
    return PartitionOutcome(task.relative, "estimated", count, time.perf_counter() - start,
                            tuple(messages))


def estimate_group(group: GroupTask) -> GroupOutcome:
    """Estimate (track) the trials of one group of a big file: the task of a file split
    into groups. Nothing is written; a bad trial comes back as the outcome's ``error``."""
    start = time.perf_counter()
    task = group.task
    try:
        outcomes, identity = job(task.job).run_part(task.input, task.config, task.name,
                                                    group.row_groups, group.identity)
    except (InputError, DegenerateFitError) as exc:
        return GroupOutcome(group.part, seconds=time.perf_counter() - start,
                            error=_bad_input(exc, task))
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
        return PartitionOutcome(task.relative, "failed", seconds=seconds, error=InputError(
            "the file was modified while dsest was reading it (its groups of trials were "
            "read from different versions of it); run again once whatever writes it has "
            "finished", file=task.name))
    (identity,) = identities
    assert identity is not None
    parts = Parts([o for g in groups for o in g.outcomes], identity)
    outcome = estimate_partition(task, parts)
    return replace(outcome, seconds=outcome.seconds + seconds)


def trial_groups(path: str | Path, trials_per_task: int | str | None = AUTO
                 ) -> list[range] | None:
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


def _footer_groups(path: str | Path, trials_per_task: int | str | None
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


def split(task: PartitionTask, trials_per_task: int | str | None
          ) -> list[PartitionTask | GroupTask]:
    """A stale file's tasks: itself, or one :class:`GroupTask` per group of its trials
    (:func:`trial_groups`)."""
    groups, identity = _footer_groups(task.input, trials_per_task)
    if groups is None or identity is None:
        return [task]
    return [GroupTask(task, rows, i, len(groups), identity) for i, rows in enumerate(groups)]


def check_study_output(dest: str | Path, source: str | Path) -> Path:
    """The results folder, resolved; ConfigError (before any work) for ``-``, a file, a
    missing parent, the study's own folder, a folder inside the study (its results would
    be read as part of it) or one that holds the study (results among the inputs). A
    glob's study folder is its root (:func:`dsest.dataset.glob_root`)."""
    if str(dest) == tableio.STDIO:
        raise ConfigError("the results of a study are a folder; give a folder name, not -",
                          key="output")
    if os.path.exists(dest) and not os.path.isdir(dest):
        raise ConfigError(f"{str(dest)!r} is a file; the results of a study are a folder "
                          "(one results file per input file)", key="output")
    if Path(dest).suffix.lower() in tableio.EXTENSIONS:
        raise ConfigError(f"the results of a study are a folder (one results file per input "
                          f"file), not one {Path(dest).suffix} file; give a folder name",
                          key="output")
    out = publish.check_folder_destination(dest)
    if os.path.isdir(source) and os.path.realpath(source) == str(out):
        raise ConfigError(f"{str(dest)!r} is the study folder itself; write the results to "
                          "another folder", key="output")
    text = str(source)
    if os.path.isdir(text):
        root = os.path.realpath(text)
    elif any(c in text for c in "*?["):
        root = os.path.realpath(dataset.glob_root(text))
    else:
        return out  # no such study: its discovery says so
    if str(out) == root or str(out).startswith(root + os.sep):
        raise ConfigError(f"{str(dest)!r} is inside the study {text!r}: its results would be "
                          "read as part of the study, and the study's files in it skipped; "
                          "write the results to a folder outside the study", key="output")
    if root.startswith(str(out) + os.sep):
        raise ConfigError(f"the study {text!r} is inside {str(dest)!r}: its results would "
                          "land among the study's files; write the results to a folder "
                          "outside the study", key="output")
    return out


def check_partitions(out: Path, tasks: Sequence[PartitionTask]) -> None:
    """Refuse (ConfigError naming the path, before any work) a task whose results path is
    taken by something that is not a dsest partition (a file without the partition record
    in its metadata, a folder) or lies below a file: dsest never replaces it."""
    def taken(task: PartitionTask) -> str | None:
        path = Path(task.output)
        for parent in reversed(path.relative_to(out).parents[:-1]):
            if os.path.lexists(out / parent) and not (out / parent).is_dir():
                return str(out / parent)
        if os.path.lexists(path) and (not path.is_file() or read_record(path) is None):
            return str(path)
        return None

    for problem in ordered_map(taken, tasks, max(1, min(_CHECK_THREADS, len(tasks)))):
        if problem is not None:
            raise ConfigError(f"{problem} is not a results file of dsest (no partition record "
                              f"in its metadata) and this run would write there; nothing was "
                              f"written: move it out of {out}, or choose another output "
                              "folder", key="output")


def plan(source: str | Path, out: Path, config: Any, command: str,
         force: bool = False, job_name: str = "estimate",
         ) -> tuple[dataset.Dataset, list[PartitionTask]]:
    """The study's files and one task per file (raises InputError for a bad layout)."""
    study = dataset.discover(source, exclude=[out])
    clash = [k for k in study.keys if k in job(job_name).columns]
    if clash:
        first = next(f for f in study.files if clash[0] in dict(f.raw))
        raise InputError(f"the partition key {clash[0]!r} is also a results column; rename "
                         "that folder level", file=str(first.path))
    per_file = replace(config, jobs=1)  # the engine's workers are the parallelism
    tasks: list[PartitionTask] = []
    outputs: dict[str, str] = {}
    for f in study.files:
        relative = f.relative.with_suffix(RESULTS_SUFFIX).as_posix()
        if relative in outputs:
            raise InputError(f"{outputs[relative]} and this file would both give the results "
                             f"file {relative}; rename one", file=str(f.path))
        outputs[relative] = str(f.path)
        values = study.values(f)
        keys = tuple((name, kind, values[name]) for name, kind in study.keys.items())
        tasks.append(PartitionTask(os.path.abspath(f.path), str(f.path), f.relative.as_posix(),
                                   str(out / relative), keys, per_file, command, force,
                                   job_name))
    return study, tasks


def estimate_study(
    source: str | Path,
    dest: str | Path,
    config: EstimateConfig,
    command: str,
    engine: EngineSpec | None = None,
    force: bool = False,
    progress: Progress = no_progress,
    warn: Callable[[str], None] | None = None,
    error: Callable[[str], None] | None = None,
    trials_per_task: int | str | None = AUTO,
) -> StudySummary:
    """Estimate every trials file of a study (folder or glob) into the results folder ``dest``.

    ``engine``: where the tasks run (None: inline on this machine). ``force``:
    estimate every file, even those whose results are up to date.
    ``warn`` gets the estimates' warnings (prefixed with their file), ``error``
    each bad input file as it fails. ``trials_per_task``: ``"auto"`` splits a file of
    more than :data:`SAMPLES_PER_TASK` samples into tasks of about that many samples; a
    number, a file with more trials into tasks of groups of about that many trials
    (:func:`trial_groups`); None: one task per file. The results are the same. Raises
    :class:`ConfigError` for a bad ``dest``, engine or ``trials_per_task`` before any
    work, :class:`InputError` for a study with no files or a bad layout (before any work)
    and, after the batch, when some files failed.
    """
    return run_study("estimate", source, dest, config, command, engine, force, progress,
                     warn, error, trials_per_task)


def track_study(
    source: str | Path,
    dest: str | Path,
    config: Any,
    command: str,
    engine: EngineSpec | None = None,
    force: bool = False,
    progress: Progress = no_progress,
    warn: Callable[[str], None] | None = None,
    error: Callable[[str], None] | None = None,
    trials_per_task: int | str | None = AUTO,
) -> StudySummary:
    """Track every trials file of a study into the tracks folder ``dest`` (``config``: a
    :class:`~dsest.jobs.track.TrackConfig`); otherwise as :func:`estimate_study`."""
    return run_study("track", source, dest, config, command, engine, force, progress,
                     warn, error, trials_per_task)


def run_study(job_name: str, source: str | Path, dest: str | Path, config: Any,
              command: str, engine: EngineSpec | None = None, force: bool = False,
              progress: Progress = no_progress, warn: Callable[[str], None] | None = None,
              error: Callable[[str], None] | None = None,
              trials_per_task: int | str | None = AUTO) -> StudySummary:
    """The job ``job_name`` (:func:`job`) over every trials file of a study."""
    started = time.perf_counter()
    if trials_per_task != AUTO and trials_per_task is not None and (
            isinstance(trials_per_task, str) or trials_per_task < 1):
        raise ConfigError(f"must be 'auto', >= 1 or None (one task per file), got "
                          f"{trials_per_task!r}", key="trials_per_task")
    out = check_study_output(dest, source)
    _, tasks = plan(source, out, config, command, force, job_name)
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
        checked = list(ordered_map(up_to_date, tasks, min(_CHECK_THREADS, len(tasks))))
        todo = [t for t, trials in zip(tasks, checked, strict=True) if trials is None]
        summary.skipped = len(tasks) - len(todo)
        summary.trials = sum(t for t in checked if t is not None)
        if todo:
            # Big files become groups of trials (their footers read here, on a few
            # threads); the tasks of a file are consecutive, in file order.
            items = [item for tasks_of in ordered_map(lambda t: split(t, trials_per_task),
                                                      todo, min(_CHECK_THREADS, len(todo)))
                     for item in tasks_of]
            if spec.kind == "local":  # never more processes than tasks
                spec = replace(spec, jobs=min(spec.jobs, len(items)))
            with open_engine(spec) as runner:
                out.mkdir(exist_ok=True)
                _gather(runner.map(run_task, items), items, summary, progress, len(todo),
                        warn, error)
    summary.orphans = orphans(out, {t.output for t in tasks})
    if warn is not None and summary.orphans:
        shown = ", ".join(summary.orphans[:3]) + (", …" if len(summary.orphans) > 3 else "")
        warn(f"{len(summary.orphans)} results files in {dest} have no input in {source} "
             f"(kept as they are): {shown}")
    summary.seconds = time.perf_counter() - started
    if summary.failed:
        ok = summary.files - len(summary.failed)
        raise InputError(f"{len(summary.failed)} of {summary.files} input files failed "
                         f"(named above); the other {ok} have results; run again once they "
                         "are fixed: only those will be estimated", file=str(source))
    return summary


def _gather(outcomes: Iterator[PartitionOutcome | GroupOutcome],
            items: list[PartitionTask | GroupTask], summary: StudySummary,
            progress: Progress, files: int, warn: Callable[[str], None] | None,
            error: Callable[[str], None] | None) -> None:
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
            _tally(summary, task, outcome, warn, error)
            done += 1
            progress(done, files, "files")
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


def _tally(summary: StudySummary, task: PartitionTask, outcome: PartitionOutcome,
           warn: Callable[[str], None] | None, error: Callable[[str], None] | None) -> None:
    """Count one outcome, and pass on its warnings and error."""
    if warn is not None:
        for message in outcome.warnings:
            warn(f"{task.name}: {message}")
    if outcome.error is not None:
        summary.failed.append(outcome.error)
        if error is not None:
            error(outcome.error.one_line())
        return
    summary.estimated += 1
    summary.trials += outcome.trials
    summary.estimate_seconds += outcome.seconds


def orphans(out: Path, expected: set[str]) -> list[str]:
    """Results partitions (files with a partition record) under ``out`` that no task wrote."""
    found = []
    for folder, dirs, names in os.walk(out):
        dirs[:] = sorted(d for d in dirs if not d.startswith((".", "_")))
        for name in sorted(names):
            path = os.path.join(folder, name)
            if (name.endswith(RESULTS_SUFFIX) and not name.startswith((".", "_"))
                    and path not in expected and read_record(path) is not None):
                found.append(PurePosixPath(Path(os.path.relpath(path, out)).as_posix())
                             .as_posix())
    return found
