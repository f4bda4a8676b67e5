"""Tracking one trial of ``dsest track``: its keys, its checks, its tracker's rows as a
tracks table, and its warnings (worded as ``dsest estimate`` words them).

Both jobs use these: the batch one (:mod:`dsest.jobs.track`) on a whole trial, the
follow one (:mod:`dsest.jobs.track_follow`) chunk by chunk.
"""

from __future__ import annotations

import functools
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
import pyarrow as pa

from dsest import provenance
from dsest.arrays import from_numpy, repeated
from dsest.errors import InputError
from dsest.estimators.derivative import NonUniformSampling
from dsest.estimators.diagnostics import movement_cycles, null_warning, trial_flags
from dsest.estimators.models import model_of
from dsest.estimators.tracker import GridRows, TrialTracker
from dsest.ingest import schema
from dsest.jobs.estimate import flag_warnings
from dsest.jobs.track_config import (
    OPTIONAL,
    OPTIONAL_KB,
    REQUIRED,
    SIGNALS,
    TrackConfig,
    TrialTrack,
)

__all__ = [
    "TrialKeys",
    "check_truths",
    "concat_rows",
    "motion_warnings",
    "null_track_warnings",
    "read_columns",
    "signals_of",
    "track_metadata",
    "track_trial",
    "tracked_rows",
    "tracks_table",
]


@dataclass(frozen=True)
class TrialKeys:
    """The per-trial columns copied to every track row."""

    trial_id: str
    axis: str
    delay_s: float
    k0_nominal: float | None
    repeat: int | None
    k0_schedule: str | None = None

    @classmethod
    def of(cls, table: pa.Table) -> TrialKeys:
        def first(name: str) -> Any:
            return table.column(name)[0].as_py() if name in table.column_names else None

        return cls(
            trial_id=str(first("trial_id")),
            axis=first("axis"),
            delay_s=float(first("delay_s")),
            k0_nominal=first("k0_nominal"),
            repeat=first("repeat"),
            k0_schedule=first("k0_schedule"),
        )


@functools.lru_cache(maxsize=32)
def _tiled_strings(names: tuple[str, ...], repeats: int) -> pa.Array:
    """``names`` repeated ``repeats`` times as one string array (cached: trials share it)."""
    data = [n.encode() for n in names]
    lengths = np.tile(np.array([len(d) for d in data], dtype=np.int32), repeats)
    offsets = np.zeros(lengths.size + 1, dtype=np.int32)
    np.cumsum(lengths, out=offsets[1:])
    return pa.StringArray.from_buffers(
        lengths.size, pa.py_buffer(offsets), pa.py_buffer(b"".join(data) * repeats)
    )


def tracks_table(keys: TrialKeys, rows: GridRows, config: TrackConfig) -> pa.Table:
    """The tracks-schema rows of one trial's grid rows (t-major, one row per method)."""
    m = len(config.methods)
    n = rows.size * m
    columns = [
        repeated(keys.trial_id, pa.string(), n),
        repeated(keys.axis, pa.string(), n),
        repeated(keys.delay_s, pa.float64(), n),
        repeated(keys.k0_nominal, pa.float64(), n),
        repeated(keys.repeat, pa.int64(), n),
        _tiled_strings(tuple(config.methods), rows.size),
        repeated(config.estimator, pa.string(), n),
        repeated(config.horizon_s, pa.float64(), n),
        from_numpy(np.repeat(rows.t, m)),
        from_numpy(rows.k_hat.T.ravel(), nan_is_null=True),
        from_numpy(np.repeat(rows.k0_true, m), nan_is_null=True),
        from_numpy(np.repeat(rows.k_ref, m), nan_is_null=True),
    ]
    if model_of(config.model).track_columns:  # kb: b_hat, b_ref, b_true
        none = np.full(rows.size, np.nan)
        columns += [
            from_numpy(
                rows.b_hat.T.ravel() if rows.b_hat is not None else np.full(n, np.nan),
                nan_is_null=True,
            ),
            from_numpy(np.repeat(none if rows.b_ref is None else rows.b_ref, m), nan_is_null=True),
            from_numpy(
                np.repeat(none if rows.b_true is None else rows.b_true, m), nan_is_null=True
            ),
        ]
    columns += [
        # A diagnostic: to the millisecond, which also lets Parquet compress it.
        from_numpy(np.round(rows.memory_s.T.ravel(), 3)),
        from_numpy(rows.stale_s.T.ravel(), nan_is_null=True),
        repeated(keys.k0_schedule, pa.string(), n),
    ]
    return pa.Table.from_arrays(columns, schema=config.schema)


def signals_of(table: pa.Table) -> dict[str, np.ndarray | None]:
    """The signals of one trial's ``table`` as arrays (None for one it leaves unrecorded)."""
    return {
        name: schema.signal_array(table, name) if schema.has_signal(table, name) else None
        for name in SIGNALS
        if name in table.column_names
    }


def check_truths(table: pa.Table, file: str, trial: str) -> None:
    """The per-sample truths (``k0_true``, and ``b_true`` when read): all null or finite."""
    for column in ("k0_true", "b_true"):
        _check_truth(table, file, trial, column)


def _check_truth(table: pa.Table, file: str, trial: str, column: str) -> None:
    if column not in table.column_names:
        return
    data = table.column(column)
    if data.null_count == len(data):
        return
    if data.null_count:
        raise InputError(f"{data.null_count} null value(s)", file=file, trial=trial, column=column)
    values = schema.signal_array(table, column)
    bad = ~np.isfinite(values)
    if bad.any():
        i = int(np.flatnonzero(bad)[0])
        raise InputError(
            f"non-finite value {values[i]} at row {i} of the trial",
            file=file,
            trial=trial,
            column=column,
        )


def read_columns(names: list[str], config: TrackConfig) -> list[str]:
    """The columns to read from an input with columns ``names``."""
    skip = () if config.wants_reference(names) else ("x2", "f2")
    tracked = model_of(config.model).track_columns
    optional = OPTIONAL + tuple(c for c in OPTIONAL_KB if c in tracked)
    return list(REQUIRED) + [c for c in optional if c in names and c not in skip]


def tracked_rows(
    tracker: TrialTracker,
    signals: dict[str, np.ndarray | None],
    file: str,
    trial: str,
    finish: bool = False,
) -> GridRows:
    """``tracker.update(signals)`` (or ``tracker.finish()``), a non-uniform sampling of a kb
    track's velocities raised as the trial's :class:`InputError` on ``t``."""
    try:
        with np.errstate(all="ignore"):
            return tracker.finish() if finish else tracker.update(signals)
    except NonUniformSampling as exc:
        raise InputError(str(exc), file=file, trial=trial, column="t") from None


def concat_rows(parts: list[GridRows]) -> GridRows:
    """The grid rows of consecutive chunks of one trial as one :class:`GridRows`."""
    if len(parts) == 1:
        return parts[0]

    def cat(name: str, axis: int) -> np.ndarray:
        return np.concatenate([getattr(p, name) for p in parts], axis=axis)

    def optional(name: str, axis: int) -> np.ndarray | None:
        return None if getattr(parts[0], name) is None else cat(name, axis)

    return GridRows(
        t=cat("t", 0),
        k_hat=cat("k_hat", 1),
        memory_s=cat("memory_s", 1),
        stale_s=cat("stale_s", 1),
        k0_true=cat("k0_true", 0),
        k_ref=cat("k_ref", 0),
        b_hat=optional("b_hat", 1),
        b_ref=optional("b_ref", 0),
        b_true=optional("b_true", 0),
    )


def track_trial(table: pa.Table, file: str, config: TrackConfig) -> TrialTrack:
    """Track one whole trial: its tracks table and its warnings (null tracks, motion flags)."""
    present = tuple(c for c in schema.NAMES if c in table.column_names)
    schema.validate_trial(table, file, required=present)
    keys = TrialKeys.of(table)
    check_truths(table, file, keys.trial_id)
    signals = signals_of(table)
    t = signals["t"]
    assert t is not None
    config.check_grid(float(t[-1] - t[0]), file, keys.trial_id)
    tracker = config.tracker(keys.delay_s, keys.axis, file, keys.trial_id)
    rows = tracked_rows(tracker, signals, file, keys.trial_id)
    if model_of(config.model).uses_velocity:  # the centred velocities' last samples
        rows = concat_rows([rows, tracked_rows(tracker, signals, file, keys.trial_id, finish=True)])
    x2_hat = signals["x2_hat"]
    assert x2_hat is not None
    messages = null_track_warnings(
        keys.trial_id, config, rows.size, np.count_nonzero(np.isfinite(rows.k_hat), axis=1)
    )
    messages += motion_warnings(
        keys.trial_id, config.methods, x2_hat, keys.delay_s, float(t[-1] - t[0])
    )
    return tracks_table(keys, rows, config), messages


def null_track_warnings(
    trial_id: str, config: TrackConfig, times: int, estimated: Sequence[int] | np.ndarray
) -> list[str]:
    """The warnings of a trial whose track is null throughout, per method, worded as
    ``dsest estimate`` words a null estimate (:func:`~dsest.estimators.diagnostics.
    null_warning`). ``times``: the output times of the trial; ``estimated``: per method of
    ``config.methods``, how many of them have a k_hat."""
    return [
        null_warning(
            trial_id,
            method,
            f"k_hat(t) is null at all {times} output times: "
            "its regressor never reached the excitation threshold "
            f"min_excitation_m = {config.min_excitation_m:g} m (--min-excitation):"
            " too little motion",
        )
        for method, n in zip(config.methods, estimated, strict=True)
        if times and not n
    ]


def motion_warnings(
    trial_id: str, methods: Sequence[str], x2_hat: np.ndarray, delay_s: float, duration_s: float
) -> list[str]:
    """The warnings of ``dsest estimate``'s motion flags of a trial (``low_excitation``,
    ``delay_vs_duration``: :func:`~dsest.estimators.diagnostics.trial_flags` on the whole
    trial's ``x2_hat``, m), one line per method, in its wording
    (:func:`dsest.jobs.estimate.flag_warnings`)."""
    with np.errstate(all="ignore"):
        motion = movement_cycles(x2_hat)
    flags = ",".join(
        trial_flags(
            None,
            cycles=motion.count,
            range_m=motion.range_m,
            delay_s=delay_s,
            duration_s=duration_s,
        )
    )
    return flag_warnings(
        {
            "trial_id": trial_id,
            "method": method,
            "flags": flags,
            "cycles": motion.count,
            "disp_range_m": motion.range_m,
            "delay_s": delay_s,
            "duration_s": duration_s,
        }
        for method in methods
    )


def track_metadata(
    source_prov: dict[str, Any] | None,
    command: str,
    config: TrackConfig,
    inputs: list[dict[str, Any]],
    follow: bool,
) -> dict[bytes, bytes]:
    """The key-value metadata of a tracks file: the source's provenance and this step."""
    step = provenance.step("track", command, config.record(follow), inputs)
    return provenance.encode(provenance.extend(source_prov, "tracks", step))
