"""``dsest ingest``: the group of trial sources (simulator and hardware-log readers)."""

from __future__ import annotations

import click

from dsest.cli.common import verbosity_options
from dsest.cli.lazy import LazyGroup

__all__ = ["SOURCES", "ingest"]


SOURCES = {
    "synth": (
        "dsest.cli.ingest_synth",
        "synth",
        "Simulate trials with the built-in delayed dyad (the paper's protocol).",
    ),
    "csv": (
        "dsest.cli.ingest_logs",
        "csv_command",
        "Read CSV logs (H-MAN, HEBI exports) through a mapping file.",
    ),
    "mcap": (
        "dsest.cli.ingest_logs",
        "mcap_command",
        "Read MCAP recordings (ROS 2 CDR or JSON) through a mapping file.",
    ),
    "mat": (
        "dsest.cli.ingest_logs",
        "mat_command",
        "Read MATLAB .mat logs (v5/v7/v7.3) through a mapping file.",
    ),
    "rosbag": (
        "dsest.cli.ingest_logs",
        "rosbag_command",
        "Read ROS bags (rosbag2 folders, ROS 1 .bag) through a mapping file.",
    ),
}


@click.group(cls=LazyGroup, lazy=SOURCES)
@verbosity_options
def ingest() -> None:
    """Make a trials file from the simulator or from robot logs.

    \b
      dsest ingest synth -o trials.parquet
      dsest ingest csv expert.csv novice.csv --mapping map.toml --axis x --delay 0.08 -o t.parquet
      dsest ingest mcap --manifest trials.csv --mapping map.toml -o trials.parquet
      dsest ingest rosbag expert_bag/ novice_bag/ -m map.toml --axis x --delay 0.08 -o t.parquet
    """
