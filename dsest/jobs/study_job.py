"""The per-file jobs a study runs (:class:`Job`): ``estimate`` (a results partition per
trials file) and ``track`` (a tracks partition), each the job's own function on a whole
file or its per-trial step on a group of a big file's trials."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

from dsest import tableio
from dsest.estimators.schema import RESULT_NAMES
from dsest.estimators.tracks_schema import TRACK_NAMES
from dsest.jobs.context import JobContext
from dsest.jobs.estimate import estimate_file, fit_row_groups
from dsest.jobs.study_tasks import Parts

#: Options that do not change the results (left out of the record).
NOT_OPTIONS = ("jobs",)


@dataclass(frozen=True)
class Job:
    """A per-file job a study runs: ``estimate`` (results) or ``track`` (tracks).

    ``kind``: the output table kind (:data:`dsest.tableio.KIND_FORMATS`);
    ``columns``: its column names, which a partition key must not take.
    """

    name: str
    kind: str
    columns: tuple[str, ...]

    def run(
        self,
        src: str,
        config: Any,
        context: JobContext,
        name: str,
        parts: Parts | None = None,
    ) -> int:
        """The job's own function on one file, its output as an Arrow stream on the
        context's ``stdout``; returns the trial count. ``parts``: the per-trial outcomes of
        the whole file, computed by its group tasks (:meth:`run_part`); the file is then
        read for its schema, provenance and SHA-256 only."""
        fitted = None if parts is None else parts.outcomes
        identity = None if parts is None else parts.identity
        if self.name == "estimate":
            return estimate_file(
                src,
                tableio.STDIO,
                config,
                context,
                record_as=name,
                fitted=fitted,
                identity=identity,
            )
        # start-up time: an estimate batch does not load the tracker (60 ms)
        from dsest.jobs.track import track_file

        return track_file(src, tableio.STDIO, config, context, tracked=fitted, identity=identity)

    def run_part(
        self, src: str, config: Any, name: str, row_groups: range, identity: tableio.FileIdentity
    ) -> tuple[list[Any], tableio.FileIdentity]:
        """The job's per-trial step on the row groups ``row_groups`` of one file (a group
        task) of version ``identity``: the trials' outcomes in file order, and the identity
        of the file read."""
        if self.name == "estimate":
            return fit_row_groups(src, config, row_groups, record_as=name, identity=identity)
        from dsest.jobs.track import track_row_groups  # start-up time, as in run

        return track_row_groups(src, config, row_groups, identity)

    def options(self, config: Any) -> dict[str, Any]:
        """The options that make a partition (the config's record without ``jobs``)."""
        record = config.record(False) if self.name == "track" else config.record()
        return {k: v for k, v in record.items() if k not in NOT_OPTIONS}


def job(name: str) -> Job:
    """The :class:`Job` named ``estimate`` or ``track``."""
    if name == "estimate":
        return Job("estimate", "results", RESULT_NAMES)
    if name == "track":
        return Job("track", "tracks", TRACK_NAMES)
    raise ValueError(f"no study job {name!r}")


__all__ = ["NOT_OPTIONS", "Job", "job"]
