"""``dsest ingest csv | mcap | mat``: hardware logs through a mapping file -> trials file.

The three commands share one option set and one body; the subcommand only sets
the default ``format`` of the mapping's sources.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import click

from dsest.cli.common import (
    add_options,
    choice_option,
    handle_errors,
    job_context,
    jobs_option,
    output_option,
    verbosity_options,
)
from dsest.errors import ConfigError
from dsest.ingest.defaults import (
    DEFAULT_DRIFT,
    DEFAULT_HISTORY,
    DEFAULT_MAX_DELAY_S,
    DEFAULT_MAX_GAP_S,
)
from dsest.units import parse_delay

__all__ = ["csv_command", "log_options", "mat_command", "mcap_command", "rosbag_command"]


_FORMAT_NOTES = {
    "csv": "CSV logs (H-MAN MATLAB/.NET loggers, HEBI exports), read with polars.",
    "mcap": "MCAP recordings: ROS 2 CDR messages decoded from the schemas in the file "
    "(PoseStamped, PointStamped, WrenchStamped, JointState ...) or JSON messages.",
    "mat": "MATLAB .mat logs, v5/v7 and v7.3 (HDF5; pip install 'dsest[mat73]'): plain\n"
    "arrays, struct fields, timeseries (Time, Data) and Simulink scope structs.",
    "rosbag": "ROS bags (pip install 'dsest[rosbag]'), decoded from the message definitions\n"
    "in the bag: rosbag2 folders (metadata.yaml + .db3 or .mcap storage), one\n"
    "storage file, or ROS 1 .bag files. Mapping keys as for MCAP (topic, field,\n"
    "joint); time: the bag's receive time, or a field such as header.stamp.",
}

_HELP = """Read {name} hardware logs into a trials file.

\b
{note}

A mapping file (TOML, --mapping) says where each channel lives in each log
(expert: x1, f1, optionally x2_hat, x1_tilde and the packet timestamps
x2_hat_sent, x1_tilde_sent; novice: x2, f2), its scale to SI units and its
time base. Sources without a format of their own are read as {fmt}. Each trial
is put on a uniform expert-side time grid. x2_hat and x1_tilde that are not
logged are x2 and x1 at the packet timestamps when mapped (x1_tilde: the echo
observer; the realised delays go to delay_x2_hat_s, delay_x1_tilde_s), else x2
and x1 shifted by δ and 2δ (the fixed-shift fallback). The observer column
says which x1_tilde a trial has: echo or shift.

\b
One trial: the log FILES, one per mapping source in mapping order:
  dsest ingest {fmt} expert.{ext} novice.{ext} --mapping map.toml \\
      --axis x --delay 0.08 --k0 60 -o trials.parquet
Many trials: a manifest CSV (trial_id, a file column per source, axis,
delay_s, k0_nominal, repeat, <source>_offset_s, start_s, end_s); relative
paths are relative to the manifest:
  dsest ingest {fmt} --manifest logs/manifest.csv --mapping logs/mapping.toml \\
      -o trials.parquet
Estimate the delay from the data (needs logged x2 and x2_hat):
  dsest ingest {fmt} --manifest m.csv --mapping map.toml --delay auto -o t.parquet
Correct the novice logger's clock drift, estimated per trial from the packet
stamps (x2_hat_sent) or from x2 and x2_hat (docs/clock-drift.md), or known:
  dsest ingest {fmt} --manifest m.csv --mapping map.toml --drift auto -o t.parquet
  dsest ingest {fmt} --manifest m.csv --mapping map.toml --drift 35 -o t.parquet

Bad input (an unknown mapping key, a missing column or topic, a non-numeric
value, duplicate timestamps, a gap longer than --max-gap) exits 3 with one
line naming the file, the trial and the problem, and writes nothing.
"""

_EXT = {"csv": "csv", "mcap": "mcap", "mat": "mat", "rosbag": "bag"}
_NAME = {"csv": "CSV", "mcap": "MCAP", "mat": "MATLAB .mat", "rosbag": "ROS bag"}


def _delay(ctx: click.Context, param: click.Parameter, value: str | None) -> float | str | None:
    """``--delay``: seconds, ms (``80ms``) or ``auto``, read by dsest.units as every delay."""
    if value is None or value.strip().lower() == "auto":
        return None if value is None else "auto"
    try:
        return parse_delay(value, param.name or "delay_s", auto=True)
    except ConfigError as exc:
        raise click.BadParameter(exc.problem) from None


def _max_delay(ctx: click.Context, param: click.Parameter, value: str) -> float:
    """``--max-delay``: seconds or ms, as every delay."""
    try:
        return parse_delay(str(value), param.name or "max_delay_s")
    except ConfigError as exc:
        raise click.BadParameter(exc.problem) from None


def log_options(f: Callable[..., Any]) -> Callable[..., Any]:
    """The option set shared by ``dsest ingest csv``, ``mcap`` and ``mat``."""
    decorators: list[Callable[[Callable[..., Any]], Callable[..., Any]]] = [
        click.argument("files", nargs=-1, type=click.Path()),  # rosbag2 logs are folders
        click.option(
            "--mapping",
            "-m",
            "mapping",
            required=True,
            metavar="MAP.toml",
            type=click.Path(dir_okay=False),
            help="Mapping file: where each channel lives in each log (TOML).",
        ),
        click.option(
            "--manifest",
            metavar="TRIALS.csv",
            type=click.Path(dir_okay=False),
            help="CSV with one row per trial (instead of FILES).",
        ),
        click.option(
            "--trial-id", metavar="ID", help="Trial id for FILES [default: the first file's name]."
        ),
        click.option(
            "--axis",
            type=click.Choice(["x", "y"]),
            help="Axis of the trial (FILES), or for manifest rows without one.",
        ),
        click.option(
            "--delay",
            "delay_s",
            callback=_delay,
            metavar="DELAY|auto",
            help="One-way delay δ in s or ms, e.g. 0.08 or 80ms (FILES, or manifest "
            "rows without one); 'auto' estimates it from x2 and x2_hat for "
            "every trial and keeps the given value in delay_nominal_s.",
        ),
        click.option("--k0", type=float, metavar="N/m", help="Nominal novice stiffness."),
        click.option("--repeat", type=int, help="Repeat index within the condition."),
        click.option(
            "--rate",
            "rate_hz",
            type=float,
            metavar="HZ",
            help="Output grid rate [default: from the median interval of x1].",
        ),
        click.option(
            "--max-gap",
            "max_gap_s",
            type=float,
            default=DEFAULT_MAX_GAP_S,
            show_default=True,
            metavar="SECONDS",
            help="Longest interval between samples that is interpolated over; "
            "a longer gap is an error.",
        ),
        click.option(
            "--max-delay",
            "max_delay_s",
            callback=_max_delay,
            default=f"{DEFAULT_MAX_DELAY_S:g}",
            show_default=True,
            metavar="DELAY",
            help="Largest delay searched by --delay auto, in s or ms.",
        ),
        click.option(
            "--drift",
            "drift",
            default=DEFAULT_DRIFT,
            show_default=True,
            metavar="none|auto|PPM",
            help="Clock drift of the novice's loggers against the expert's "
            "(t_novice = (1 + drift) t_expert + offset), corrected before "
            "alignment: none; auto, estimated per trial from the packet "
            "stamps x2_hat_sent, else from the cross-correlation of x2 and "
            "x2_hat over 5 s windows; or a known drift in ppm (e.g. from a "
            "clock calibration). The drift used goes to the clock_drift_ppm "
            "column.",
        ),
        choice_option(
            "--history",
            choices=["zero", "hold"],
            default=DEFAULT_HISTORY,
            text="Value before a channel's first sample when shifting by the delay: "
            "zero (the dyad rests at 0) or hold the first sample "
            "(logs whose positions do not start at 0).",
        ),
        jobs_option,
        output_option,
        verbosity_options,
        handle_errors,
    ]
    return add_options(f, decorators)


def _make(fmt: str) -> click.Command:
    def command(
        files: tuple[str, ...],
        mapping: str,
        manifest: str | None,
        trial_id: str | None,
        axis: str | None,
        delay_s: float | str | None,
        k0: float | None,
        repeat: int | None,
        rate_hz: float | None,
        max_gap_s: float,
        max_delay_s: float,
        drift: str,
        history: str,
        jobs: int,
        output: str,
    ) -> None:
        from dsest.ingest.manifest import TrialDefaults  # numpy, pyarrow: not for --help
        from dsest.jobs.ingest_logs import (  # numpy, pyarrow: not for --help
            IngestConfig,
            ingest_files,
        )

        config = IngestConfig(
            default_format=fmt,
            rate_hz=rate_hz,
            max_gap_s=max_gap_s,
            max_delay_s=max_delay_s,
            history=history,
            jobs=jobs,
            drift=drift,
        )
        defaults = TrialDefaults(axis=axis, delay_s=delay_s, k0_nominal=k0, repeat=repeat)
        ingest_files(
            mapping,
            output,
            config,
            job_context(f"ingest {fmt}"),
            files=files,
            manifest=manifest,
            defaults=defaults,
            trial_id=trial_id,
        )

    command.__doc__ = _HELP.format(fmt=fmt, name=_NAME[fmt], note=_FORMAT_NOTES[fmt], ext=_EXT[fmt])
    return click.command(name=fmt, help=command.__doc__)(log_options(command))


csv_command = _make("csv")
mcap_command = _make("mcap")
mat_command = _make("mat")
rosbag_command = _make("rosbag")
