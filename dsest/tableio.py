"""Reading and writing dsest tables: Parquet on disk, an Arrow IPC stream through a pipe.

A reader sniffs the format from the magic bytes, so a Parquet file, an Arrow IPC
file or an Arrow IPC stream works anywhere, and ``-`` means stdin / stdout.

Writers are atomic: a file is written to a hidden temporary file in the
destination folder and renamed over the destination only when complete, so a
failed or interrupted run leaves no partial file and never clobbers a good one.
Binary is never written to a terminal.

This module is the public face; each job has its own module:

* :mod:`dsest.tableformat`: the formats, sniffed (input) or by extension (output);
* :mod:`dsest.tableread`: opening an input and reading it trial by trial;
* :mod:`dsest.pinnedfile`: one open file for the samples, the metadata and the SHA-256,
  and the "modified while being read" check (:class:`FileIdentity`);
* :mod:`dsest.tablewrite`: the writers (:class:`TableSink`, :func:`write_table`);
* :mod:`dsest.outputs`: an output refused before any work (:func:`check_output`);
* :mod:`dsest.liveinput`: following a pipe or a growing file (``--follow``).
"""

from __future__ import annotations

from dsest.liveinput import LiveInput, PrefixedInput, open_live
from dsest.outputs import MIN_FREE_BYTES, check_not_terminal, check_output, check_writable
from dsest.pinnedfile import MODIFIED, FileIdentity
from dsest.tableformat import (
    EXTENSIONS,
    KIND_FORMATS,
    STDIO,
    Format,
    OutputFormat,
    output_format,
    sniff,
)
from dsest.tableread import (
    TRIAL_KEY,
    TableSource,
    open_source,
    row_group_values,
    split_trials,
    trial_runs,
)
from dsest.tablewrite import ParquetOptions, TableSink, write_table

__all__ = [
    "EXTENSIONS",
    "KIND_FORMATS",
    "MIN_FREE_BYTES",
    "MODIFIED",
    "STDIO",
    "TRIAL_KEY",
    "FileIdentity",
    "Format",
    "LiveInput",
    "OutputFormat",
    "ParquetOptions",
    "PrefixedInput",
    "TableSink",
    "TableSource",
    "check_not_terminal",
    "check_output",
    "check_writable",
    "open_live",
    "open_source",
    "output_format",
    "row_group_values",
    "sniff",
    "split_trials",
    "trial_runs",
    "write_table",
]
