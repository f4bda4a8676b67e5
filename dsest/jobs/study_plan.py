"""A study planned before any work: its results folder checked (:func:`check_study_output`),
one task per input file (:func:`plan`), and the tasks' results paths checked
(:func:`check_partitions`)."""

from __future__ import annotations

import os
from collections.abc import Sequence
from dataclasses import replace
from pathlib import Path
from typing import Any

from dsest import dataset, publish, tableio
from dsest.errors import ConfigError, InputError
from dsest.jobs.study_job import job
from dsest.jobs.study_records import RESULTS_SUFFIX, read_record
from dsest.jobs.study_tasks import PartitionTask
from dsest.parallel import ordered_map

#: Threads that check which partitions are up to date (reading footers, hashing inputs).
CHECK_THREADS = 4


def check_study_output(dest: str | Path, source: str | Path) -> Path:
    """The results folder, resolved; ConfigError (before any work) for ``-``, a file, a
    missing parent, the study's own folder, a folder inside the study (its results would
    be read as part of it) or one that holds the study (results among the inputs). A
    glob's study folder is its root (:func:`dsest.dataset.glob_root`)."""
    if str(dest) == tableio.STDIO:
        raise ConfigError(
            "the results of a study are a folder; give a folder name, not -", key="output"
        )
    if os.path.exists(dest) and not os.path.isdir(dest):
        raise ConfigError(
            f"{str(dest)!r} is a file; the results of a study are a folder "
            "(one results file per input file)",
            key="output",
        )
    if Path(dest).suffix.lower() in tableio.EXTENSIONS:
        raise ConfigError(
            f"the results of a study are a folder (one results file per input "
            f"file), not one {Path(dest).suffix} file; give a folder name",
            key="output",
        )
    out = publish.check_folder_destination(dest)
    if os.path.isdir(source) and os.path.realpath(source) == str(out):
        raise ConfigError(
            f"{str(dest)!r} is the study folder itself; write the results to another folder",
            key="output",
        )
    text = str(source)
    if os.path.isdir(text):
        root = os.path.realpath(text)
    elif any(c in text for c in "*?["):
        root = os.path.realpath(dataset.glob_root(text))
    else:
        return out  # no such study: its discovery says so
    if str(out) == root or str(out).startswith(root + os.sep):
        raise ConfigError(
            f"{str(dest)!r} is inside the study {text!r}: its results would be "
            "read as part of the study, and the study's files in it skipped; "
            "write the results to a folder outside the study",
            key="output",
        )
    if root.startswith(str(out) + os.sep):
        raise ConfigError(
            f"the study {text!r} is inside {str(dest)!r}: its results would "
            "land among the study's files; write the results to a folder "
            "outside the study",
            key="output",
        )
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

    for problem in ordered_map(taken, tasks, max(1, min(CHECK_THREADS, len(tasks)))):
        if problem is not None:
            raise ConfigError(
                f"{problem} is not a results file of dsest (no partition record "
                f"in its metadata) and this run would write there; nothing was "
                f"written: move it out of {out}, or choose another output "
                "folder",
                key="output",
            )


def plan(
    source: str | Path,
    out: Path,
    config: Any,
    command: str,
    force: bool = False,
    job_name: str = "estimate",
) -> tuple[dataset.Dataset, list[PartitionTask]]:
    """The study's files and one task per file (raises InputError for a bad layout)."""
    study = dataset.discover(source, exclude=[out])
    clash = [k for k in study.keys if k in job(job_name).columns]
    if clash:
        first = next(f for f in study.files if clash[0] in dict(f.raw))
        raise InputError(
            f"the partition key {clash[0]!r} is also a results column; rename that folder level",
            file=str(first.path),
        )
    per_file = replace(config, jobs=1)  # the engine's workers are the parallelism
    tasks: list[PartitionTask] = []
    outputs: dict[str, str] = {}
    for f in study.files:
        relative = f.relative.with_suffix(RESULTS_SUFFIX).as_posix()
        if relative in outputs:
            raise InputError(
                f"{outputs[relative]} and this file would both give the results "
                f"file {relative}; rename one",
                file=str(f.path),
            )
        outputs[relative] = str(f.path)
        values = study.values(f)
        keys = tuple((name, kind, values[name]) for name, kind in study.keys.items())
        tasks.append(
            PartitionTask(
                os.path.abspath(f.path),
                str(f.path),
                f.relative.as_posix(),
                str(out / relative),
                keys,
                per_file,
                command,
                force,
                job_name,
            )
        )
    return study, tasks


__all__ = ["CHECK_THREADS", "check_partitions", "check_study_output", "plan"]
