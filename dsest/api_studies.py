"""The simulation studies of :mod:`dsest.api`: :func:`sweep` (``dsest sweep``) and
:func:`plan` (``dsest plan``), each a folder written and its table returned.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import polars as pl

from dsest import provenance
from dsest.api_args import (
    call_text,
    engine_of,
    integer_arg,
    number_arg,
    rekeyed,
    string_arg,
    synth_config_of,
)
from dsest.api_tables import PathArg, path_arg, warn_at_caller
from dsest.errors import ConfigError
from dsest.jobs.context import JobContext
from dsest.jobs.defaults import (
    DEFAULT_ALPHA,
    DEFAULT_JOBS,
    DEFAULT_PLAN_AXIS,
    DEFAULT_PLAN_DELAY_S,
    DEFAULT_PLAN_DPI,
    DEFAULT_PLAN_EXPERIMENTS,
    DEFAULT_PLAN_METHOD,
    DEFAULT_PLAN_POWER,
    DEFAULT_PLAN_REPEATS,
    DEFAULT_SWEEP_DPI,
)

__all__ = ["plan", "sweep"]


def sweep(
    grid: PathArg | Mapping[str, Any],
    *,
    out_dir: PathArg,
    scheduler: str = "local",
    jobs: int = DEFAULT_JOBS,
    chunk: int | None = None,
    force: bool = False,
    dpi: int = DEFAULT_SWEEP_DPI,
) -> pl.DataFrame:
    """Run a simulation study over simulator keys into ``out_dir`` (``dsest sweep``).

    ``grid``: a grid file (TOML) or the same tables as a dict (``base``, ``grid``,
    ``linked``, ``sample``, ``estimate``; docs/sweeps.md). ``out_dir``: the sweep folder;
    a rerun computes only the configurations missing from its ``parts/`` (``force``:
    all of them again). ``scheduler``: ``"local"`` (``jobs`` worker processes),
    ``"dask://HOST:PORT"`` or ``"slurm"`` (``pip install 'dsest[cluster]'``; the SLURM
    sizes take their defaults here, the command line sets them). ``chunk``:
    configurations per task (None: about 1 s of work each). ``dpi``: the figures'.

    Returns the sweep's results (``out_dir/results.parquet``): one row per configuration
    x condition x method, the swept keys as columns, the median APE (%) and signed error
    (N/m) of the condition's trials. Raises :class:`~dsest.errors.ConfigError` naming
    the key for a bad grid or parameter, a grid too big for the memory or the time (the
    configurations are counted, not built), or a ``scheduler`` that is not one, before
    any work.
    """
    from dsest.jobs.sweep import load_grid, parse_grid  # start-up time: loaded by the call
    from dsest.jobs.sweep import sweep as run  # start-up time: loaded by the call

    if isinstance(grid, Mapping):
        spec, inputs, shown = parse_grid(grid, "<grid dict>"), None, repr(dict(grid))
    else:
        path = path_arg(grid, "grid")
        spec, inputs, shown = load_grid(path), provenance.input_record(path), repr(path)
    if chunk is not None:
        chunk = integer_arg(chunk, "chunk")
    if not isinstance(force, bool):
        raise ConfigError(f"must be True or False, got {force!r}", key="force")
    engine = engine_of(scheduler, jobs)
    command = call_text(
        "sweep", shown, out_dir=str(out_dir), scheduler=scheduler, chunk=chunk, force=force
    )
    with rekeyed("output", "out_dir"):
        run(
            spec,
            path_arg(out_dir, "out_dir"),
            JobContext(command, warn=warn_at_caller),
            engine,
            chunk=chunk,
            force=force,
            dpi=integer_arg(dpi, "dpi"),
            grid_record=inputs,
        )
    return pl.read_parquet(Path(out_dir) / "results.parquet")


def plan(
    *,
    k_from: float,
    k_to: float,
    out_dir: PathArg,
    delay_s: float = DEFAULT_PLAN_DELAY_S,
    method: str = DEFAULT_PLAN_METHOD,
    power: float = DEFAULT_PLAN_POWER,
    alpha: float = DEFAULT_ALPHA,
    repeats: Sequence[int] = DEFAULT_PLAN_REPEATS,
    durations_s: Sequence[float] = (),
    experiments: int = DEFAULT_PLAN_EXPERIMENTS,
    axis: str = DEFAULT_PLAN_AXIS,
    config: PathArg | Mapping[str, Any] | None = None,
    scheduler: str = "local",
    jobs: int = DEFAULT_JOBS,
    dpi: int = DEFAULT_PLAN_DPI,
    **overrides: Any,
) -> pl.DataFrame:
    """How many repeats (or how long a trial) detect ``k_from`` -> ``k_to`` (``dsest plan``).

    Simulates ``experiments`` experiments of each repeat count of ``repeats`` at both
    stiffnesses (N/m) with one-way delay ``delay_s`` (s) on ``axis``, fits every trial
    with ``method``, compares the two groups' k_hat by the two-sided rank-sum test at
    ``alpha`` and writes ``out_dir`` (power.csv, power.md, power.png,
    estimates.parquet). ``durations_s``: trial lengths to try (s; empty: the
    simulator's). ``config`` and ``overrides``: the simulator configuration, as for
    :func:`simulate` (its protocol is replaced by the plan's). ``scheduler``/``jobs``:
    as for :func:`sweep`.

    Returns the power table: per trial length and repeat count the power reached
    (``power``, with its 95 % Clopper-Pearson interval ``power_low``, ``power_high``).
    Raises :class:`~dsest.errors.ConfigError` naming the key for a bad parameter (a plan
    too big for the memory or the time: ``repeats``, ``experiments`` or ``durations_s``,
    a range of repeats counted, not listed) and :class:`~dsest.errors.InputError` for an
    unstable protocol, before any work.
    """
    from dsest.jobs.plan import (  # start-up time: loaded by the call
        PlanSpec,
        check_size,
        power_table,
    )
    from dsest.jobs.plan import plan as run  # start-up time: loaded by the call

    base, inputs, shown = synth_config_of(config, "paper", overrides)
    engine = engine_of(scheduler, jobs)
    if (
        isinstance(repeats, range)
        and len(repeats)
        or (isinstance(repeats, Sequence) and len(repeats) > 100_000)
    ):
        # the size guard before a long sequence is copied (a short one is checked by
        # plan()): a range's largest count is its end; any other's is at least its length
        # (the counts are distinct and >= 1)
        largest = max(repeats[0], repeats[-1]) if isinstance(repeats, range) else len(repeats)
        check_size(
            counts=len(repeats),
            n_max=largest,
            experiments=integer_arg(experiments, "experiments"),
            durations_s=tuple(number_arg(d, "durations_s") for d in durations_s),
            base=base,
            engine=engine,
        )
    with rekeyed("target", "power"), rekeyed("methods", "method"):
        spec = PlanSpec(
            k_from=number_arg(k_from, "k_from"),
            k_to=number_arg(k_to, "k_to"),
            delay_s=number_arg(delay_s, "delay_s"),
            method=string_arg(method, "method"),
            target=number_arg(power, "power"),
            alpha=number_arg(alpha, "alpha"),
            repeats=tuple(integer_arg(n, "repeats") for n in repeats),
            durations_s=tuple(number_arg(d, "durations_s") for d in durations_s),
            experiments=integer_arg(experiments, "experiments"),
            axis=string_arg(axis, "axis"),
            base=base,
        )
        for d in spec.lengths:  # every simulator key checked before any work
            spec.protocol_config(d)
    command = call_text(
        "plan",
        *shown,
        k_from=spec.k_from,
        k_to=spec.k_to,
        delay_s=spec.delay_s,
        method=spec.method,
        power=spec.target,
        alpha=spec.alpha,
        repeats=list(spec.repeats),
        durations_s=list(spec.durations_s),
        experiments=spec.experiments,
        axis=spec.axis,
        out_dir=str(out_dir),
        **overrides,
    )
    with rekeyed("output", "out_dir"):
        outcome = run(
            spec,
            path_arg(out_dir, "out_dir"),
            JobContext(command, warn=warn_at_caller),
            engine,
            dpi=integer_arg(dpi, "dpi"),
            inputs=inputs,
        )
    return power_table(outcome)
