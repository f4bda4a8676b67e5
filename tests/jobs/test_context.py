"""``dsest.jobs.context.JobContext``: one object for what a job reports and where ``-`` goes;
a job's warnings reach the context's ``warn`` in order, and each stage of ``dsest run`` gets
its own progress."""

from __future__ import annotations

import io

import pyarrow as pa

from dsest import tableio
from dsest.jobs.context import JobContext, no_stage_progress
from dsest.jobs.estimate import EstimateConfig, estimate_file
from dsest.progress import Progress, no_progress
from tests.builders import trial, write_trials


def test_warning_goes_to_warn_or_is_dropped() -> None:
    got: list[str] = []
    JobContext("dsest x", warn=got.append).warning("one")
    JobContext("dsest x").warning("dropped")  # no warn: nothing happens
    assert got == ["one"]


def test_stage_takes_its_progress_from_stage_progress() -> None:
    calls: list[tuple[str, int, int | None, str]] = []

    def stage_progress(name: str) -> Progress:
        return lambda done, total, unit: calls.append((name, done, total, unit))

    context = JobContext("dsest run", warn=print, stage_progress=stage_progress)
    estimate = context.stage("estimate")
    estimate.progress(1, 2, "trials")
    assert calls == [("estimate", 1, 2, "trials")]
    assert estimate.command == "dsest run" and estimate.warn is print
    assert context.progress is no_progress  # the context itself is unchanged (frozen)
    assert no_stage_progress("report") is no_progress


def test_a_job_reads_and_writes_the_contexts_streams(tmp_path) -> None:
    src = write_trials(tmp_path / "t.parquet", [trial(n=200)])
    counted: list[tuple[int, int | None, str]] = []
    out = io.BytesIO()
    context = JobContext(
        "dsest estimate",
        progress=lambda done, total, unit: counted.append((done, total, unit)),
        stdin=io.BytesIO(src.read_bytes()),
        stdout=out,
    )
    assert estimate_file(tableio.STDIO, tableio.STDIO, EstimateConfig(), context) == 1
    assert counted[-1] == (1, 1, "trials")
    results = pa.ipc.open_stream(out.getvalue()).read_all()
    assert results.num_rows == len(EstimateConfig().methods)
