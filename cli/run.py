"""``dsest run``."""

from __future__ import annotations

from typing import Any

import click

from dsest.cli.common import (
    StderrProgress,
    command_line,
    handle_errors,
    info,
    jobs_option,
    verbosity_options,
    warn,
)
from dsest.cli.estimate import estimate_config, estimate_options, model_options
from dsest.cli.ingest_synth import synth_options
from dsest.cli.report import print_outcome, report_options


@click.command()
@click.option(
    "-o",
    "--output",
    "output",
    required=True,
    metavar="DIR",
    help="Folder for trials.parquet, results.parquet and the report (created if "
    "needed; these files in it are replaced, others kept).",
)
@synth_options
@click.option(
    "--emit-logs",
    "emit_logs",
    metavar="DIR",
    help="Also write per-trial hardware-style logs (and a manifest) into DIR.",
)
@click.option(
    "--log-format",
    type=click.Choice(["csv", "mcap", "mat"]),
    default="csv",
    show_default=True,
    help="Format of the --emit-logs files.",
)
@estimate_options
@model_options
@report_options
@jobs_option
@verbosity_options
@handle_errors
def run(
    output: str,
    emit_logs: str | None,
    log_format: str,
    methods: str,
    eps_m: float | None,
    offsets: str,
    ci: str,
    ci_level: float,
    model: str,
    velocity_window_s: float | None,
    robot: str | None,
    test: str,
    alpha: float,
    p_adjust: str,
    vector: str,
    dpi: int,
    free_y: bool,
    observer: str | None,
    jobs: int,
    **options: Any,
) -> None:
    """Simulate, estimate and report in one go (the paper's protocol by default).

    The same as

    \b
      dsest ingest synth [SYNTH OPTIONS] -o DIR/trials.parquet
      dsest estimate DIR/trials.parquet -o DIR/results.parquet
      dsest report DIR/results.parquet --samples DIR/trials.parquet -o DIR

    With no options: axes x and y, K0 60 and 120 N/m, delays 0, 80, 160 and
    320 ms, 10 repeats of 60 s at 1 kHz on the built-in H-MAN preset (160
    trials). Every option of 'dsest ingest synth', 'dsest estimate' and
    'dsest report' is accepted. Open DIR/index.html when it is done.

    All files are built in a staging folder beside DIR and swapped in at the
    end: an interrupted run leaves DIR as it was.

    With --protocol network the trials go through the packet network (the
    paper's delays x jitter 0/10/30 ms x loss 0/5/20 %, each trial with the echo
    and the fixed-shift observer): the standard report is then made per
    observer (DIR/observer_echo/, DIR/observer_shift/; n = the trials of one
    observer), and DIR/index.html shows the network grid (network_grid.md,
    .csv, .png: APE per delay x jitter x loss, both observers side by side) and
    the observers compared with paired signed-rank tests.

    With --protocol limb a human arm holds the novice handle (non-spastic and
    spastic limbs x delays 0/80/160 ms x expert profiles sine/ramps/human):
    the estimate then fits stiffness and damping (--model kb) with the
    simulated robots' own dynamics taken off (--robot: the run's axis.*
    values, the H-MAN preset's unless changed), and the report gains the
    velocity section: resistance against stretch velocity, the velocity-
    dependence index per trial and whether it separates the spastic limb
    from the non-spastic one at every delay (velocity_*.csv, .png).

    \b
    Examples:
      dsest run -o out/
      dsest run --protocol network -o net/
      dsest run --protocol limb -o limb/
      dsest run --axes y --delays 0,320ms --repeats 5 -o quick/
      dsest run --config lab.toml --seed 3 --test signed-rank -o out/
    """
    from click.core import ParameterSource

    from dsest.ingest.synth.options import OPTION_NAMES, config_from_options
    from dsest.jobs.report import ReportConfig
    from dsest.jobs.run import run_dir, run_model, with_simulated_robots

    synth = {k: v for k, v in options.items() if k in OPTION_NAMES}
    config = config_from_options(**synth)
    given = click.get_current_context().get_parameter_source("model") is not ParameterSource.DEFAULT
    model = run_model(config, model if given else None)
    estimate_cfg = estimate_config(
        methods,
        eps_m,
        offsets,
        ci,
        ci_level,
        jobs,
        model=model,
        velocity_window_s=velocity_window_s,
        robot=robot,
    )
    estimate_cfg = with_simulated_robots(config, estimate_cfg)
    report_config = ReportConfig(
        test=test,
        alpha=alpha,
        vector=vector,
        dpi=dpi,
        jobs=jobs,
        p_adjust=p_adjust,
        free_y=free_y,
        observer=observer,
    )
    inputs = []
    if synth.get("config"):
        from dsest.provenance import input_record

        inputs.append(input_record(synth["config"]))
    outcome = run_dir(
        config,
        output,
        command_line(),
        estimate_cfg,
        report_config,
        progress=StderrProgress,
        warn=warn,
        synth_inputs=inputs,
        logs_dir=emit_logs,
        log_format=log_format,
        jobs=jobs,
    )
    info(f"run: {outcome.n_trials} trials in {outcome.trials}, results in {outcome.results}")
    print_outcome(outcome.report)
    if outcome.grid:
        info(f"network grid: {', '.join(outcome.grid)} in {outcome.report.directory}/")
