"""``dsest ingest synth``: simulate trials with the built-in delayed dyad.

:func:`synth_options` and :func:`config_from_options` are shared with
``dsest run`` so that both accept every simulator option.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import click

from dsest.cli.common import (
    StderrProgress,
    command_line,
    handle_errors,
    info,
    jobs_option,
    output_option,
    verbosity_options,
)

#: The option names synth_options adds (the keyword arguments config_from_options reads).
SYNTH_OPTION_NAMES = ("protocol", "config", "axes", "k0", "delays", "repeats", "duration",
                      "rate", "seed", "ideal", "set_values")


def synth_options(f: Callable) -> Callable:
    """Add every simulator option: ``--protocol --config --axes --k0 --delays --repeats --duration
    --rate --seed --ideal/--no-ideal --set``. Read them back with :func:`config_from_options`."""
    decorators = [
        click.option("--protocol", "protocol",
                     type=click.Choice(["paper", "network", "limb"]), default=None,
                     help="Protocol preset: paper (default: 2 axes x 2 k0 x 4 delays x 10 "
                          "repeats), network (the paper's delays x jitter 0/10/30 ms x loss "
                          "0/5/20 %, echo and fixed-shift observers, 3 repeats) or limb (a "
                          "human arm holds the novice handle: non-spastic and spastic limbs x "
                          "delays 0/80/160 ms x expert profiles sine/ramps/human, 10 repeats)."),
        click.option("--config", "config", metavar="FILE",
                     help="Simulator configuration (TOML; keys in docs/simulator.md); the "
                          "options below override it."),
        click.option("--axes", metavar="LIST", help="Axes to simulate, e.g. x,y."),
        click.option("--k0", metavar="LIST",
                     help="Commanded novice stiffnesses in N/m, e.g. 60,120, or schedules: "
                          "60>120@30 (a step at 30 s), 60>120@20:40 (a ramp)."),
        click.option("--delays", metavar="LIST",
                     help="One-way delays in s or ms, e.g. 0,0.08,0.16,0.32 or 0,80ms,160ms."),
        click.option("--repeats", type=int, metavar="N", help="Repeats per condition."),
        click.option("--duration", type=float, metavar="SECONDS", help="Trial length in s."),
        click.option("--rate", type=float, metavar="HZ", help="Output sample rate in Hz."),
        click.option("--seed", type=int, metavar="N", help="Seed of every random draw."),
        click.option("--ideal/--no-ideal", "ideal", default=None,
                     help="Turn off all noise, friction and spread (the deterministic model)."),
        click.option("--set", "set_values", multiple=True, metavar="KEY=VALUE",
                     help="Set any configuration key, e.g. --set axis.y.b1=30 (repeatable)."),
    ]
    for decorator in reversed(decorators):
        f = decorator(f)
    return f


def _k0_list(text: str) -> list[Any]:
    """``--k0``: numbers or schedules (``60>120@30``), comma-separated; checked by the config."""
    from dsest.errors import ConfigError
    from dsest.ingest.synth.schedule import parse_schedule

    items = [item.strip() for item in text.split(",") if item.strip()]
    if not items:
        raise ConfigError("needs at least one value", key="k0")
    out: list[Any] = []
    for item in items:
        schedule = parse_schedule(item, key="k0")
        out.append(schedule.initial if schedule.constant else schedule.text)
    return out


def _set_value(data: dict[str, Any], assignment: str) -> None:
    import tomllib

    from dsest.errors import ConfigError
    from dsest.ingest.synth.config import set_key

    key, sep, text = assignment.partition("=")
    key = key.strip()
    if not sep or not key:
        raise ConfigError(f"expected KEY=VALUE, got {assignment!r}", key="set_values")
    try:
        value = tomllib.loads(f"v = {text.strip()}")["v"]
    except tomllib.TOMLDecodeError:
        value = text.strip()
    set_key(data, key, value)


def config_from_options(**options: Any):
    """The simulator configuration of the command line: preset, then ``--config``, then
    ``--set``, then the dedicated options. Validated (ConfigError naming the key).

    Accepts the keywords of :data:`SYNTH_OPTION_NAMES`; other keywords are ignored.
    """
    from dsest.ingest.synth import config as synth_config
    from dsest.ingest.synth.preset import hman, with_protocol

    preset = with_protocol(hman(), options.get("protocol") or "paper")
    base = synth_config.load(options.get("config"), base=preset) if options.get("config") \
        else preset
    data: dict[str, Any] = {}
    for assignment in options.get("set_values") or ():
        _set_value(data, assignment)
    protocol: dict[str, Any] = dict(data.pop("protocol", {}) or {})
    if options.get("axes") is not None:
        protocol["axes"] = [a.strip() for a in options["axes"].split(",") if a.strip()]
    if options.get("k0") is not None:
        protocol["k0"] = _k0_list(options["k0"])
    if options.get("delays") is not None:
        from dsest.units import parse_delays

        protocol["delays_s"] = parse_delays(options["delays"], "delays")
    if options.get("repeats") is not None:
        protocol["repeats"] = options["repeats"]
    if protocol:
        data["protocol"] = protocol
    for option, key in (("duration", "duration_s"), ("rate", "sample_rate_hz"),
                        ("seed", "seed"), ("ideal", "ideal")):
        if options.get(option) is not None:
            data[key] = options[option]
    return synth_config.validate(synth_config.merge(base, data))


@click.command()
@output_option
@synth_options
@click.option("--emit-logs", "emit_logs", metavar="DIR",
              help="Also write per-trial hardware-style logs (and a manifest) into DIR.")
@click.option("--log-format", type=click.Choice(["csv", "mcap", "mat"]), default="csv",
              show_default=True, help="Format of the --emit-logs files.")
@jobs_option
@verbosity_options
@handle_errors
def synth(output: str, emit_logs: str | None, log_format: str, jobs: int, **options: Any) -> None:
    """Simulate the delayed expert–novice dyad and write a trials file.

    With no options it runs the paper's protocol on the built-in H-MAN preset:
    axes x and y, k0 60 and 120 N/m, one-way delays 0, 80, 160 and 320 ms,
    10 repeats: 160 trials of 60 s at 1 kHz. Each trial gets its own random
    streams from --seed and its identity (axis, k0, delay, repeat), so the same
    seed gives the same samples whatever --jobs is and whichever other trials
    run. The realised stiffness of each trial is stored in the extra column
    k0_true. Model, preset values and their sources: docs/simulator.md.

    \b
    Examples:
      dsest ingest synth -o trials.parquet
      dsest ingest synth --axes y --k0 60 --delays 0,320ms --repeats 3 -o small.parquet
      dsest ingest synth --ideal --seed 7 -o exact.parquet
      dsest ingest synth --k0 '60>120@30' --axes x --repeats 1 -o step.parquet
      dsest ingest synth --protocol network -o net.parquet
      dsest ingest synth --protocol limb --set limb.spastic.reflex_gain=60 -o limb.parquet
      dsest ingest synth --set network.jitter_sd_s=0.03 --set network.loss_rate=0.05 -o j.parquet
      dsest ingest synth --config lab.toml --set axis.y.b1=30 -o trials.parquet
      dsest ingest synth -o - | dsest estimate - -o results.parquet

    An unstable parameter set (the dyad diverges) exits 3 naming axis, k0 and
    delay and what to change; invalid parameters exit 2 naming the key.
    Nothing is written in either case.
    """
    from dsest.jobs.synth import synth_file

    config = config_from_options(**options)
    inputs = []
    if options.get("config"):
        from dsest.provenance import input_record

        inputs.append(input_record(options["config"]))
    n = synth_file(config, output, command_line(), progress=StderrProgress("synth"),
                   jobs=jobs, inputs=inputs, logs_dir=emit_logs, log_format=log_format)
    info(f"synth: wrote {n} trials to {output}", level=1)
