"""``dsest track``: a trials file in, a tracks file out (k_hat(t) per trial and method).

Two modes share one tracker (:class:`dsest.estimators.tracker.TrialTracker`):

* batch (:func:`track_file`): reads one trial (row group) at a time, tracks it
  and writes one row group per trial. With a Parquet output the rows are
  streamed into the temporary file as soon as the input's SHA-256 (hashed in a
  background thread) is known for the provenance; with ``-`` they are held
  until the input is fully read, so a bad trial never leaves partial output.
* follow (:func:`follow_stream`): reads an Arrow IPC stream as it arrives (a
  pipe, or a file a logger is still appending to) and writes the grid rows of
  every incoming batch at once, flushed, so a consumer sees k_hat(t) live.
"""

from __future__ import annotations

import functools
import math
import queue
import re
import sys
import threading
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import IO, Any

import numpy as np
import pyarrow as pa
import pyarrow.ipc as ipc

from dsest import provenance, tableio
from dsest.arrays import from_numpy, repeated
from dsest.errors import ConfigError, InputError
from dsest.estimators.defaults import DEFAULT_RATE_HZ as DEFAULT_RATE_HZ  # re-exported
from dsest.estimators.derivative import DEFAULT_VELOCITY_WINDOW_S, NonUniformSampling
from dsest.estimators.diagnostics import movement_cycles, null_warning, trial_flags
from dsest.estimators.methods import METHODS, OFFSETS
from dsest.estimators.nwls import DEFAULT_EPS_M
from dsest.estimators.recursive import DEFAULT_MIN_EXCITATION_M, DEFAULT_TAU_S
from dsest.estimators.robot import RobotDynamics
from dsest.estimators.tracker import GridRows, TrialTracker
from dsest.estimators.tracks_schema import tracks_schema
from dsest.ingest import guards, schema
from dsest.jobs.estimate import (
    check_model,
    flag_warnings,
    model_record,
    robot_of_axis,
    trial_total,
)
from dsest.parallel import ordered_map
from dsest.progress import Progress, no_progress

#: Columns a track reads; the others of OPTIONAL are read when present.
REQUIRED = (
    "trial_id",
    "axis",
    "delay_s",
    "k0_nominal",
    "repeat",
    "t",
    "x1",
    "f1",
    "x2_hat",
    "x1_tilde",
)
OPTIONAL = ("x2", "f2", "k0_true", "k0_schedule")
#: Read when present with ``model = "kb"`` only.
OPTIONAL_KB = ("b_true",)
_SIGNALS = ("t", "x1", "f1", "x2_hat", "x1_tilde", "x2", "f2", "k0_true", "b_true")
#: Signals a trial may leave unrecorded (all null).
_RECORDED = ("x2", "f2", "k0_true", "b_true")
#: Columns of a tracks row, in float64 words (the tracks schema, strings as pointers).
_GRID_COLUMNS = 16
#: What tracking one trial gives: its tracks (a table of the tracks schema) and its
#: warnings, in order (handed on by the caller, in trial order, from one thread).
TrialTrack = tuple[pa.Table, list[str]]


@dataclass(frozen=True)
class TrackConfig:
    """Parameters of a track run (stored in the provenance).

    Exactly one of ``tau_s`` (exponential forgetting, s; ``inf`` = running batch)
    and ``window_s`` (sliding window, s) is set. ``rate_hz`` is the output rate,
    ``eps_m`` the NWLS regularisation (m), ``min_excitation_m`` the dead-zone
    threshold of the regressor amplitude (m). ``idle_timeout_s`` (follow mode
    only): stop when a followed file has not grown for that long (None: wait).
    ``reference``: also track the reference fit on the novice's own sensors
    (``k_ref``; reads ``x2``, ``f2``); None = only when the input has no ``k0_true``.
    ``offsets``: ``start`` (the paper's form) or ``fit`` (the novice's rest position
    and the force bias fitted with k, as in ``dsest estimate``). ``model``: ``k``
    (stiffness) or ``kb`` (stiffness and damping, as ``dsest estimate --model kb``),
    with the velocities' centred differentiator over ``velocity_window_s`` seconds;
    ``robot``: ``(axis, RobotDynamics)`` pairs, the robots' own dynamics taken off the kb
    fits as ``dsest estimate --robot`` does (:func:`dsest.jobs.estimate.robot_dynamics`).
    """

    methods: tuple[str, ...] = METHODS
    tau_s: float | None = DEFAULT_TAU_S
    window_s: float | None = None
    rate_hz: float = DEFAULT_RATE_HZ
    eps_m: float = DEFAULT_EPS_M
    min_excitation_m: float = DEFAULT_MIN_EXCITATION_M
    jobs: int = 1
    idle_timeout_s: float | None = None
    reference: bool | None = None
    offsets: str = "start"
    model: str = "k"
    velocity_window_s: float = DEFAULT_VELOCITY_WINDOW_S
    robot: tuple[tuple[str, RobotDynamics], ...] | None = None

    def __post_init__(self) -> None:
        unknown = [m for m in self.methods if m not in METHODS]
        if unknown or not self.methods or len(set(self.methods)) != len(self.methods):
            raise ConfigError(
                f"unknown or repeated method(s) {', '.join(unknown) or '(none)'};"
                f" choose from {', '.join(METHODS)}",
                key="methods",
            )
        if (self.tau_s is None) == (self.window_s is None):
            raise ConfigError(
                "set either a forgetting time constant or a window length, not both", key="window_s"
            )
        if self.tau_s is not None and not self.tau_s > 0:
            raise ConfigError(
                f"must be a positive number of seconds (or inf), got {self.tau_s}", key="tau_s"
            )
        if self.window_s is not None and not self.window_s > 0:
            raise ConfigError(
                f"must be a positive number of seconds, got {self.window_s}", key="window_s"
            )
        if not (math.isfinite(self.rate_hz) and self.rate_hz > 0):
            raise ConfigError(
                f"must be a positive number of hertz, got {self.rate_hz}", key="rate_hz"
            )
        if not (math.isfinite(self.eps_m) and self.eps_m > 0):
            raise ConfigError(f"must be a positive number of metres, got {self.eps_m}", key="eps_m")
        if not (math.isfinite(self.min_excitation_m) and self.min_excitation_m >= 0):
            raise ConfigError(
                f"must be a number of metres >= 0, got {self.min_excitation_m}",
                key="min_excitation_m",
            )
        if self.jobs < 1:
            raise ConfigError(f"must be >= 1, got {self.jobs}", key="jobs")
        if self.idle_timeout_s is not None and not self.idle_timeout_s > 0:
            raise ConfigError(
                f"must be a positive number of seconds, got {self.idle_timeout_s}",
                key="idle_timeout_s",
            )
        if self.offsets not in OFFSETS:
            raise ConfigError(
                f"must be one of {', '.join(OFFSETS)}, got {self.offsets!r}", key="offsets"
            )
        check_model(self.model, self.velocity_window_s, self.robot)

    @property
    def estimator(self) -> str:
        return "ew" if self.window_s is None else "window"

    @property
    def horizon_s(self) -> float:
        return float(self.tau_s if self.window_s is None else self.window_s)

    def tracker(
        self,
        delay_s: float | None = None,
        axis: str | None = None,
        file: str = "",
        trial: str | None = None,
    ) -> TrialTracker:
        """A fresh tracker for one trial (``delay_s``: its one-way delay; ``axis``: its
        axis, for the robots' dynamics). Raises :class:`InputError` (``file``, ``trial``)
        when ``robot`` has no dynamics for the axis."""
        robot = robot_of_axis(self.robot, axis, file, trial)
        return TrialTracker(
            self.methods,
            estimator=self.estimator,
            horizon_s=self.horizon_s,
            rate_hz=self.rate_hz,
            eps_m=self.eps_m,
            min_excitation_m=self.min_excitation_m,
            offsets=self.offsets,
            delay_s=delay_s,
            model=self.model,
            velocity_window_s=self.velocity_window_s,
            robot=robot,
        )

    @property
    def schema(self) -> pa.Schema:
        """The tracks schema of this run (the damping columns only with ``kb``)."""
        return tracks_schema(self.model)

    def check_grid(self, span_s: float, file: str, trial: str) -> None:
        """Refuse an output grid over ``span_s`` seconds that cannot fit in memory.

        The grid holds ``span_s * rate_hz + 1`` times x methods rows of the tracks
        columns (float64); raises :class:`ConfigError` on ``rate_hz`` before allocating.
        """
        rows = (span_s * self.rate_hz + 1) * len(self.methods)
        need = guards.grid_bytes(rows, columns=_GRID_COLUMNS + 3 * (self.model == "kb"))
        problem = guards.memory_problem(
            need,
            f"the output grid of trial {trial!r} in {file} ({span_s:g} s at {self.rate_hz:g} Hz)",
        )
        if problem is not None:
            raise ConfigError(f"{problem}; lower the output rate", key="rate_hz")

    def record(self, follow: bool) -> dict[str, Any]:
        """The resolved configuration for the provenance (JSON-safe: inf as a string; the
        model's keys only with kb, so that a stiffness-only run records what it always did)."""

        def num(v):
            return None if v is None else (str(v) if math.isinf(v) else v)

        out = {
            "methods": list(self.methods),
            "estimator": self.estimator,
            "tau_s": num(self.tau_s),
            "window_s": num(self.window_s),
            "rate_hz": self.rate_hz,
            "eps_m": self.eps_m,
            "min_excitation_m": self.min_excitation_m,
            "jobs": self.jobs,
            "follow": follow,
            "idle_timeout_s": self.idle_timeout_s,
            "reference": self.reference,
            "offsets": self.offsets,
        }
        return {**out, **model_record(self.model, self.velocity_window_s, self.robot)}

    def wants_reference(self, names: list[str]) -> bool:
        """Whether to track ``k_ref`` for an input with columns ``names``."""
        if self.reference is None:
            return "k0_true" not in names and "x2" in names and "f2" in names
        return self.reference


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
        def first(name):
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
    if config.model == "kb":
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


def _signals(table: pa.Table) -> dict[str, np.ndarray | None]:
    return {
        name: schema.signal_array(table, name) if schema.has_signal(table, name) else None
        for name in _SIGNALS
        if name in table.column_names
    }


def _check_truths(table: pa.Table, file: str, trial: str) -> None:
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


def _columns(names: list[str], config: TrackConfig) -> list[str]:
    """The columns to read from an input with columns ``names``."""
    skip = () if config.wants_reference(names) else ("x2", "f2")
    optional = OPTIONAL + (OPTIONAL_KB if config.model == "kb" else ())
    return list(REQUIRED) + [c for c in optional if c in names and c not in skip]


def _tracked_rows(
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


def _track_trial(table: pa.Table, file: str, config: TrackConfig) -> TrialTrack:
    present = tuple(c for c in schema.NAMES if c in table.column_names)
    schema.validate_trial(table, file, required=present)
    keys = TrialKeys.of(table)
    _check_truths(table, file, keys.trial_id)
    signals = _signals(table)
    t = signals["t"]
    assert t is not None
    config.check_grid(float(t[-1] - t[0]), file, keys.trial_id)
    tracker = config.tracker(keys.delay_s, keys.axis, file, keys.trial_id)
    rows = _tracked_rows(tracker, signals, file, keys.trial_id)
    if config.model == "kb":
        rows = concat_rows(
            [rows, _tracked_rows(tracker, signals, file, keys.trial_id, finish=True)]
        )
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


def _metadata(
    source_prov: dict | None, command: str, config: TrackConfig, inputs: list[dict], follow: bool
) -> dict[bytes, bytes]:
    step = provenance.step("track", command, config.record(follow), inputs)
    return provenance.encode(provenance.extend(source_prov, "tracks", step))


def track_file(
    src: str | Path,
    dest: str | Path,
    config: TrackConfig,
    command: str,
    progress: Progress = no_progress,
    warn: Callable[[str], None] | None = None,
    stdin: IO[bytes] | None = None,
    stdout: IO[bytes] | None = None,
    *,
    tracked: Sequence[TrialTrack] | None = None,
    identity: tableio.FileIdentity | None = None,
) -> int:
    """Track every trial of ``src`` and write the tracks file ``dest``; returns the trial count.

    Reads one trial at a time. Memory is bounded by a few trials, plus for a
    ``-`` output or a stdin input the tracks held until the input is fully read
    (the provenance needs its SHA-256 first, and a stream never gets partial
    output). Any bad trial raises :class:`InputError` before ``dest`` is
    created or replaced. ``warn`` gets, in trial order once the output is written, the
    warnings ``dsest estimate`` gives: a method whose k_hat(t) is null throughout, and the
    motion flags (``low_excitation``, ``delay_vs_duration``). ``progress`` counts trials (their
    total when the file's footer says it). ``tracked``: the :data:`TrialTrack` of every
    trial of ``src`` (in file order), computed elsewhere (a study tracks the parts of a
    big file on several workers: :func:`track_row_groups`); ``src`` is then opened for
    its schema, provenance and SHA-256 only, and the output is the same. ``identity``:
    the :class:`~dsest.tableio.FileIdentity` of the file ``tracked`` was read from;
    :class:`InputError` if ``src`` is another version of it now.
    """
    tableio.check_output(dest, "tracks", inputs=[src], stdout=stdout)
    source = tableio.open_source(src, stdin=stdin)
    if identity is not None:
        source.check_identity(identity)
    schema.validate_schema(source.schema, source.name, required=REQUIRED)
    columns = _columns(source.schema.names, config)
    total = trial_total(source) if tracked is None else len(tracked)
    from_file = str(src) != tableio.STDIO
    output = _Output(
        dest,
        source,
        command,
        config,
        stdout,
        hashing=from_file,
        stream_early=from_file and str(dest) != tableio.STDIO,
    )
    warnings: list[str] = []
    with output:
        count = 0
        tracks = _tracked(source, columns, config) if tracked is None else tracked
        for table, messages in tracks:
            count += 1
            output.put(table)
            warnings += messages
            progress(count, total, "trials")
        if count == 0:
            raise InputError("no trials (the table has no rows)", file=source.name)
    if total != count:  # the count was not known: say what was done
        progress(count, count, "trials")
    # Given once the output is written: a refused run prints its one error line only.
    if warn is not None:
        for message in warnings:
            warn(message)
    return count


def track_row_groups(
    src: str | Path,
    config: TrackConfig,
    row_groups: range,
    identity: tableio.FileIdentity | None = None,
) -> tuple[list[TrialTrack], tableio.FileIdentity]:
    """Track the trials of the row groups ``row_groups`` of the Parquet file ``src``: a part
    of a file that a study splits across workers (:mod:`dsest.jobs.study`).

    Returns the :data:`TrialTrack` of those trials (its tracks, a table of
    ``config.schema``, and its warnings; in file order) and the
    :class:`~dsest.tableio.FileIdentity` of the file they were read from; the parts'
    outcomes, concatenated, are what :func:`track_file` takes as ``tracked`` (with that
    identity), and the output is that of the whole file tracked at once. The file is not
    hashed here (the process that gathers the parts hashes it, once). ``identity``: the
    version of the file the parts were cut from (:class:`InputError` if ``src`` is another
    one now). A bad trial raises :class:`InputError`.
    """
    with tableio.open_source(src, hashing=False) as source:
        if identity is not None:
            source.check_identity(identity)
        schema.validate_schema(source.schema, source.name, required=REQUIRED)
        columns = _columns(source.schema.names, config)
        tracks = list(_tracked(source, columns, config, row_groups))
        read_from = source.identity()
    assert read_from is not None  # a file, not a stream
    return tracks, read_from


class _Output:
    """Where the tracks of :func:`track_file` go: held until the provenance can be written,
    then written by a background thread (Parquet encoding overlaps the tracking)."""

    def __init__(self, dest, source, command, config, stdout, hashing, stream_early: bool):
        self.dest, self.source, self.command, self.config = dest, source, command, config
        self.stdout, self.hashing, self.stream_early = stdout, hashing, stream_early
        self.pending: list[pa.Table] = []
        self.sink: tableio.TableSink | None = None
        self.queue: queue.Queue | None = None
        self.thread: threading.Thread | None = None
        self.error: BaseException | None = None

    def __enter__(self) -> _Output:
        return self

    def put(self, table: pa.Table) -> None:
        if self.error is not None:
            raise self.error
        if self.sink is None:
            self.pending.append(table)
            # The file's SHA-256 is computed in the background from the moment it is
            # opened; the output starts once it is known (or too much is waiting).
            ready = self.hashing and (self.source.sha256_ready() or len(self.pending) > 32)
            if self.stream_early and ready:
                self._open()
            return
        self.queue.put(table)

    def _open(self) -> None:
        sha = self.source.sha256()
        inputs = [provenance.input_record(self.source.name, sha)]
        meta = _metadata(self.source.provenance, self.command, self.config, inputs, False)
        sink = tableio.TableSink(self.dest, self.config.schema, meta, stdout=self.stdout)
        sink.__enter__()
        self.sink = sink
        self.queue = queue.Queue(maxsize=8)
        self.thread = threading.Thread(target=self._write, daemon=True)
        self.thread.start()
        for table in self.pending:
            self.queue.put(table)
        self.pending.clear()

    def _write(self) -> None:
        while True:
            table = self.queue.get()
            if table is None:
                return
            if self.error is None:
                try:
                    self.sink.write(table)
                except BaseException as exc:  # noqa: BLE001 - re-raised by the main thread
                    self.error = exc

    def _stop(self) -> None:
        if self.thread is not None:
            self.queue.put(None)
            self.thread.join()
            self.thread = None

    def __exit__(self, exc_type, exc, tb) -> None:
        if exc_type is None:
            try:
                if self.sink is None:
                    self._open()
                self._stop()
                if self.error is not None:
                    raise self.error
            except BaseException as failure:
                if self.sink is not None:
                    self.sink.__exit__(type(failure), failure, failure.__traceback__)
                raise
            self.sink.__exit__(None, None, None)
            return
        self._stop()
        if self.sink is not None:
            self.sink.__exit__(exc_type, exc, tb)


def _tracked(
    source: tableio.TableSource,
    columns: list[str],
    config: TrackConfig,
    row_groups: range | None = None,
) -> Iterator[TrialTrack]:
    """Tracks and warnings per trial, in file order (of ``row_groups`` only, if given);
    ``jobs > 1`` tracks that many trials at once."""
    # One reading thread: concurrent read_row_group calls on one ParquetFile can fail
    # ("ReadRangeCache did not find matching cache entry"); the tracking is what runs on
    # ``jobs`` threads.
    trials = source.iter_trials(columns, jobs=1, row_groups=row_groups)
    yield from ordered_map(
        lambda table: _track_trial(table, source.name, config), trials, config.jobs
    )


# --- follow mode -------------------------------------------------------------------------


@dataclass
class _Current:
    """The trial being followed: ``last`` is its last checked row (the next chunk is
    checked together with it), ``pending`` its first row while it came alone."""

    keys: TrialKeys
    tracker: TrialTracker
    first: dict[str, Any]
    t_last: float = -math.inf
    rows: int = 0
    t_first: float = math.nan
    last: pa.Table | None = None
    pending: pa.Table | None = None
    #: output times so far, and per method how many of them have a k_hat
    times: int = 0
    estimated: np.ndarray | None = None

    def count(self, rows: GridRows) -> None:
        """Count the output rows ``rows`` of this trial (for the null-track warning)."""
        found = np.count_nonzero(np.isfinite(rows.k_hat), axis=1)
        self.estimated = found if self.estimated is None else self.estimated + found
        self.times += rows.size


def _checked(chunk: pa.Table, name: str, cur: _Current) -> pa.Table | None:
    """The rows of ``chunk`` to track now, checked against the contract; raises InputError.

    The rows are checked by :func:`dsest.ingest.schema.validate_trial` together with the
    row before them, so that per-trial constants, the time order and recorded signals
    are checked across chunks too. The round trip against the trial's length is checked
    when the trial ends (:func:`_check_delay`). Returns None while a trial's first row
    came alone (it is checked and tracked with the next chunk).
    """
    rows = chunk if cur.pending is None else pa.concat_tables([cur.pending, chunk])
    cur.pending = None
    probe = rows if cur.last is None else pa.concat_tables([cur.last, rows])
    if probe.num_rows < 2:
        cur.pending = rows
        return None
    tid = cur.keys.trial_id
    # Row 0 of the probe is row ``offset`` of the trial (error messages count trial rows).
    offset = 0 if cur.last is None else cur.rows - 1
    present = tuple(c for c in schema.NAMES if c in probe.column_names and c != "delay_s")
    try:
        schema.validate_trial(probe, name, required=present)
        _check_truths(probe, name, tid)
    except InputError as exc:
        raise InputError(
            re.sub(r"at row (\d+)", lambda m: f"at row {int(m.group(1)) + offset}", exc.problem),
            file=exc.file,
            trial=exc.trial,
            column=exc.column,
        ) from None
    delay = probe.column("delay_s")
    if delay.null_count or len(delay.unique()) != 1 or delay[0].as_py() != cur.first["delay_s"]:
        raise InputError(
            f"not constant within the trial (first value {cur.first['delay_s']!r})",
            file=name,
            trial=tid,
            column="delay_s",
        )
    cur.last = rows.slice(rows.num_rows - 1)
    return rows


def _check_delay(cur: _Current, name: str) -> None:
    """The trial's delay against its length (as :func:`schema.validate_trial` checks it)."""
    n = cur.rows
    duration = (cur.t_last - cur.t_first) * n / (n - 1)
    problem = guards.delay_problem(float(cur.first["delay_s"]), duration)
    if problem is not None:
        raise InputError(problem, file=name, trial=cur.keys.trial_id, column="delay_s")


def follow_stream(
    src: str | Path,
    dest: str | Path,
    config: TrackConfig,
    command: str,
    progress: Progress = no_progress,
    warn: Callable[[str], None] | None = None,
    stdin: IO[bytes] | None = None,
    stdout: IO[bytes] | None = None,
) -> int:
    """Track an Arrow IPC stream as its batches arrive; returns the number of trials.

    With ``dest = -`` the rows of every input batch are written and flushed at
    once (a live consumer sees them); with a file they are written per trial
    and the file appears when the stream ends. The input's SHA-256 is not known
    when the output starts, so its provenance records ``sha256: null``. ``warn`` gets,
    as each trial ends, a line per method whose k_hat(t) was null throughout (the motion
    flags of :func:`track_file` need the whole trial, which a stream does not keep).
    """
    out_stream = stdout if stdout is not None else sys.stdout.buffer
    tableio.check_output(dest, "tracks", inputs=[src], stdout=out_stream)
    name, live = tableio.open_live(src, config.idle_timeout_s, stdin)
    try:
        head = live.read(8)
        if not head:
            raise InputError("the input is empty", file=name)
        fmt = tableio.sniff(head)
        if fmt != "arrow_stream":
            raise InputError(
                f"--follow needs an Arrow IPC stream, this is {fmt or 'unknown'}"
                " (use dsest track without --follow)",
                file=name,
            )
        try:
            reader = ipc.open_stream(tableio.PrefixedInput(head, live))
        except (pa.ArrowInvalid, OSError) as exc:
            raise InputError(f"not a readable Arrow stream: {exc}", file=name) from exc
        schema.validate_schema(reader.schema, name, required=REQUIRED)
        prov = provenance.decode(dict(reader.schema.metadata or {}))
        inputs = [{"path": name, "sha256": None, "mode": "follow"}]
        meta = _metadata(prov, command, config, inputs, True)
        with tableio.TableSink(dest, config.schema, meta, stdout=stdout) as sink:
            live_out = str(dest) == tableio.STDIO
            count = _follow(reader, name, config, sink, live_out, out_stream, progress, warn)
        if live.timed_out and warn is not None:
            warn(f"{name}: no new data for {config.idle_timeout_s} s; stopped following")
        return count
    finally:
        live.close()


def _follow(reader, name, config, sink, live_out, out_stream, progress, warn) -> int:
    seen: set[str] = set()
    cur: _Current | None = None
    held: list[pa.Table] = []
    count = 0

    def finish(c: _Current) -> None:
        nonlocal count
        if c.rows < 2:
            raise InputError(
                f"has {c.rows + (c.pending is not None)} sample(s); at least 2 are needed",
                file=name,
                trial=c.keys.trial_id,
            )
        _check_delay(c, name)
        last = _tracked_rows(c.tracker, {}, name, c.keys.trial_id, finish=True)
        if last.size:
            c.count(last)
            write(tracks_table(c.keys, last, config))
        if held:
            sink.write(pa.concat_tables(held))
            held.clear()
        if warn is not None and c.estimated is not None:
            for message in null_track_warnings(c.keys.trial_id, config, c.times, c.estimated):
                warn(message)
        count += 1
        progress(count, None, "trials")

    def write(out: pa.Table) -> None:
        if live_out:
            sink.write(out)
            out_stream.flush()
        else:
            held.append(out)

    wanted = _columns(reader.schema.names, config)
    while True:
        try:
            batch = reader.read_next_batch()
        except StopIteration:
            break
        except (pa.ArrowInvalid, OSError) as exc:
            raise InputError(f"cannot read the stream: {exc}".splitlines()[0], file=name) from exc
        table = pa.Table.from_batches([batch]).select(wanted)
        if table.num_rows == 0:
            continue
        for tid, chunk in tableio.trial_runs(table, name):
            if cur is None or tid != cur.keys.trial_id:
                if cur is not None:
                    finish(cur)
                if tid in seen:
                    raise InputError(
                        "rows of this trial are not contiguous (sort by trial_id, then t)",
                        file=name,
                        trial=tid,
                        column="trial_id",
                    )
                seen.add(tid)
                first = {
                    c: chunk.column(c)[0].as_py()
                    for c in ("axis", "delay_s", "k0_nominal", "repeat", "k0_schedule")
                    if c in chunk.column_names
                }
                first.update({f"has_{c}": schema.has_signal(chunk, c) for c in _RECORDED})
                delay = first["delay_s"]
                if not (isinstance(delay, float) and math.isfinite(delay) and delay >= 0):
                    raise InputError(
                        f"is {delay}; must be finite and >= 0",
                        file=name,
                        trial=tid,
                        column="delay_s",
                    )
                keys = TrialKeys.of(chunk)
                cur = _Current(keys, config.tracker(keys.delay_s, keys.axis, name, tid), first)
            checked = _checked(chunk, name, cur)
            if checked is None:
                continue
            chunk = checked
            if cur.rows == 0:
                cur.t_first = float(schema.signal_array(chunk, "t")[0])
            signals = _signals(chunk)
            for col in _RECORDED:
                if not cur.first[f"has_{col}"]:
                    signals.pop(col, None)
            t = signals["t"]
            config.check_grid(
                float(t[-1] - max(cur.t_last, t[0])),
                name,  # type: ignore[index]
                cur.keys.trial_id,
            )
            rows = _tracked_rows(cur.tracker, signals, name, cur.keys.trial_id)
            cur.t_last = float(signals["t"][-1])
            cur.rows += chunk.num_rows
            if rows.size:
                cur.count(rows)
                write(tracks_table(cur.keys, rows, config))
    if cur is not None:
        finish(cur)
    if count == 0:
        raise InputError("no trials (the stream has no rows)", file=name)
    return count
