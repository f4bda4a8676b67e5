"""``dsest sweep``: a simulation study over simulator keys, incremental, on an engine."""

from __future__ import annotations

from typing import Any

import click

from dsest.cli.common import (
    dpi_option,
    handle_errors,
    info,
    job_context,
    jobs_option,
    output_dir_option,
    verbosity_options,
)
from dsest.cli.study import engine_options, engine_spec
from dsest.jobs.defaults import DEFAULT_SWEEP_DPI
from dsest.provenance import input_record

__all__ = ["FORCE_HELP", "sweep"]


FORCE_HELP = "Compute every configuration again, even those whose results are in the sweep folder."


@click.command()
@click.argument("grid", metavar="GRID.toml")
@output_dir_option(
    "Sweep folder: parts/ (kept between runs), results.parquet, summary.csv, "
    "summary.md and a figure per swept key."
)
@click.option(
    "--chunk",
    "chunk",
    type=click.IntRange(min=1),
    default=None,
    metavar="N",
    help="Configurations per engine task and per part [default: about 1 s of work per task].",
)
@dpi_option(DEFAULT_SWEEP_DPI, "Resolution of the figures.")
@jobs_option
@engine_options(FORCE_HELP)
@verbosity_options
@handle_errors
def sweep(grid: str, output: str, chunk: int | None, dpi: int, jobs: int, **study: Any) -> None:
    """Simulate, estimate and summarise every configuration of GRID.toml.

    GRID.toml holds [base] (a simulator configuration, docs/simulator.md's keys),
    [grid] (keys and lists of levels: their Cartesian product), [[linked]] (keys
    varied together), [sample] (n random points from ranges) and [estimate]
    (methods, eps_m, offsets); docs/sweeps.md. Each configuration is simulated in
    memory, every trial fitted as 'dsest estimate' fits it, and reduced to a few
    rows (median APE and signed error per condition x method).

    Incremental: each task publishes its configurations' rows as one part in
    DIR/parts/, so a rerun, or a run after a kill, computes only what is missing.
    At the end: DIR/results.parquet (every configuration x condition x method),
    DIR/summary.csv and summary.md (the APE per method at each level of each swept
    key) and DIR/ape_<key>.png.

    \b
    Examples:
      dsest sweep docs/examples/sensitivity_grid.toml -o sensitivity/
      dsest sweep grid.toml -o sweep/ --jobs 2
      dsest sweep grid.toml -o sweep/ --scheduler dask://scheduler.example.org:8786
    """
    from dsest.jobs.sweep import load_grid  # numpy, pyarrow, polars: not for --help
    from dsest.jobs.sweep import sweep as run  # numpy, pyarrow, polars: not for --help

    spec = load_grid(grid)
    engine = engine_spec(jobs, study)
    summary = run(
        spec,
        output,
        job_context("sweep"),
        engine,
        chunk=chunk,
        force=bool(study.get("force")),
        dpi=dpi,
        grid_record=input_record(grid),
    )
    tasks = f" in {summary.tasks} tasks of up to {summary.chunk}" if summary.tasks else ""
    info(
        f"sweep: {summary.configurations} configurations ({summary.computed} computed{tasks}, "
        f"{summary.skipped} already done, {summary.failed} failed), {summary.trials} trials "
        f"-> {output} ({summary.seconds:.1f} s)"
    )
