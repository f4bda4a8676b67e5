"""dsest from Python: tables in and out as :class:`polars.DataFrame`, the CLI's code underneath.

Every function here runs the job function of the matching command
(:mod:`dsest.jobs`), so a result is the one the command line gives, value for
value; only the transport differs. An in-memory table is handed to the job as an
Arrow IPC stream serialised batch by batch as the job reads it (no copy of the
whole table, no temporary file), and the job's output comes back through an
in-memory Arrow stream:

========================================  =========================================
Python                                    command line
========================================  =========================================
``read(path)``                            (a Parquet or Arrow IPC table file)
``simulate(config, **overrides)``         ``dsest ingest synth``
``estimate(trials, ...)``                 ``dsest estimate``
``track(trials, ...)``                    ``dsest track``
``report(results, samples, out_dir=…)``   ``dsest report``
``run(config, out_dir=…, **overrides)``   ``dsest run``
``sweep(grid, out_dir=…)``                ``dsest sweep``
``plan(k_from=…, k_to=…, out_dir=…)``     ``dsest plan``
========================================  =========================================

Units are SI throughout (s, m, N, N/m), as in the files (docs/files.md). The
provenance a file would carry is kept for each DataFrame these functions return
(:func:`provenance_of`) and passed on when such a frame is given to the next
step. Errors are :class:`~dsest.errors.InputError` (bad data: names the table,
the trial and the column) and :class:`~dsest.errors.ConfigError` (a bad
parameter: names it as the keyword of the function); warnings about flagged
estimates are :class:`DsestWarning`. The guide is docs/python.md.
"""

from __future__ import annotations

import contextlib
import copy
import io
import os
import sys
import tempfile
import warnings
import weakref
from collections.abc import Iterator, Mapping, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any, TypeAlias

import polars as pl
import pyarrow as pa
import pyarrow.ipc as ipc

from dsest import provenance, publish, tableio
from dsest.errors import ConfigError, InputError
from dsest.estimators.defaults import (
    DEFAULT_CI_LEVEL,
    DEFAULT_EPS_M,
    DEFAULT_MIN_EXCITATION_M,
    DEFAULT_RATE_HZ,
    DEFAULT_TAU_S,
)
from dsest.estimators.methods import METHODS

if TYPE_CHECKING:  # (the job modules are imported by the calls that run them)
    from dsest.ingest.synth.config import SynthConfig
    from dsest.jobs.estimate import EstimateConfig
    from dsest.jobs.report import ReportConfig

__all__ = [
    "DsestWarning",
    "estimate",
    "plan",
    "provenance_of",
    "read",
    "report",
    "run",
    "simulate",
    "sweep",
    "track",
]

#: A file name: a string or a path-like object.
PathArg: TypeAlias = str | os.PathLike[str]
#: A table argument: a DataFrame (or a pyarrow Table) in memory, or a file dsest reads.
TableArg: TypeAlias = pl.DataFrame | pa.Table | str | os.PathLike[str]

#: Rows per Arrow batch when an in-memory table is streamed to a job.
STREAM_ROWS = 1 << 16
#: How the job's input is named (errors, provenance) when it is a DataFrame.
_LABEL = "<{} DataFrame>"
#: The name tableio gives to a stream read from the ``stdin`` argument.
_STDIN = "<stdin>"


class DsestWarning(UserWarning):
    """A warning of a dsest job (a flagged estimate, a report section skipped).

    The command line prints these as ``warning: …`` lines (silenced by ``-q``);
    from Python they go through :mod:`warnings`, e.g.
    ``warnings.simplefilter("ignore", dsest.DsestWarning)``.
    """


def _warn(message: str) -> None:
    """Warn at the caller's line: the first frame outside dsest (the job calls this)."""
    level, frame = 2, sys._getframe(1)
    while (
        frame.f_back is not None
        and frame.f_globals.get("__name__", "").partition(".")[0] == "dsest"
    ):
        frame, level = frame.f_back, level + 1
    warnings.warn(message, DsestWarning, stacklevel=level)


# ----------------------------------------------------------------------------- provenance

#: Provenance of the DataFrames this module returned, by ``id`` (dropped with the frame).
_PROVENANCE: dict[int, dict[str, Any]] = {}


def _remember(frame: pl.DataFrame, prov: dict[str, Any] | None) -> pl.DataFrame:
    if prov is not None:
        key = id(frame)
        _PROVENANCE[key] = prov
        weakref.finalize(frame, _PROVENANCE.pop, key, None)
    return frame


def provenance_of(source: TableArg) -> dict[str, Any] | None:
    """The provenance of a table: how it was made, step by step; None if unknown.

    ``source``: a file dsest wrote (Parquet or Arrow IPC; its ``dsest`` metadata,
    docs/files.md), a DataFrame returned by :func:`read`, :func:`simulate`,
    :func:`estimate` or :func:`track` (what its file would carry), or a pyarrow
    Table with dsest metadata. A DataFrame derived from one of those (filtered,
    joined, …) is a new object and has none. Returns a copy::

        {"schema": "results", "schema_version": 1, "dsest_version": "0.1.0",
         "steps": [{"step": "ingest synth", "command": "dsest.simulate(...)",
                    "config": {...}, "inputs": [], "created_utc": "..."},
                   {"step": "estimate", ...}]}

    Raises :class:`~dsest.errors.InputError` for a path that is not a readable table.
    """
    if isinstance(source, pl.DataFrame):
        return copy.deepcopy(_PROVENANCE.get(id(source)))
    if isinstance(source, pa.Table):
        return provenance.decode(source.schema.metadata)
    path = _path(source, "source")
    with tableio.open_source(path) as opened:
        prov = opened.provenance
        opened.sha256()  # the metadata came from an unchanged file
    return prov


# ----------------------------------------------------------------------------- arguments


def _path(value: Any, key: str) -> str:
    if isinstance(value, str | os.PathLike):
        return os.fspath(value)
    raise ConfigError(
        f"must be a file name (str or pathlib.Path), got {type(value).__name__}", key=key
    )


def _table_of(value: Any, key: str) -> pa.Table | None:
    """The Arrow table of an in-memory ``value`` (with its provenance), None for a path."""
    if isinstance(value, pl.DataFrame):
        table = value.to_arrow()
        prov = _PROVENANCE.get(id(value))
        if prov is not None:
            table = table.replace_schema_metadata(provenance.encode(prov))
        return table
    if isinstance(value, pa.Table):
        return value
    if isinstance(value, str | os.PathLike):
        return None
    raise ConfigError(
        f"must be a polars DataFrame or a file name, got {type(value).__name__}"
        + (
            " (convert it with polars.from_pandas)"
            if type(value).__module__.startswith("pandas")
            else ""
        ),
        key=key,
    )


def _number(value: Any, key: str) -> float:
    if isinstance(value, bool) or not isinstance(value, int | float):
        raise ConfigError(f"must be a number, got {value!r}", key=key)
    return float(value)


def _optional_number(value: Any, key: str) -> float | None:
    return None if value is None else _number(value, key)


def _integer(value: Any, key: str) -> int:
    if isinstance(value, bool) or not isinstance(value, int):
        raise ConfigError(f"must be an integer, got {value!r}", key=key)
    return value


def _choice(value: Any, key: str) -> str:
    if not isinstance(value, str):
        raise ConfigError(f"must be a string, got {value!r}", key=key)
    return value


def _methods(value: Any) -> tuple[str, ...]:
    """``"naive,nwls"``, ``"nwls"`` or a sequence of names."""
    if isinstance(value, str):
        return tuple(m.strip() for m in value.split(",") if m.strip())
    if isinstance(value, Sequence) and all(isinstance(m, str) for m in value):
        return tuple(value)
    raise ConfigError(f"must be method names (e.g. ['ols', 'nwls']), got {value!r}", key="methods")


def _call(name: str, *args: str, **kwargs: Any) -> str:
    """The call as it would be typed, for the provenance's ``command``."""
    parts = [*args, *(f"{k}={v!r}" for k, v in kwargs.items())]
    return f"dsest.{name}({', '.join(parts)})"


def _shown(value: Any, key: str) -> str:
    return (
        _LABEL.format(key) if isinstance(value, pl.DataFrame | pa.Table) else repr(os.fspath(value))
    )


@contextlib.contextmanager
def _rekeyed(old: str, new: str) -> Iterator[None]:
    """A ConfigError about the job's parameter ``old`` names this module's keyword ``new``."""
    try:
        yield
    except ConfigError as exc:
        if exc.key != old:
            raise
        raise type(exc)(exc.problem, key=new) from None


def _estimate_config(
    methods: str | Sequence[str],
    offsets: str,
    ci_level: float | None,
    eps_m: float,
    jobs: int,
    model: str,
    robot: str | os.PathLike[str] | None,
    velocity_window_s: float | None = None,
) -> EstimateConfig:
    """The EstimateConfig of :func:`estimate`'s (and :func:`run`'s) keywords, each checked."""
    from dsest.jobs.estimate import EstimateConfig, robot_dynamics, velocity_window

    return EstimateConfig(
        methods=_methods(methods),
        offsets=_choice(offsets, "offsets"),
        ci_level=_optional_number(ci_level, "ci_level"),
        eps_m=_number(eps_m, "eps_m"),
        jobs=_integer(jobs, "jobs"),
        model=_choice(model, "model"),
        velocity_window_s=velocity_window(
            model, _optional_number(velocity_window_s, "velocity_window_s")
        ),
        robot=None if robot is None else robot_dynamics(robot),
    )


def _report_config(
    test: str,
    alpha: float,
    p_adjust: str,
    vector: str,
    dpi: int,
    free_y: bool,
    observer: str | None,
    jobs: int,
    by: Sequence[str] = (),
) -> ReportConfig:
    """The ReportConfig of :func:`report`'s (and :func:`run`'s) keywords, each checked."""
    from dsest.jobs.report import ReportConfig

    for key, choice in (("test", test), ("p_adjust", p_adjust), ("vector", vector)):
        _choice(choice, key)
    if not isinstance(free_y, bool):
        raise ConfigError(f"must be True or False, got {free_y!r}", key="free_y")
    if observer is not None:
        _choice(observer, "observer")
    if isinstance(by, str) or not all(isinstance(k, str) for k in by):
        raise ConfigError(f"must be a list of partition keys, got {by!r}", key="by")
    return ReportConfig(
        test=test,
        alpha=_number(alpha, "alpha"),
        vector=vector,
        dpi=_integer(dpi, "dpi"),
        jobs=_integer(jobs, "jobs"),
        p_adjust=p_adjust,
        free_y=free_y,
        observer=observer,
        by=tuple(by),
    )


# ----------------------------------------------------------------------------- transport


class _ArrowStream(io.RawIOBase):
    """A readable Arrow IPC stream of ``table``, serialised one batch at a time as it is read.

    Memory stays at one batch of :data:`STREAM_ROWS` rows beyond the table itself.
    """

    def __init__(self, table: pa.Table, rows: int = STREAM_ROWS) -> None:
        self._batches = iter(table.to_batches(max_chunksize=rows))
        self._sink = io.BytesIO()
        self._writer = ipc.new_stream(self._sink, table.schema)
        self._pending = memoryview(self._take())
        self._done = False

    def _take(self) -> bytes:
        data = self._sink.getvalue()
        self._sink.seek(0)
        self._sink.truncate()
        return data

    def readable(self) -> bool:
        return True

    def readinto(self, buffer: Any) -> int:
        while not self._pending:
            if self._done:
                return 0
            batch = next(self._batches, None)
            if batch is None:
                self._writer.close()  # the end-of-stream marker
                self._done = True
            else:
                self._writer.write_batch(batch)
            self._pending = memoryview(self._take())
        n = min(len(buffer), len(self._pending))
        buffer[:n] = self._pending[:n]
        self._pending = self._pending[n:]
        return n


def _plain_strings(table: pa.Table) -> pa.Table:
    """``table`` with dictionary columns decoded (polars would make them Categorical)."""
    if not any(pa.types.is_dictionary(f.type) for f in table.schema):
        return table
    columns = [
        c.cast(c.type.value_type) if pa.types.is_dictionary(c.type) else c for c in table.columns
    ]
    fields = [
        pa.field(f.name, c.type, f.nullable) for f, c in zip(table.schema, columns, strict=True)
    ]
    return pa.table(columns, schema=pa.schema(fields, metadata=table.schema.metadata))


def _frame(table: pa.Table) -> pl.DataFrame:
    """The DataFrame of a table a job wrote or a file held, its provenance remembered.

    Not rechunked: a trials table keeps one chunk per trial and shares the Arrow
    buffers (``frame.rechunk()`` makes the columns contiguous).
    """
    frame = pl.from_arrow(_plain_strings(table), rechunk=False)
    assert isinstance(frame, pl.DataFrame)
    return _remember(frame, provenance.decode(table.schema.metadata))


def _captured(out: io.BytesIO) -> pl.DataFrame:
    """The DataFrame of the Arrow IPC stream a job wrote into ``out`` (zero-copy)."""
    return _frame(ipc.open_stream(pa.py_buffer(out.getbuffer())).read_all())


def _stdin_label(exc: InputError, label: str | None) -> InputError:
    """An error of a job that read a DataFrame as stdin, naming the DataFrame instead."""
    if label is None or exc.file != _STDIN:
        return exc
    return InputError(exc.problem, file=label, trial=exc.trial, column=exc.column)


def _relabel_inputs(prov: dict[str, Any] | None, label: str) -> None:
    """Rename the last step's ``<stdin>`` input to ``label`` (in place)."""
    if prov and prov.get("steps"):
        for record in prov["steps"][-1].get("inputs", []):
            if record.get("path") == _STDIN:
                record["path"] = label


def _write_temp(table: pa.Table, path: Path) -> None:
    """An Arrow IPC file of ``table`` (metadata kept) for a job that reads a path."""
    with ipc.new_file(str(path), table.schema) as writer:
        for batch in table.to_batches(max_chunksize=STREAM_ROWS):
            writer.write_batch(batch)


# ----------------------------------------------------------------------------- the API


def read(path: PathArg) -> pl.DataFrame:
    """Read a table file: Parquet, or Arrow IPC file or stream (``"-"``: stdin).

    The format is recognised by its magic bytes, as on the command line. A results or
    tracks file written as ``.csv`` or ``.mat`` (exports for other tools), the report's
    CSV tables, hardware logs (``dsest ingest`` turns those into a trials file) and
    dataset folders are not table files and are refused. Returns
    the whole table as a DataFrame with the file's columns and SI units
    (docs/files.md); string columns stored dictionary-encoded come back as
    ``pl.String``. A trials file keeps one chunk per trial. The file's
    provenance is available as ``dsest.provenance_of(frame)`` (or of the path).

    Raises :class:`~dsest.errors.InputError` naming the file for a missing,
    empty, damaged or non-table file (a folder, a CSV, a .mat file), or one modified while
    it was read.
    """
    with tableio.open_source(_path(path, "path")) as source:
        table = source.read_all()
        source.sha256()  # raises if the file changed while it was read
    return _frame(table)


def _synth_config(
    config: PathArg | Mapping[str, Any] | None, protocol_preset: str, overrides: Mapping[str, Any]
) -> tuple[SynthConfig, list[dict[str, str]], list[str]]:
    """The simulator configuration of ``config`` (None, a TOML path or a dict) under
    ``protocol_preset`` with ``overrides`` on top (validated; ConfigError by key), by the
    one merge of :func:`dsest.ingest.synth.options.configure`; also the input records (a
    file's path and SHA-256) and how ``config`` is shown in the call."""
    from dsest.ingest.synth.options import configure
    from dsest.ingest.synth.preset import PROTOCOLS

    if not isinstance(protocol_preset, str) or protocol_preset not in PROTOCOLS:
        raise ConfigError(
            f"must be one of {', '.join(PROTOCOLS)}, got {protocol_preset!r}", key="protocol_preset"
        )
    for key in overrides:
        if "." in key:
            section, _, rest = key.partition(".")
            raise ConfigError(
                f"dotted keys are the command line's --set form; pass the "
                f"section as a dict: {section}={{{rest.split('.')[0]!r}: …}}",
                key=key,
            )
    if config is None:
        return configure(protocol_preset, None, overrides), [], []
    if isinstance(config, Mapping):
        return configure(protocol_preset, config, overrides), [], [repr(dict(config))]
    path = _path(config, "config")
    cfg = configure(protocol_preset, path, overrides)
    return cfg, [provenance.input_record(path)], [repr(path)]


def simulate(
    config: PathArg | Mapping[str, Any] | None = None,
    *,
    protocol_preset: str = "paper",
    jobs: int = 1,
    **overrides: Any,
) -> pl.DataFrame:
    """Simulate trials with the built-in delayed dyad (``dsest ingest synth``).

    ``config``: None for the built-in H-MAN preset, the path of a TOML
    configuration file, or the same keys as a dict (docs/simulator.md).
    ``overrides``: configuration keys applied on top, named as in the file: a
    top-level key (``seed=3``, ``duration_s=30.0`` in s, ``sample_rate_hz``
    in Hz, ``ideal=True``) or a section as a dict of its keys, which replaces
    only the keys it names (``protocol={"repeats": 1, "delays_s": [0, 0.32]}``,
    ``axis={"y": {"b1": 30.0}}``). The CLI's ``--set protocol.repeats=1`` is
    ``protocol={"repeats": 1}`` here. ``protocol_preset``: ``"paper"`` (2 axes
    × 2 k0 × 4 delays × 10 repeats), ``"network"`` (``--protocol network``) or
    ``"limb"`` (``--protocol limb``), applied before ``config``. ``jobs``: accepted
    as ``--jobs`` (the samples do not depend on it).

    Returns the trials table: one row per sample, one chunk per trial, in
    trial-id order; positions in m, forces in N, ``t`` and ``delay_s`` in s,
    ``k0_true`` (the realised stiffness) in N/m. Raises
    :class:`~dsest.errors.ConfigError` naming the key for an invalid parameter
    or a protocol whose trials would not fit in memory (checked before any
    work), :class:`~dsest.errors.InputError` for an unstable dyad.
    """
    from dsest.ingest import guards
    from dsest.jobs.synth import protocol_size, synth_file

    jobs = _integer(jobs, "jobs")
    cfg, inputs, shown = _synth_config(config, protocol_preset, overrides)
    if protocol_preset != "paper":
        overrides = {"protocol_preset": protocol_preset, **overrides}
    size = protocol_size(cfg)
    what = f"the simulated trials in memory ({size.tables:,} trials of {size.samples:,} samples)"
    problem = guards.memory_problem(size.output_bytes + size.memory_bytes(cfg), what)
    if problem is not None:
        raise ConfigError(
            f"{problem}; lower protocol.repeats, duration_s or sample_rate_hz, "
            "or write a file with dsest ingest synth"
        )
    out = io.BytesIO()
    synth_file(
        cfg,
        tableio.STDIO,
        _call("simulate", *shown, **overrides),
        stdout=out,
        jobs=jobs,
        inputs=inputs,
    )
    return _captured(out)


def estimate(
    trials: TableArg,
    *,
    methods: str | Sequence[str] = METHODS,
    offsets: str = "start",
    ci_level: float | None = DEFAULT_CI_LEVEL,
    eps_m: float = DEFAULT_EPS_M,
    jobs: int = 1,
    model: str = "k",
    robot: str | os.PathLike[str] | None = None,
) -> pl.DataFrame:
    """Estimate the novice's stiffness in every trial (``dsest estimate``).

    ``trials``: a trials DataFrame (from :func:`simulate` or :func:`read`) or a
    trials file. ``methods``: any of ``"naive"``, ``"ols"``, ``"nwls"`` (a
    list, or comma-separated). ``offsets``: ``"start"`` (the paper's form: the
    novice rests at the first sample, the force sensors read 0 there) or
    ``"fit"`` (rest position ``rest_m`` and force bias ``f_bias_n`` fitted with
    k). ``ci_level``: confidence level of the intervals in (0, 1), None for no
    intervals (``--ci none``). ``eps_m``: the NWLS weight regularisation ε in m
    (default 1e-4). ``jobs``: parallel workers (the results do not depend on it).
    ``model``: ``"k"`` (stiffness only, the paper's) or ``"kb"`` (stiffness and damping:
    ``b_hat``, ``b_ref`` and b's interval in N·s/m too); ``robot``: with ``"kb"``, the
    robots' own dynamics to take off the fits, ``"h-man"`` or a TOML file (``--robot``).

    Returns one row per trial × method: ``k_hat`` and ``k_ref`` in N/m,
    ``ape_pct`` in %, ``se``/``ci_low``/``ci_high`` in N/m, diagnostics and
    ``flags`` (columns: docs/files.md; formulas: docs/estimators.md). Each
    flagged estimate also raises a :class:`DsestWarning`. Raises
    :class:`~dsest.errors.InputError` for bad trials (naming the file, or
    ``<trials DataFrame>``, the trial and the column) and
    :class:`~dsest.errors.ConfigError` for a bad parameter.
    """
    from dsest.jobs.estimate import estimate_file

    config = _estimate_config(methods, offsets, ci_level, eps_m, jobs, model, robot)
    table = _table_of(trials, "trials")
    command = _call(
        "estimate",
        _shown(trials, "trials"),
        methods=list(config.methods),
        offsets=config.offsets,
        ci_level=config.ci_level,
        eps_m=config.eps_m,
        **({} if config.model == "k" else {"model": config.model}),
        **({} if robot is None else {"robot": str(robot)}),
    )
    out = io.BytesIO()
    if table is None:
        estimate_file(
            _path(trials, "trials"), tableio.STDIO, config, command, warn=_warn, stdout=out
        )
    else:
        estimate_file(
            tableio.STDIO,
            tableio.STDIO,
            config,
            command,
            warn=_warn,
            stdin=_ArrowStream(table),
            stdout=out,
            record_as=_LABEL.format("trials"),
        )
    return _captured(out)


def track(
    trials: TableArg,
    *,
    tau_s: float | None = None,
    window_s: float | None = None,
    rate_hz: float = DEFAULT_RATE_HZ,
    methods: str | Sequence[str] = METHODS,
    eps_m: float = DEFAULT_EPS_M,
    min_excitation_m: float = DEFAULT_MIN_EXCITATION_M,
    reference: bool | None = None,
    offsets: str = "start",
    jobs: int = 1,
    model: str = "k",
    velocity_window_s: float | None = None,
    robot: str | os.PathLike[str] | None = None,
) -> pl.DataFrame:
    """Track the stiffness (and damping) over time in every trial (``dsest track``).

    ``trials``: a trials DataFrame or file. ``tau_s``: time constant of the
    exponential forgetting in s of motion (default 5; ``float("inf")`` = the
    running batch estimate); or ``window_s``: a sliding-window batch fit of that
    length in s instead (give one of the two). ``rate_hz``: output rate in Hz
    (one row per method every 1/rate_hz s). ``eps_m``: NWLS ε in m.
    ``min_excitation_m``: dead zone in m (samples whose regressor amplitude is
    below it neither update nor age the estimate). ``reference``: also track
    ``k_ref`` on the novice's own sensors (None: only when the trials have no
    ``k0_true``). ``offsets``: ``"start"`` or ``"fit"``, as in :func:`estimate`.
    ``model``: ``"k"`` or ``"kb"`` (stiffness and damping tracked together: ``b_hat``,
    ``b_ref``, ``b_true`` in N·s/m too), with ``velocity_window_s`` the velocity's
    centred differentiator window in s (None: the default, 0.05 s; ``"kb"`` only) and
    ``robot`` the robots' own dynamics taken off (``"h-man"`` or a TOML file, as
    ``--robot``; ``"kb"`` only).

    Returns the tracks: per trial, method and grid time ``t`` (s), ``k_hat`` in
    N/m with ``k0_true`` (N/m), ``memory_s`` and ``stale_s`` (s) (columns:
    docs/files.md; method: docs/tracking.md). Errors as :func:`estimate`. The
    command line's ``--follow`` (live streams) has no Python form.
    """
    from dsest.jobs.estimate import robot_dynamics, velocity_window
    from dsest.jobs.track import TrackConfig, track_file

    if tau_s is None and window_s is None:
        tau_s = DEFAULT_TAU_S
    if reference is not None and not isinstance(reference, bool):
        raise ConfigError(f"must be True, False or None, got {reference!r}", key="reference")
    config = TrackConfig(
        methods=_methods(methods),
        tau_s=_optional_number(tau_s, "tau_s"),
        window_s=_optional_number(window_s, "window_s"),
        rate_hz=_number(rate_hz, "rate_hz"),
        eps_m=_number(eps_m, "eps_m"),
        min_excitation_m=_number(min_excitation_m, "min_excitation_m"),
        reference=reference,
        offsets=_choice(offsets, "offsets"),
        jobs=_integer(jobs, "jobs"),
        model=_choice(model, "model"),
        velocity_window_s=velocity_window(
            _choice(model, "model"), _optional_number(velocity_window_s, "velocity_window_s")
        ),
        robot=None if robot is None else robot_dynamics(robot),
    )
    table = _table_of(trials, "trials")
    kb: dict[str, Any] = (
        {}
        if config.model == "k"
        else {
            "model": config.model,
            "velocity_window_s": config.velocity_window_s,
            **({} if robot is None else {"robot": str(robot)}),
        }
    )
    command = _call(
        "track",
        _shown(trials, "trials"),
        methods=list(config.methods),
        tau_s=config.tau_s,
        window_s=config.window_s,
        rate_hz=config.rate_hz,
        eps_m=config.eps_m,
        min_excitation_m=config.min_excitation_m,
        reference=config.reference,
        offsets=config.offsets,
        **kb,
    )
    out = io.BytesIO()
    if table is None:
        track_file(_path(trials, "trials"), tableio.STDIO, config, command, warn=_warn, stdout=out)
        return _captured(out)
    label = _LABEL.format("trials")
    try:
        track_file(
            tableio.STDIO,
            tableio.STDIO,
            config,
            command,
            warn=_warn,
            stdin=_ArrowStream(table),
            stdout=out,
        )
    except InputError as exc:
        raise _stdin_label(exc, label) from None
    frame = _captured(out)
    _relabel_inputs(_PROVENANCE.get(id(frame)), label)
    return frame


def report(
    results: TableArg,
    samples: TableArg | None = None,
    *,
    out_dir: PathArg,
    tracks: TableArg | None = None,
    test: str = "rank-sum",
    alpha: float = 0.05,
    p_adjust: str = "none",
    vector: str = "pdf",
    dpi: int = 300,
    free_y: bool = False,
    observer: str | None = None,
    by: Sequence[str] = (),
    jobs: int = 1,
) -> Path:
    """Write the report folder of ``results`` (``dsest report``); returns its path.

    ``results``: a results DataFrame (from :func:`estimate`) or file.
    ``samples``: the trials they were estimated from (DataFrame or file; for the
    regression figure, skipped without it). ``out_dir``: the report folder
    (created; the report's files in it are replaced, others kept; built beside
    it and swapped in whole, as on the command line). ``tracks``: a tracks
    DataFrame or file (from :func:`track`) adds the tracking section.
    ``test``: ``"rank-sum"`` (the paper's) or ``"signed-rank"``; ``alpha``: the
    significance level; ``p_adjust``: ``"none"`` or ``"holm"`` for the
    figures' marks; ``vector``: ``"pdf"`` or ``"svg"``; ``dpi``: PNG
    resolution (50–1200); ``free_y``: each panel its own vertical scale;
    ``observer``: report only this observer of network trials. ``results``, ``samples``
    and ``tracks`` may also be datasets (a folder or a glob, as ``dsest estimate STUDY/``
    writes them); ``by``: partition keys to split the report by (one report per group in
    ``out_dir/KEY=VALUE/``, the groups compared on the top page).

    The folder holds the figures, ``summary.csv``, the Wilcoxon tables,
    ``trials.csv``, ``summary.md`` and ``index.html`` (docs/report.md). An
    in-memory input is named ``<results DataFrame>`` (``<samples …>``,
    ``<tracks …>``) in the report's provenance and in errors; the trials go
    to the job as a stream, a results or tracks DataFrame through a temporary
    Arrow file (in ``tempfile.gettempdir()``, removed at the end). Raises
    :class:`~dsest.errors.ConfigError` for a bad parameter or ``out_dir``
    (before any work) and :class:`~dsest.errors.InputError` for bad input;
    either leaves ``out_dir`` as it was.
    """
    from dsest.jobs.report import report_dir

    config = _report_config(test, alpha, p_adjust, vector, dpi, free_y, observer, jobs, by)
    with _rekeyed("output", "out_dir"):
        dest = publish.check_folder_destination(_path(out_dir, "out_dir"))
    given = {"results": results, "samples": samples, "tracks": tracks}
    tables = {k: _table_of(v, k) for k, v in given.items() if v is not None}
    shown = {k: _shown(v, k) for k, v in given.items() if v is not None}
    command = _call(
        "report",
        shown["results"],
        **{k: _Shown(v) for k, v in shown.items() if k != "results"},
        out_dir=str(out_dir),
        test=test,
        alpha=config.alpha,
        p_adjust=p_adjust,
        vector=vector,
        dpi=dpi,
        free_y=free_y,
        observer=observer,
        **({"by": list(by)} if by else {}),
    )
    # The largest in-memory input (the trials) is streamed as the job's one stdin; any
    # other one goes through a temporary Arrow IPC file.
    streamed = next(
        (k for k in ("samples", "tracks", "results") if tables.get(k) is not None), None
    )
    with tempfile.TemporaryDirectory(prefix="dsest-") as tmp:
        paths: dict[str, str] = {}
        names: dict[str, str] = {}  # path read -> name in errors and provenance
        stdin: _ArrowStream | None = None
        for key, arg in given.items():
            if arg is None:
                continue
            table = tables[key]
            if table is None:
                paths[key] = _path(arg, key)
                continue
            if key == streamed:
                paths[key], stdin = tableio.STDIO, _ArrowStream(table)
            else:
                paths[key] = str(Path(tmp) / f"{key}.arrow")
                _write_temp(table, Path(paths[key]))
            names[paths[key]] = _LABEL.format(key)
        with _rekeyed("output", "out_dir"):
            outcome = report_dir(
                paths["results"],
                dest,
                config,
                command,
                samples=paths.get("samples"),
                tracks=paths.get("tracks"),
                warn=_warn,
                stdin=stdin,
                names=names,
            )
    return outcome.directory


def run(
    config: PathArg | Mapping[str, Any] | None = None,
    *,
    out_dir: PathArg,
    protocol_preset: str = "paper",
    methods: str | Sequence[str] = METHODS,
    offsets: str = "start",
    ci_level: float | None = DEFAULT_CI_LEVEL,
    eps_m: float = DEFAULT_EPS_M,
    model: str | None = None,
    velocity_window_s: float | None = None,
    robot: str | os.PathLike[str] | None = None,
    test: str = "rank-sum",
    alpha: float = 0.05,
    p_adjust: str = "none",
    vector: str = "pdf",
    dpi: int = 300,
    free_y: bool = False,
    observer: str | None = None,
    emit_logs: PathArg | None = None,
    log_format: str = "csv",
    jobs: int = 1,
    **overrides: Any,
) -> pl.DataFrame:
    """Simulate, estimate and report into the folder ``out_dir`` (``dsest run``).

    ``config``, ``protocol_preset`` and ``overrides``: the simulator configuration, as for
    :func:`simulate` (``protocol_preset="limb"``: ``--protocol limb``). The estimate's keywords
    are :func:`estimate`'s, with ``velocity_window_s`` (s, ``"kb"`` only, as for
    :func:`track`); ``model`` None is the run's policy (:func:`dsest.jobs.run.run_model`):
    ``"kb"`` for simulated limbs, ``"k"`` otherwise, and a ``"kb"`` fit of simulated limbs
    without ``robot`` takes the simulated robots' own dynamics off. The report's keywords
    are :func:`report`'s. ``emit_logs``: also write per-trial hardware-style logs (and a
    manifest) into this folder, in ``log_format`` (``"csv"``, ``"mcap"`` or ``"mat"``).

    ``out_dir`` gets ``trials.parquet``, ``results.parquet`` and the report, built beside it
    and swapped in whole, as on the command line (files of yours in it are kept). Returns
    the results (``out_dir/results.parquet``, with its provenance). Raises
    :class:`~dsest.errors.ConfigError` naming the keyword for a bad parameter (before any
    work) and :class:`~dsest.errors.InputError` for an unstable dyad; either leaves
    ``out_dir`` as it was.
    """
    from dsest.jobs.run import run_dir, run_model, with_simulated_robots

    jobs = _integer(jobs, "jobs")
    cfg, inputs, shown = _synth_config(config, protocol_preset, overrides)
    chosen = run_model(cfg, None if model is None else _choice(model, "model"))
    estimate_config = with_simulated_robots(
        cfg,
        _estimate_config(methods, offsets, ci_level, eps_m, jobs, chosen, robot, velocity_window_s),
    )
    report_config = _report_config(test, alpha, p_adjust, vector, dpi, free_y, observer, jobs)
    if emit_logs is not None:
        emit_logs = _path(emit_logs, "emit_logs")
    log_format = _choice(log_format, "log_format")
    preset = {"protocol_preset": protocol_preset} if protocol_preset != "paper" else {}
    model_keys: dict[str, Any] = {} if model is None else {"model": model}
    if velocity_window_s is not None:
        model_keys["velocity_window_s"] = estimate_config.velocity_window_s
    if robot is not None:
        model_keys["robot"] = str(robot)
    logs = {} if emit_logs is None else {"emit_logs": emit_logs, "log_format": log_format}
    command = _call(
        "run",
        *shown,
        out_dir=str(out_dir),
        **preset,
        methods=list(estimate_config.methods),
        offsets=estimate_config.offsets,
        ci_level=estimate_config.ci_level,
        eps_m=estimate_config.eps_m,
        **model_keys,
        test=test,
        alpha=report_config.alpha,
        p_adjust=p_adjust,
        vector=vector,
        dpi=dpi,
        free_y=free_y,
        observer=observer,
        **logs,
        **overrides,
    )
    with _rekeyed("output", "out_dir"):
        outcome = run_dir(
            cfg,
            _path(out_dir, "out_dir"),
            command,
            estimate_config,
            report_config,
            warn=_warn,
            synth_inputs=inputs,
            logs_dir=emit_logs,
            log_format=log_format,
            jobs=jobs,
        )
    return read(outcome.results)


def _engine(scheduler: str, jobs: int) -> Any:
    """The engine of ``scheduler`` (``local``, ``dask://HOST:PORT`` or ``slurm``) and ``jobs``."""
    from dsest.engine import EngineSpec

    return EngineSpec(scheduler=_choice(scheduler, "scheduler"), jobs=_integer(jobs, "jobs"))


def sweep(
    grid: PathArg | Mapping[str, Any],
    *,
    out_dir: PathArg,
    scheduler: str = "local",
    jobs: int = 1,
    chunk: int | None = None,
    force: bool = False,
    dpi: int = 200,
) -> pl.DataFrame:
    """Run a simulation study over simulator keys into ``out_dir`` (``dsest sweep``).

    ``grid``: a grid file (TOML) or the same tables as a dict (``base``, ``grid``,
    ``linked``, ``sample``, ``estimate``; docs/sweeps.md). ``out_dir``: the sweep folder;
    a rerun computes only the configurations missing from its ``parts/`` (``force``:
    all of them again). ``scheduler``: ``"local"`` (``jobs`` worker processes),
    ``"dask://HOST:PORT"`` or ``"slurm"`` (``pip install 'dsest[cluster]'``; the SLURM
    sizes take their defaults here, the command line sets them). ``chunk``:
    configurations per task (None: about 1 s of work each). ``dpi``: the figures'.

    Returns the sweep's results (``out_dir/results.parquet``): one row per configuration
    x condition x method, the swept keys as columns, the median APE (%) and signed error
    (N/m) of the condition's trials. Raises :class:`~dsest.errors.ConfigError` naming
    the key for a bad grid or parameter, a grid too big for the memory or the time (the
    configurations are counted, not built), or a ``scheduler`` that is not one, before
    any work.
    """
    from dsest.jobs.sweep import load_grid, parse_grid
    from dsest.jobs.sweep import sweep as run

    if isinstance(grid, Mapping):
        spec, inputs, shown = parse_grid(grid, "<grid dict>"), None, repr(dict(grid))
    else:
        path = _path(grid, "grid")
        spec, inputs, shown = load_grid(path), provenance.input_record(path), repr(path)
    if chunk is not None:
        chunk = _integer(chunk, "chunk")
    if not isinstance(force, bool):
        raise ConfigError(f"must be True or False, got {force!r}", key="force")
    engine = _engine(scheduler, jobs)
    command = _call(
        "sweep", shown, out_dir=str(out_dir), scheduler=scheduler, chunk=chunk, force=force
    )
    with _rekeyed("output", "out_dir"):
        run(
            spec,
            _path(out_dir, "out_dir"),
            command,
            engine,
            chunk=chunk,
            force=force,
            dpi=_integer(dpi, "dpi"),
            grid_record=inputs,
            warn=_warn,
        )
    return pl.read_parquet(Path(out_dir) / "results.parquet")


def plan(
    *,
    k_from: float,
    k_to: float,
    out_dir: PathArg,
    delay_s: float = 0.0,
    method: str = "nwls",
    power: float = 0.8,
    alpha: float = 0.05,
    repeats: Sequence[int] = tuple(range(2, 21)),
    durations_s: Sequence[float] = (),
    experiments: int = 200,
    axis: str = "x",
    config: PathArg | Mapping[str, Any] | None = None,
    scheduler: str = "local",
    jobs: int = 1,
    dpi: int = 200,
    **overrides: Any,
) -> pl.DataFrame:
    """How many repeats (or how long a trial) detect ``k_from`` -> ``k_to`` (``dsest plan``).

    Simulates ``experiments`` experiments of each repeat count of ``repeats`` at both
    stiffnesses (N/m) with one-way delay ``delay_s`` (s) on ``axis``, fits every trial
    with ``method``, compares the two groups' k_hat by the two-sided rank-sum test at
    ``alpha`` and writes ``out_dir`` (power.csv, power.md, power.png,
    estimates.parquet). ``durations_s``: trial lengths to try (s; empty: the
    simulator's). ``config`` and ``overrides``: the simulator configuration, as for
    :func:`simulate` (its protocol is replaced by the plan's). ``scheduler``/``jobs``:
    as for :func:`sweep`.

    Returns the power table: per trial length and repeat count the power reached
    (``power``, with its 95 % Clopper-Pearson interval ``power_low``, ``power_high``).
    Raises :class:`~dsest.errors.ConfigError` naming the key for a bad parameter (a plan
    too big for the memory or the time: ``repeats``, ``experiments`` or ``durations_s``,
    a range of repeats counted, not listed) and :class:`~dsest.errors.InputError` for an
    unstable protocol, before any work.
    """
    from dsest.jobs.plan import PlanSpec, check_size, power_table
    from dsest.jobs.plan import plan as run

    base, inputs, shown = _synth_config(config, "paper", overrides)
    engine = _engine(scheduler, jobs)
    if (
        isinstance(repeats, range)
        and len(repeats)
        or (isinstance(repeats, Sequence) and len(repeats) > 100_000)
    ):
        # the size guard before a long sequence is copied (a short one is checked by
        # plan()): a range's largest count is its end; any other's is at least its length
        # (the counts are distinct and >= 1)
        largest = max(repeats[0], repeats[-1]) if isinstance(repeats, range) else len(repeats)
        check_size(
            counts=len(repeats),
            n_max=largest,
            experiments=_integer(experiments, "experiments"),
            durations_s=tuple(_number(d, "durations_s") for d in durations_s),
            base=base,
            engine=engine,
        )
    with _rekeyed("target", "power"), _rekeyed("methods", "method"):
        spec = PlanSpec(
            k_from=_number(k_from, "k_from"),
            k_to=_number(k_to, "k_to"),
            delay_s=_number(delay_s, "delay_s"),
            method=_choice(method, "method"),
            target=_number(power, "power"),
            alpha=_number(alpha, "alpha"),
            repeats=tuple(_integer(n, "repeats") for n in repeats),
            durations_s=tuple(_number(d, "durations_s") for d in durations_s),
            experiments=_integer(experiments, "experiments"),
            axis=_choice(axis, "axis"),
            base=base,
        )
        for d in spec.lengths:  # every simulator key checked before any work
            spec.protocol_config(d)
    command = _call(
        "plan",
        *shown,
        k_from=spec.k_from,
        k_to=spec.k_to,
        delay_s=spec.delay_s,
        method=spec.method,
        power=spec.target,
        alpha=spec.alpha,
        repeats=list(spec.repeats),
        durations_s=list(spec.durations_s),
        experiments=spec.experiments,
        axis=spec.axis,
        out_dir=str(out_dir),
        **overrides,
    )
    with _rekeyed("output", "out_dir"):
        outcome = run(
            spec,
            _path(out_dir, "out_dir"),
            command,
            engine,
            dpi=_integer(dpi, "dpi"),
            inputs=inputs,
            warn=_warn,
        )
    return power_table(outcome)


class _Shown(str):
    """A label that shows as itself in a call (``<samples DataFrame>``, ``'trials.parquet'``)."""

    def __repr__(self) -> str:
        return str(self)
