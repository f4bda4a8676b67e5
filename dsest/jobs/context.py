"""The context every job runs in: one immutable object instead of threaded parameters.

A job (``estimate_file``, ``report_dir``, ``run_dir``, …) takes a :class:`JobContext`
that holds what is not the job's own input or configuration: the command line recorded
in provenance, where progress and warnings go, and the streams ``-`` stands for. The
CLI builds one per command (:func:`dsest.cli.common.job_context`); the Python API builds one that
reports nothing; a job that runs stages (``dsest run``) gives each stage its own
progress through :meth:`JobContext.stage`.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, replace
from typing import IO

from dsest.progress import Progress, no_progress

__all__ = ["JobContext", "no_stage_progress"]


def no_stage_progress(stage: str) -> Progress:
    """Progress for every stage that reports nothing."""
    return no_progress


@dataclass(frozen=True)
class JobContext:
    """Where a job's side effects go.

    ``command``: the command line as provenance records it (``dsest estimate …``, or
    ``dsest.api.estimate(…)`` from Python). ``progress``: told how far the job is.
    ``warn``: gets each warning line (None: warnings are dropped). ``stdin`` /
    ``stdout``: the binary streams an input or output of ``-`` means (None: ``-`` is
    refused). ``stage_progress``: the progress of each named stage of a job made of
    stages (``dsest run``: ``ingest``, ``estimate``, ``report``).
    """

    command: str
    progress: Progress = no_progress
    warn: Callable[[str], None] | None = None
    stdin: IO[bytes] | None = None
    stdout: IO[bytes] | None = None
    stage_progress: Callable[[str], Progress] = no_stage_progress

    def warning(self, message: str) -> None:
        """Pass one warning line on (dropped when the context has no ``warn``)."""
        if self.warn is not None:
            self.warn(message)

    def stage(self, name: str) -> JobContext:
        """This context for the stage ``name``: its progress from ``stage_progress``."""
        return replace(self, progress=self.stage_progress(name))
