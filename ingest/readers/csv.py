"""CSV logs (H-MAN MATLAB/.NET loggers, HEBI exports), read with polars.

One time column and one column per channel; the needed columns are parsed as
float64 directly (fast path). When that fails, the offending column is read
again as text to name the first value that is not a number. Empty cells,
non-finite values, duplicate timestamps and timestamps that go backwards are
errors that name the file, the mapping key and the row.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import polars as pl

from dsest.errors import InputError, excerpt
from dsest.ingest.guards import name_list
from dsest.ingest.mapping import SourceSpec
from dsest.ingest.readers.base import Series, check_times, check_values

__all__ = [
    "read",
]


def _options(source: SourceSpec) -> dict[str, Any]:
    return {
        "separator": source.options.get("delimiter", ","),
        "comment_prefix": source.options.get("comment"),
        "skip_rows": source.options.get("skip_rows", 0),
    }


def _row(i: int) -> str:
    return f"data row {i + 1}"


def _header(path: Path, source: SourceSpec) -> list[str]:
    try:
        return pl.read_csv(path, n_rows=0, infer_schema=False, **_options(source)).columns
    except pl.exceptions.NoDataError as exc:
        raise InputError("the CSV file is empty", file=path) from exc
    except (pl.exceptions.PolarsError, OSError) as exc:
        raise InputError(f"cannot read the CSV header: {_first_line(exc)}", file=path) from exc


def _check_columns(path: Path, source: SourceSpec, wanted: dict[str, str]) -> None:
    """Raise an InputError naming the first mapped column that the header lacks."""
    header = _header(path, source)
    for column, key in wanted.items():
        if column not in header:
            shown = name_list(header)
            raise InputError(
                f"mapping key {key}: no column {column!r} in the file (columns: {shown})", file=path
            )


def _first_line(exc: BaseException) -> str:
    """The first line of a library's error message, as a short escaped excerpt (polars
    quotes the file's content in its messages)."""
    lines = str(exc).strip().splitlines()
    return excerpt(lines[0]) if lines else type(exc).__name__


def _diagnose(
    path: Path, source: SourceSpec, columns: dict[str, str], exc: BaseException
) -> InputError:
    """Find the first value that is not a number in one of ``columns`` (name -> mapping key)."""
    for column, key in columns.items():
        try:
            text = pl.read_csv(
                path, columns=[column], schema_overrides={column: pl.String}, **_options(source)
            ).to_series()
        except (pl.exceptions.PolarsError, OSError):
            continue
        parsed = text.cast(pl.Float64, strict=False)
        bad = (parsed.is_null() & text.is_not_null()).arg_true()
        if len(bad):
            i = int(bad[0])
            return InputError(
                f"mapping key {key}: column {column!r} has a value that is not a "
                f"number, {excerpt(str(text[i]))}, at {_row(i)}",
                file=path,
            )
    return InputError(f"cannot parse the CSV file: {_first_line(exc)}", file=path)


def read(path: Path, source: SourceSpec) -> dict[str, Series]:
    """Read the channels of ``source`` from the CSV file ``path`` (see module docstring)."""
    path = Path(path)
    if not path.is_file():
        raise InputError("no such file", file=path)
    assert source.time is not None and source.time.column is not None
    wanted: dict[str, str] = {source.time.column: source.time.key + ".column"}
    for spec in source.channels.values():
        assert spec.column is not None  # a CSV source's channels name columns
        wanted.setdefault(spec.column, spec.key + ".column")
    names = list(wanted)
    try:
        frame = pl.read_csv(
            path, columns=names, schema_overrides={c: pl.Float64 for c in names}, **_options(source)
        )
    except pl.exceptions.ColumnNotFoundError:
        frame = None
    except (
        pl.exceptions.ComputeError,
        pl.exceptions.InvalidOperationError,
        pl.exceptions.SchemaError,
    ) as exc:
        _check_columns(path, source, wanted)
        raise _diagnose(path, source, wanted, exc) from exc
    except pl.exceptions.NoDataError as exc:
        raise InputError("the CSV file is empty", file=path) from exc
    except (pl.exceptions.PolarsError, OSError) as exc:
        raise InputError(f"cannot read the CSV file: {_first_line(exc)}", file=path) from exc
    if frame is None:
        _check_columns(path, source, wanted)
        raise InputError("cannot read the CSV file's columns", file=path)  # pragma: no cover
    if any(frame[c].null_count() for c in names):
        # Blank lines at the end of the file read as rows of nulls: drop them.
        blank = frame.select(pl.all_horizontal(pl.all().is_null())).to_series()
        if blank.len() and blank[-1]:
            keep = int(blank.not_().arg_true()[-1]) + 1 if blank.not_().any() else 0
            frame = frame.head(keep)
    if frame.height == 0:
        raise InputError("the CSV file has a header but no data rows", file=path)
    for column, key in wanted.items():
        if frame[column].null_count():
            i = int(frame[column].is_null().arg_true()[0])
            raise InputError(
                f"mapping key {key}: column {column!r} is empty at {_row(i)}", file=path
            )
    raw_t = frame[source.time.column].to_numpy()
    t, _ = check_times(
        raw_t * source.time.seconds_per_unit, str(path), source.time.key, describe=_row
    )
    integers = _integer_columns(path, source, frame.height)
    out: dict[str, Series] = {}
    for name, spec in source.channels.items():
        assert spec.column is not None
        values = frame[spec.column].to_numpy()
        out[name] = Series(
            t,
            check_values(
                np.asarray(values, dtype=np.float64),
                spec,
                str(path),
                _row,
                integer=spec.column in integers,
            ),
        )
    return out


#: A CSV cell that holds an integer (no decimal point, no exponent).
_INTEGER = r"^\s*[+-]?[0-9]+\s*$"


def _integer_columns(path: Path, source: SourceSpec, rows: int) -> set[str]:
    """The columns of the channels that may not be integers (positions and forces without a
    ``scale``: :meth:`~dsest.ingest.mapping.ChannelSpec.integer_problem`) whose first
    ``rows`` cells are all written as integers. Read as text again: a float64 column
    cannot tell ``12`` from ``12.0``."""
    columns = sorted(
        {
            spec.column
            for spec in source.channels.values()
            if spec.column is not None and spec.integer_problem() is not None
        }
    )
    if not columns:
        return set()
    try:
        text = pl.read_csv(
            path,
            columns=columns,
            n_rows=rows,
            schema_overrides={c: pl.String for c in columns},
            **_options(source),
        )
    except (pl.exceptions.PolarsError, OSError) as exc:
        raise InputError(f"cannot read the CSV file: {_first_line(exc)}", file=path) from exc
    return {c for c in columns if text[c].str.contains(_INTEGER).all()}
