"""``dsest sweep GRID.toml -o SWEEP/``: a simulation study over simulator keys, on an engine,
incremental (docs/sweeps.md).

A grid file names the simulator keys to vary: ``[base]`` is a simulator configuration
(the keys of docs/simulator.md, over the built-in H-MAN preset), ``[grid]`` maps keys to
lists of levels (their Cartesian product), ``[[linked]]`` tables vary several keys
together (element by element), ``[sample]`` draws ``n`` random points from ranges with
its own seed; ``[estimate]`` sets the estimators. Every configuration is the base with
one level of each factor.

Each configuration is simulated in memory, every trial fitted by the trial step of
``dsest estimate`` and the fits reduced per condition x method: a few rows per
configuration. Configurations go to the engine (:mod:`dsest.engine`) in chunks, one task
per chunk; each task publishes its rows as one Parquet part,
``SWEEP/parts/part-HASH.parquet``, atomically (:mod:`dsest.publish`). A part's metadata
lists the hashes of its configurations (the resolved simulator configuration, the
estimator options and the dsest version), so a rerun, or a run after a kill, only
computes the configurations that no part holds; ``force`` removes the parts of this
sweep's configurations first. At the end the results table, the summary tables and the
figures are written from the parts (:func:`finish`).

The rooms: :mod:`~dsest.jobs.sweep_grid` reads the grid file,
:mod:`~dsest.jobs.sweep_spec` is the parsed sweep and its configurations' values,
:mod:`~dsest.jobs.sweep_costs` the cost model and the size guards,
:mod:`~dsest.jobs.sweep_parts` the configurations, the engine tasks and the parts,
:mod:`~dsest.jobs.sweep_results` the results table and summary.md; this module runs the
job and writes its folder. Their public names are importable from here too.
"""

from __future__ import annotations

import json
import os
import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field, replace
from pathlib import Path

import polars as pl

from dsest import provenance, publish, tableio
from dsest.engine import EngineSpec, check_engine, open_engine
from dsest.errors import ConfigError
from dsest.jobs.context import JobContext
from dsest.jobs.defaults import DEFAULT_SWEEP_DPI
from dsest.jobs.sweep_costs import check_count, check_resources, estimated_seconds
from dsest.jobs.sweep_grid import load_grid, parse_grid
from dsest.jobs.sweep_parts import (
    PARTS,
    ChunkTask,
    Configuration,
    auto_chunk,
    config_hash,
    configurations,
    evaluate,
    existing_parts,
    held_configurations,
    part_name,
    run_chunk,
)
from dsest.jobs.sweep_results import (
    RESULTS,
    SUMMARY_CSV,
    SUMMARY_MD,
    failure_reason,
    results_frame,
    summary_markdown,
    summary_rows,
)
from dsest.jobs.sweep_spec import Factor, SweepSpec, resolved_base
from dsest.reports.figures_sweep import FIGURE_GLOB, figure_name, sweep_figure
from dsest.stats.sweep_summary import marginal_summary


@dataclass
class SweepSummary:
    """The outcome of a sweep: configuration counts, failures, the files written."""

    configurations: int = 0
    computed: int = 0
    skipped: int = 0
    failed: int = 0
    tasks: int = 0
    chunk: int = 0
    trials: int = 0
    seconds: float = 0.0
    task_seconds: float = 0.0
    files: list[str] = field(default_factory=list)
    #: the first failures' messages (configuration index: message)
    failures: list[str] = field(default_factory=list)


# -- the sweep folder ------------------------------------------------------------------------


def check_sweep_output(dest: str | Path) -> Path:
    """The sweep folder, resolved; ConfigError before any work for ``-``, a file, a
    missing parent or a table-file name."""
    if str(dest) == tableio.STDIO:
        raise ConfigError("a sweep is a folder; give a folder name, not -", key="output")
    if Path(dest).suffix.lower() in tableio.EXTENSIONS:
        raise ConfigError(
            f"a sweep is a folder (parts, results, summary, figures), not one "
            f"{Path(dest).suffix} file; give a folder name",
            key="output",
        )
    out = publish.check_folder_destination(dest, sweep_writes())
    if os.path.lexists(out / PARTS) and not (out / PARTS).is_dir():
        raise ConfigError(
            f"{out / PARTS} is not a folder, where a sweep keeps its parts; "
            f"move it out of {out}, or choose another output folder",
            key="output",
        )
    return out


def sweep_writes() -> publish.Layout:
    """Where a sweep writes in its folder, besides its parts: the results, the summaries
    and the figures (a file there that dsest did not write is refused, any other kept)."""
    return publish.Layout(
        files=frozenset({RESULTS, SUMMARY_CSV, SUMMARY_MD}), patterns=(FIGURE_GLOB,)
    )


def sweep(
    spec: SweepSpec,
    dest: str | Path,
    context: JobContext,
    engine: EngineSpec | None = None,
    *,
    chunk: int | None = None,
    force: bool = False,
    dpi: int = DEFAULT_SWEEP_DPI,
    grid_record: Mapping[str, str] | None = None,
) -> SweepSummary:
    """Run the sweep ``spec`` into the folder ``dest``; returns what it did.

    ``engine``: where the tasks run (None: inline). ``chunk``: configurations per task
    (None: :func:`auto_chunk`). ``force``: compute every configuration again.
    ``grid_record``: the grid file's provenance record (path, SHA-256). The context's
    ``progress`` is told the configurations done; its ``warn`` gets one line per failed
    configuration (the first few) and a count. Raises :class:`ConfigError` before any
    work, and before anything is created, for a bad ``dest`` or chunk, a sweep that would
    not fit in the memory or the time (:func:`check_resources`), or an engine that cannot start (a
    ``dask://`` address that is not a dask scheduler: :func:`dsest.engine.check_engine`).
    """
    started = time.perf_counter()
    out = check_sweep_output(dest)
    if chunk is not None and chunk < 1:
        raise ConfigError(f"must be >= 1, got {chunk}", key="chunk")
    spec_engine = engine or EngineSpec()
    check_resources(spec, spec_engine, done=0 if force else held_configurations(out / PARTS))
    check_engine(spec_engine)
    configs = configurations(spec)
    summary = SweepSummary(configurations=len(configs))
    parts_dir = out / PARTS
    # The parts land in the sweep folder itself as they are computed (a killed sweep
    # resumes from them); the results, summaries and figures are built in a staging
    # folder and swapped in together with the parts (hard links), so an interrupted
    # finish never leaves new results beside an old summary. The swap holds the lock.
    out.mkdir(exist_ok=True)
    with publish.staged_folder(out, sweep_writes()) as staging:
        parts = existing_parts(parts_dir)
        wanted = {c.digest for c in configs}
        if force:
            for path, digests in list(parts.items()):
                if wanted.intersection(digests):
                    path.unlink()
                    del parts[path]
        done = {d for digests in parts.values() for d in digests}
        todo = [c for c in configs if c.digest not in done]
        summary.skipped = len(configs) - len(todo)
        workers = spec_engine.jobs if spec_engine.kind == "local" else 1
        size = chunk or auto_chunk(todo, spec.estimate, workers)
        summary.chunk = size
        tasks = [
            ChunkTask(
                str(parts_dir / part_name([c.digest for c in todo[i : i + size]])),
                tuple(todo[i : i + size]),
                spec.estimate,
            )
            for i in range(0, len(todo), size)
        ]
        summary.tasks = len(tasks)
        if tasks:
            run_spec = spec_engine
            if run_spec.kind == "local":  # never more processes than tasks
                run_spec = replace(run_spec, jobs=min(run_spec.jobs, len(tasks)))
            context.progress(0, len(todo), "configurations")
            count = 0
            with open_engine(run_spec) as runner:
                parts_dir.mkdir(parents=True, exist_ok=True)  # once the engine is up
                for outcome in runner.map(run_chunk, tasks):
                    count += outcome.configurations
                    summary.computed += outcome.configurations
                    summary.trials += outcome.trials
                    summary.task_seconds += outcome.seconds
                    context.progress(count, len(todo), "configurations")
        summary.files = finish(
            spec,
            configs,
            staging,
            context,
            parts_dir=parts_dir,
            dpi=dpi,
            grid_record=grid_record,
            summary=summary,
        )
    summary.seconds = time.perf_counter() - started
    return summary


def finish(
    spec: SweepSpec,
    configs: Sequence[Configuration],
    out: Path,
    context: JobContext,
    *,
    parts_dir: Path | None = None,
    dpi: int = DEFAULT_SWEEP_DPI,
    grid_record: Mapping[str, str] | None = None,
    summary: SweepSummary | None = None,
) -> list[str]:
    """Write the sweep's results table, summary tables and figures from its parts.

    ``results.parquet`` (:func:`results_frame`, with the provenance), ``summary.csv``
    and ``summary.md`` (:func:`dsest.stats.sweep_summary.marginal_summary`) and one
    figure per swept key (:func:`dsest.reports.figures_sweep.sweep_figure`), each
    published atomically, into ``out`` (the sweep's staging folder); the parts are read
    from ``parts_dir`` (default ``out/parts``). Returns the file names written.
    """
    results = results_frame(spec, configs, out / PARTS if parts_dir is None else parts_dir)
    failed = results.filter(pl.col("status") == "failed")
    if summary is not None:
        summary.failed = failed.height
        summary.failures = [
            f"configuration {r['config']}: {r['error']}"
            for r in failed.head(3).iter_rows(named=True)
        ]
    if failed.height:
        for line in summary.failures if summary is not None else []:
            context.warning(line)
        context.warning(
            f"{failed.height} of {len(configs)} configurations failed (listed in "
            f"{SUMMARY_MD}, marked in the figures; status 'failed' in {RESULTS}, with the "
            "simulator's message)"
        )
    record = {
        "grid": dict(grid_record) if grid_record else {"path": spec.source},
        "configurations": len(configs),
        "keys": list(spec.keys),
        "estimate": {k: v for k, v in spec.estimate.record().items() if k != "jobs"},
        "base": json.loads(json.dumps(spec.base)),
    }
    step = provenance.step(
        "sweep", context.command, record, [dict(grid_record)] if grid_record else []
    )
    meta = provenance.encode(provenance.build("sweep", [step]))
    tableio.write_table(out / RESULTS, results.to_arrow(), meta)
    written = [RESULTS]
    methods = [m for m in spec.estimate.methods]
    rows = summary_rows(results, methods)
    table = marginal_summary(rows, spec.summary_keys)
    with publish.atomic_file(out / SUMMARY_CSV) as tmp:
        table.write_csv(tmp)
    with publish.atomic_file(out / SUMMARY_MD) as tmp:
        Path(tmp).write_text(summary_markdown(spec, table, failed, len(configs)), encoding="utf-8")
    written += [SUMMARY_CSV, SUMMARY_MD]
    for key in spec.summary_keys:
        name = figure_name(key)
        with publish.atomic_file(out / name) as tmp:
            sweep_figure(rows, key, methods, tmp, dpi=dpi)
        written.append(name)
    return written


__all__ = [
    "PARTS",
    "RESULTS",
    "SUMMARY_CSV",
    "SUMMARY_MD",
    "ChunkTask",
    "Configuration",
    "Factor",
    "SweepSpec",
    "SweepSummary",
    "auto_chunk",
    "check_count",
    "check_resources",
    "check_sweep_output",
    "config_hash",
    "configurations",
    "estimated_seconds",
    "evaluate",
    "existing_parts",
    "failure_reason",
    "finish",
    "load_grid",
    "parse_grid",
    "resolved_base",
    "run_chunk",
    "summary_rows",
    "sweep",
    "sweep_writes",
]
