"""``dsest plan``: repeats (or trial length) needed to detect a stiffness change, by simulation."""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import click

from dsest.cli.common import (
    choice_option,
    dpi_option,
    handle_errors,
    info,
    job_context,
    jobs_option,
    output_dir_option,
    verbosity_options,
)
from dsest.cli.ingest_synth import config_inputs
from dsest.cli.study import engine_options, engine_spec
from dsest.errors import ConfigError
from dsest.estimators.methods import METHODS
from dsest.ingest.defaults import DEFAULT_DURATION_S
from dsest.jobs import defaults
from dsest.units import parse_delays, parse_durations

__all__ = ["parse_counts", "plan"]


def parse_counts(
    text: str, key: str = "repeats", check: Callable[[int, int], None] | None = None
) -> tuple[int, ...]:
    """``2..20`` (every count from 2 to 20) or ``2,4,8``; ConfigError naming ``key``.

    ``check(count, largest)`` is called with how many counts the text gives and the
    largest before any list is made (the plan's size guard: ``2..1000000000`` is refused
    there, not after a billion integers).
    """
    spans: list[range] = []
    for item in (i.strip() for i in text.split(",") if i.strip()):
        low, sep, high = item.partition("..")
        try:
            spans.append(range(int(low), int(high) + 1) if sep else range(int(item), int(item) + 1))
        except ValueError:
            raise ConfigError(
                f"expected counts like 2..20 or 2,4,8, got {text!r}", key=key
            ) from None
    spans = [r for r in spans if len(r)]
    if not spans:
        raise ConfigError(f"expected counts like 2..20 or 2,4,8, got {text!r}", key=key)
    if check is not None:
        check(sum(len(r) for r in spans), max(r[-1] for r in spans))
    return tuple(n for r in spans for n in r)


@click.command()
@click.option(
    "--from",
    "k_from",
    type=float,
    required=True,
    metavar="N/M",
    help="Stiffness before the change, N/m (e.g. 60).",
)
@click.option(
    "--to",
    "k_to",
    type=float,
    required=True,
    metavar="N/M",
    help="Stiffness after the change, N/m (e.g. 72).",
)
@click.option(
    "--delay",
    "delay_s",
    default=f"{defaults.DEFAULT_PLAN_DELAY_S:g}",
    show_default=True,
    metavar="DELAY",
    help="One-way delay, in s or with ms (e.g. 160ms).",
)
@choice_option(
    "--method",
    "method",
    choices=METHODS,
    default=defaults.DEFAULT_PLAN_METHOD,
    text="Estimator whose k_hat is compared.",
)
@click.option(
    "--power",
    "target",
    type=float,
    default=defaults.DEFAULT_PLAN_POWER,
    show_default=True,
    help="Power to reach, in (0, 1).",
)
@click.option(
    "--alpha",
    "alpha",
    type=float,
    default=defaults.DEFAULT_ALPHA,
    show_default=True,
    help="Level of the two-sided rank-sum test.",
)
@click.option(
    "--repeats",
    "repeats",
    default=f"{defaults.DEFAULT_PLAN_REPEATS[0]}..{defaults.DEFAULT_PLAN_REPEATS[-1]}",
    show_default=True,
    metavar="COUNTS",
    help="Repeats per stiffness to try: a range 2..20 or a list 2,4,8.",
)
@click.option(
    "--duration",
    "durations_s",
    default=None,
    metavar="SECONDS",
    help="Trial length(s) in s, e.g. 30 or 10,20,40 [default: the simulator's, "
    f"{DEFAULT_DURATION_S:g} s, or --config's].",
)
@click.option(
    "--experiments",
    "experiments",
    type=click.IntRange(min=2),
    default=defaults.DEFAULT_PLAN_EXPERIMENTS,
    show_default=True,
    help="Simulated experiments per point (the power's Monte Carlo sample).",
)
@choice_option(
    "--axis",
    "axis",
    choices=["x", "y"],
    default=defaults.DEFAULT_PLAN_AXIS,
    text="Axis of the H-MAN the trials use.",
)
@click.option(
    "--config",
    "config",
    metavar="FILE",
    help="Simulator configuration (TOML, docs/simulator.md); its protocol is "
    "replaced by the plan's.",
)
@click.option(
    "--set",
    "set_values",
    multiple=True,
    metavar="KEY=VALUE",
    help="Set any simulator key, e.g. --set sample_rate_hz=200 (repeatable).",
)
@click.option("--seed", type=int, metavar="N", help="Seed of every random draw.")
@click.option("--rate", type=float, metavar="HZ", help="Output sample rate in Hz.")
@output_dir_option("Plan folder: power.csv, power.md, power.png, estimates.parquet.")
@dpi_option(defaults.DEFAULT_PLAN_DPI, "Resolution of the figure.")
@jobs_option
@engine_options(None)  # a plan is not incremental: no --force
@verbosity_options
@handle_errors
def plan(
    k_from: float,
    k_to: float,
    delay_s: str,
    method: str,
    target: float,
    alpha: float,
    repeats: str,
    durations_s: str | None,
    experiments: int,
    axis: str,
    config: str | None,
    set_values: tuple[str, ...],
    seed: int | None,
    rate: float | None,
    output: str,
    dpi: int,
    jobs: int,
    **study: Any,
) -> None:
    """How many repeats (or how long a trial) detect a stiffness change at a power.

    Simulates EXPERIMENTS independent experiments of each repeat count at both
    stiffnesses (the built-in H-MAN preset, or --config/--set), fits every trial
    with METHOD as 'dsest estimate' does, compares the two groups' k_hat by the
    report's two-sided rank-sum test at ALPHA, and gives the power per count
    with its 95 % Clopper-Pearson interval and the smallest count that reaches
    the target. docs/sweeps.md, "Planning an experiment".

    \b
    Examples:
      dsest plan --from 60 --to 72 --delay 160ms --method nwls --power 0.8 \\
                 --repeats 2..20 -o plan/
      dsest plan --from 60 --to 63 --delay 320ms --duration 10,20,40 --repeats 5 \\
                 --rate 200 -o length/
    """
    from dsest.ingest.synth.options import config_from_options  # numpy, pyarrow: not for --help
    from dsest.jobs.plan import PlanSpec, answer, check_size  # numpy, polars, scipy: not for --help
    from dsest.jobs.plan import plan as run  # numpy, polars, scipy: not for --help

    base = config_from_options(config=config, set_values=set_values, seed=seed, rate=rate)
    delay = parse_delays(delay_s, "delay_s")
    if len(delay) != 1:
        raise ConfigError(f"one delay, got {delay_s!r}", key="delay_s")
    lengths = () if durations_s is None else tuple(parse_durations(durations_s, "durations_s"))
    engine = engine_spec(jobs, study)

    def sized(count: int, largest: int) -> None:
        check_size(
            counts=count,
            n_max=largest,
            experiments=experiments,
            durations_s=lengths,
            base=base,
            engine=engine,
        )

    spec = PlanSpec(
        k_from=k_from,
        k_to=k_to,
        delay_s=delay[0],
        method=method,
        target=target,
        alpha=alpha,
        repeats=parse_counts(repeats, check=sized),
        durations_s=lengths,
        experiments=experiments,
        axis=axis,
        base=base,
    )
    for d in spec.lengths:  # every simulator key checked before any work
        spec.protocol_config(d)
    inputs = config_inputs(config)
    outcome = run(spec, output, job_context("plan"), engine, dpi=dpi, inputs=inputs)
    for duration in outcome.points:
        info(f"plan: {answer(spec, outcome, duration)}")
    info(
        f"plan: {outcome.trials} trials in {outcome.tasks} tasks -> {output} "
        f"({outcome.seconds:.1f} s)"
    )
