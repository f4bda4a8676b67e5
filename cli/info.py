"""``dsest info``."""

from __future__ import annotations

import json

import click

from dsest.cli.common import handle_errors, settings, verbosity_options
from dsest.errors import InputError

__all__ = ["info"]


@click.command()
@click.argument("files", nargs=-1, required=True, metavar="FILE|DATASET…")
@click.option(
    "--json",
    "as_json",
    is_flag=True,
    help='Print one JSON document ({"files": [...]}, and "datasets": [...] '
    "for folders and globs) instead of text.",
)
@verbosity_options
@handle_errors
def info(files: tuple[str, ...], as_json: bool) -> None:
    """Say what each FILE holds and how it was made, and what each DATASET holds.

    FILE is a trials, results or tracks file (Parquet, Arrow IPC file or stream;
    '-' for stdin). For each: its kind (told by its columns), rows, trials, the
    conditions (axis x k0_nominal x delay_s, with the number of trials in each),
    the columns with their types and units, the file's SHA-256, and its
    provenance: every command that led to it, oldest first, with its command
    line, its seed and key settings, and each input with its SHA-256 (compare it
    with the sha256 of that input's own 'dsest info').

    \b
    Examples:
      dsest info results.parquet            # the chain back to the simulator's seed
      dsest info -v results.parquet         # every setting of every step
      dsest info trials.parquet results.parquet tracks.parquet
      dsest estimate trials.parquet -o - | dsest info -
      dsest info --json results.parquet | jq '.files[0].steps[0].config.seed'

    A DATASET is a folder (searched recursively, hive-partitioned as in
    study/subject=S01/session=3/trials.parquet) or a quoted glob. For each: its
    root and number of files, the partition keys with their type and values
    (count and the first few), per kind of file (trials, results, tracks) the
    files, trials and rows in total, and one line per file (path below the
    root, kind, trials, rows). Only the files' schemas and trial ids are read.

    \b
      dsest info study/                     # a study: keys, kinds, one line per file
      dsest info results/ --json | jq '.datasets[0].keys'
      dsest info 'study/site=A/**/*.parquet' trials.parquet

    A FILE that is not a table (or is damaged) exits 3 naming it; nothing is
    printed then. A file of a DATASET that cannot be read is listed as a
    problem, the others are described, and the command exits 3.
    """
    if sum(1 for f in files if f == "-") > 1:
        raise click.BadParameter("'-' (stdin) can be given only once", param_hint="FILE")
    from dsest.dataset import is_dataset  # numpy, pyarrow: not for --help
    from dsest.jobs.info import describe, format_text, to_json  # numpy, pyarrow: not for --help
    from dsest.jobs.info_dataset import (  # numpy, pyarrow: not for --help
        dataset_json,
        describe_dataset,
        format_dataset_text,
    )
    from dsest.tableio import open_source  # numpy, pyarrow: not for --help

    described = []
    datasets = []
    texts = []
    verbose = settings().verbose
    for name in files:
        if is_dataset(name):
            summary = describe_dataset(name)
            datasets.append(summary)
            texts.append(format_dataset_text(summary))
            continue
        with open_source(name) as source:
            described.append(describe(source))
        texts.append(format_text(described[-1], verbose))
    if as_json:
        document = to_json(described)
        if datasets:
            document["datasets"] = [dataset_json(d) for d in datasets]
        click.echo(json.dumps(document, indent=1, allow_nan=False))
    else:
        click.echo("\n\n".join(texts))
    bad = [(d, len(d.problems)) for d in datasets if d.problems]
    if bad:
        d, n = bad[0]
        raise InputError(
            f"{n} of {d.files} files could not be read (listed as problems above)", file=d.source
        )
