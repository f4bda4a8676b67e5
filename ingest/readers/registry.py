"""The registry of log readers: format name -> the factory of its :class:`Reader`.

Each reader is a module with one function that satisfies :class:`Reader`::

    read(path: Path, source: SourceSpec) -> dict[str, Series]

that returns every channel the mapping ``source`` names (already resolved for
the trial's axis): timestamps in seconds on the source's clock and values in SI
units. :data:`READERS` maps each format name to a :data:`ReaderFactory` (as the
``mcap`` package's ``DecoderFactory`` gives a decoder) that imports its module only
when it is called, so reading CSV never imports the MCAP, MATLAB or rosbag libraries.
:func:`reader_for` picks the reader by format name. Adding a log format is one module
with its ``read``, one factory registered in :data:`READERS`, and its test. (The registry
is not the package's ``__init__``: the readers import their package, so it may not import
them.)
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from pathlib import Path
from typing import TYPE_CHECKING, Protocol

if TYPE_CHECKING:
    from dsest.ingest.mapping import SourceSpec
    from dsest.ingest.readers.base import Series

__all__ = ["READERS", "Reader", "ReaderFactory", "reader_for"]


class Reader(Protocol):
    """A log format's ``read``: every channel of ``source`` from the file at ``path``."""

    def __call__(self, path: Path, source: SourceSpec) -> dict[str, Series]: ...


#: Makes the :class:`Reader` of one format, importing its module on the first call.
ReaderFactory = Callable[[], Reader]


def _csv() -> Reader:
    from dsest.ingest.readers import csv  # start-up time: polars only when CSV is read

    return csv.read


def _mcap() -> Reader:
    from dsest.ingest.readers import mcap  # start-up time: the mcap library only when read

    return mcap.read


def _mat() -> Reader:
    from dsest.ingest.readers import mat  # start-up time: scipy.io only when read

    return mat.read


def _rosbag() -> Reader:
    from dsest.ingest.readers import rosbag  # start-up time: rosbags (an extra) only when read

    return rosbag.read


#: Format name -> the factory of its reader.
READERS: Mapping[str, ReaderFactory] = {
    "csv": _csv,
    "mcap": _mcap,
    "mat": _mat,
    "rosbag": _rosbag,
}


def reader_for(fmt: str) -> Reader:
    """The ``read`` function of the reader for format ``fmt`` (a key of :data:`READERS`)."""
    try:
        factory = READERS[fmt]
    except KeyError:
        raise ValueError(f"no reader for format {fmt!r}; known: {', '.join(READERS)}") from None
    return factory()
