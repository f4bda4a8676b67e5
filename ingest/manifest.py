"""Which log files make which trial: a manifest CSV, or the files of one trial.

A manifest has one row per trial::

    trial_id,expert,novice,axis,delay_s,k0_nominal,repeat,novice_offset_s
    x-k060-d080-r00,logs/x-k060-d080-r00_expert.csv,logs/x-k060-d080-r00_novice.csv,x,0.08,60,0,0.0123

Columns:

- ``trial_id`` (required, unique);
- one column per mapping source, named by the source's ``name`` (default its
  role), holding that source's file; relative paths resolve against the
  manifest's folder;
- ``axis`` (``x``/``y``), ``delay_s`` (seconds, or ``auto`` to estimate it),
  ``k0_nominal`` (N/m), ``repeat`` (integer): empty cells and missing columns
  take the command-line value (``--axis``, ``--delay``, ``--k0``, ``--repeat``);
- ``<source>_offset_s``: this trial's clock offset of that source (s, added to
  its timestamps to put them on the expert clock), replacing the mapping's
  ``time.offset_s``;
- ``start_s`` / ``end_s``: cut the trial out of longer logs (expert clock, s);
- ``select``: the samples of this trial that carry the stiffness (an expression of
  docs/estimators.md, e.g. ``x2 > 0``), replacing the mapping's ``select``.

Any other column is an error, so a misspelt column is not silently ignored.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field, replace
from pathlib import Path

from dsest.errors import ConfigError, InputError, excerpt
from dsest.ingest.guards import clip
from dsest.ingest.mapping import LogMapping
from dsest.ingest.schema import AXES

__all__ = [
    "AUTO",
    "ManifestEntry",
    "TrialDefaults",
    "read_manifest",
    "single_trial",
]

AUTO = "auto"

#: Makes the error of a problem (its text) with one cell or option.
_Fail = Callable[[str], Exception]
#: The :data:`_Fail` of a column (or option) by its name.
_FailFor = Callable[[str], _Fail]


@dataclass(frozen=True)
class TrialDefaults:
    """Per-trial values given on the command line (fill empty manifest cells).

    ``delay_s`` is a number of seconds, ``"auto"`` or None.
    """

    axis: str | None = None
    delay_s: float | str | None = None
    k0_nominal: float | None = None
    repeat: int | None = None


@dataclass(frozen=True)
class ManifestEntry:
    """One trial to ingest: identity, conditions, files per source and clock offsets.

    ``delay_s`` None means: estimate the delay from the data; the nominal delay
    (what the manifest or ``--delay`` said, if anything numeric) is
    ``delay_nominal_s``; ``manifest`` is the file that gave the entry, if any.
    """

    trial_id: str
    axis: str
    delay_s: float | None
    delay_nominal_s: float | None
    k0_nominal: float | None
    repeat: int | None
    files: dict[str, Path]
    offsets: dict[str, float] = field(default_factory=dict)
    window: tuple[float | None, float | None] = (None, None)
    #: The manifest the entry comes from (None: files and options of the command line).
    manifest: Path | None = None
    #: The row's ``select`` (the samples that carry the stiffness; None: the mapping's).
    select: str | None = None


def _columns(mapping: LogMapping) -> tuple[tuple[str, ...], tuple[str, ...]]:
    required = ("trial_id", *mapping.names)
    optional = (
        "axis",
        "delay_s",
        "k0_nominal",
        "repeat",
        "start_s",
        "end_s",
        "select",
        *(f"{n}_offset_s" for n in mapping.names),
    )
    return required, optional


def _number(text: str, what: str, fail: _Fail) -> float:
    try:
        value = float(text)
    except ValueError:
        raise fail(f"is {excerpt(text)}, not a number") from None
    if not math.isfinite(value):
        raise fail(f"is {excerpt(text)}; must be finite")
    return value


def _delay(value: float | str | None, fail: _Fail) -> tuple[float | None, float | None]:
    """(delay to use or None = estimate, nominal delay) from a cell or option value."""
    if value is None:
        raise fail("is missing: give delay_s (seconds or auto) or --delay")
    if isinstance(value, str):
        if value.strip().lower() == AUTO:
            return None, None
        value = _number(value, "delay_s", fail)
    if value < 0:
        raise fail(f"is {value:g}; must be >= 0 s")
    return float(value), float(value)


def _finish(
    trial_id: str,
    axis: str | None,
    delay: float | str | None,
    k0: float | None,
    repeat: int | None,
    files: dict[str, Path],
    offsets: dict[str, float],
    window: tuple[float | None, float | None],
    delay_auto: bool,
    fail_for: _FailFor,
) -> ManifestEntry:
    if axis is None:
        raise fail_for("axis")("is missing: give an axis column or --axis")
    if axis not in AXES:
        raise fail_for("axis")(f"is {excerpt(axis)}; expected one of {', '.join(AXES)}")
    used, nominal = _delay(delay, fail_for("delay_s"))
    if delay_auto:
        used = None
    return ManifestEntry(trial_id, axis, used, nominal, k0, repeat, files, offsets, window)


def read_manifest(
    path: str | Path, mapping: LogMapping, defaults: TrialDefaults = TrialDefaults()
) -> list[ManifestEntry]:
    """The trials of a manifest CSV (see module docstring), in file order.

    ``defaults.delay_s == "auto"`` estimates every trial's delay and keeps the
    manifest's ``delay_s`` as the nominal value. Raises :class:`InputError`
    naming the manifest, the trial and the column for any bad cell, unknown
    column, duplicate trial id or missing file.
    """
    import polars as pl  # start-up time: polars only when a manifest is read

    path = Path(path)
    name = str(path)
    if not path.is_file():
        raise InputError("no such manifest file", file=name)
    try:
        frame = pl.read_csv(path, infer_schema=False)
    except pl.exceptions.NoDataError as exc:
        raise InputError("the manifest is empty", file=name) from exc
    except (pl.exceptions.PolarsError, OSError) as exc:
        lines = str(exc).strip().splitlines()
        raise InputError(
            f"not a readable CSV file: {excerpt(lines[0] if lines else str(exc))}", file=name
        ) from exc
    required, optional = _columns(mapping)
    for column in frame.columns:
        if column not in required + optional:
            raise InputError(
                f"unknown manifest column; expected {', '.join(required)} and "
                f"optionally {', '.join(optional)}",
                file=name,
                column=clip(column),
            )
    for column in required:
        if column not in frame.columns:
            what = (
                "the trial id"
                if column == "trial_id"
                else f"the file of source {column!r} of the mapping"
            )
            raise InputError(f"missing manifest column ({what})", file=name, column=column)
    if frame.height == 0:
        raise InputError("the manifest has no trials", file=name)
    folder = path.parent
    delay_auto = defaults.delay_s == AUTO
    trials: list[ManifestEntry] = []
    seen: dict[str, int] = {}
    for i, row in enumerate(frame.iter_rows(named=True)):
        tid = row["trial_id"]
        row_no = i + 1

        def fail_for(column: str, tid: str | None = tid, row_no: int = row_no) -> _Fail:
            def fail(problem: str) -> InputError:
                return InputError(
                    f"{problem} (manifest row {row_no})",
                    file=name,
                    trial=None if tid is None else clip(tid),
                    column=column,
                )

            return fail

        if tid is None or not tid.strip():
            raise InputError(
                f"empty trial_id (manifest row {row_no})", file=name, column="trial_id"
            )
        if tid in seen:
            raise fail_for("trial_id")(f"duplicate trial id (also in row {seen[tid]})")
        seen[tid] = row_no
        files: dict[str, Path] = {}
        for source in mapping.names:
            cell = row[source]
            if cell is None or not cell.strip():
                raise fail_for(source)("no file given for this source")
            file = Path(cell.strip())
            file = file if file.is_absolute() else folder / file
            if not mapping.source(source).log_exists(file):
                raise fail_for(source)(f"no such file {excerpt(str(file))}")
            files[source] = file
        offsets: dict[str, float] = {}
        for source in mapping.names:
            col = f"{source}_offset_s"
            if row.get(col) is not None:
                offsets[source] = _number(row[col], col, fail_for(col))
        start, end = (
            None if row.get(c) is None else _number(row[c], c, fail_for(c))
            for c in ("start_s", "end_s")
        )
        window = (start, end)
        if window[0] is not None and window[1] is not None and window[1] <= window[0]:
            raise fail_for("end_s")(f"is {window[1]:g} s, not after start_s {window[0]:g} s")
        axis = row.get("axis") if row.get("axis") is not None else defaults.axis
        delay = row.get("delay_s") if row.get("delay_s") is not None else defaults.delay_s
        k0 = defaults.k0_nominal
        if row.get("k0_nominal") is not None:
            k0 = _number(row["k0_nominal"], "k0_nominal", fail_for("k0_nominal"))
        repeat = defaults.repeat
        if row.get("repeat") is not None:
            text = row["repeat"].strip()
            try:
                repeat = int(text)
            except ValueError:
                raise fail_for("repeat")(f"is {excerpt(text)}, not an integer") from None
        entry = _finish(
            tid.strip(),
            axis.strip() if axis else axis,
            delay,
            k0,
            repeat,
            files,
            offsets,
            window,
            delay_auto,
            fail_for,
        )
        cell = row.get("select")
        select = cell.strip() if isinstance(cell, str) else None
        trials.append(replace(entry, manifest=path, select=select or None))
    return trials


def single_trial(
    files: Sequence[str | Path],
    mapping: LogMapping,
    defaults: TrialDefaults,
    trial_id: str | None = None,
) -> ManifestEntry:
    """One trial from files given on the command line, one per mapping source in order.

    Raises :class:`ConfigError` (a usage error) for a wrong number of files or a
    missing ``--axis``/``--delay``, :class:`InputError` for a missing file.
    """
    names = mapping.names
    if len(files) != len(names):
        raise ConfigError(
            f"the mapping has {len(names)} source(s) ({', '.join(names)}), so "
            f"give {len(names)} file(s) in that order; got {len(files)}",
            key="files",
        )
    paths = {n: Path(f) for n, f in zip(names, files, strict=True)}
    for n, p in paths.items():
        if not mapping.source(n).log_exists(p):
            raise InputError(f"no such file (source {n!r})", file=str(p))
    tid = trial_id or paths[names[0]].stem

    def fail_for(column: str) -> _Fail:
        def fail(problem: str) -> ConfigError:
            return ConfigError(problem, key=column)

        return fail

    return _finish(
        tid,
        defaults.axis,
        defaults.delay_s,
        defaults.k0_nominal,
        defaults.repeat,
        paths,
        {},
        (None, None),
        defaults.delay_s == AUTO,
        fail_for,
    )
