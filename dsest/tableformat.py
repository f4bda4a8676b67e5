"""The table formats dsest reads and writes: an input's format sniffed from its magic
bytes (a Parquet file, an Arrow IPC file or an Arrow IPC stream works anywhere), an
output's chosen by its extension; ``-`` means stdin / stdout (an Arrow IPC stream)."""

from __future__ import annotations

from pathlib import Path
from typing import Literal

from dsest.errors import ConfigError

Format = Literal["parquet", "arrow_file", "arrow_stream"]
OutputFormat = Literal["parquet", "arrow_file", "arrow_stream", "csv", "mat"]
STDIO = "-"

_PARQUET_MAGIC = b"PAR1"
_ARROW_FILE_MAGIC = b"ARROW1"
_STREAM_CONTINUATION = b"\xff\xff\xff\xff"


def sniff(head: bytes) -> Format | None:
    """The table format whose magic bytes start ``head`` (at least 8 bytes), or None."""
    if head.startswith(_PARQUET_MAGIC):
        return "parquet"
    if head.startswith(_ARROW_FILE_MAGIC):
        return "arrow_file"
    if head.startswith(_STREAM_CONTINUATION) and len(head) >= 8:
        return "arrow_stream"
    return None


#: Output formats by file extension; ``-`` is an Arrow IPC stream on stdout.
EXTENSIONS: dict[str, OutputFormat] = {
    ".parquet": "parquet",
    ".arrow": "arrow_file",
    ".ipc": "arrow_file",
    ".csv": "csv",
    ".mat": "mat",
}
#: What each kind of table may be written as: trials are long (one row per sample) and
#: go to Parquet or Arrow; results and tracks are flat tables that also go to CSV and
#: MATLAB.
KIND_FORMATS: dict[str, tuple[OutputFormat, ...]] = {
    "trials": ("parquet", "arrow_file", "arrow_stream"),
    "results": ("parquet", "arrow_file", "arrow_stream", "csv", "mat"),
    "tracks": ("parquet", "arrow_file", "arrow_stream", "csv", "mat"),
}


def output_format(dest: str | Path, kind: str = "results") -> OutputFormat:
    """The format an output is written in, chosen by its extension (ConfigError if none)."""
    allowed = KIND_FORMATS[kind]
    if str(dest) == STDIO:
        return "arrow_stream"
    fmt = EXTENSIONS.get(Path(dest).suffix.lower())
    if fmt is None or fmt not in allowed:
        names = ", ".join(e for e, f in EXTENSIONS.items() if f in allowed)
        raise ConfigError(
            f"cannot tell the format of {str(dest)!r} from its extension; "
            f"a {kind} file is written as {names} (or - for an Arrow IPC "
            "stream on stdout)",
            key="output",
        )
    return fmt


__all__ = [
    "EXTENSIONS",
    "KIND_FORMATS",
    "STDIO",
    "Format",
    "OutputFormat",
    "output_format",
    "sniff",
]
