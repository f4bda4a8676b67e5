"""Hardware-style logs from simulated trials: the round trip synth -> logs -> ingest.

:func:`emit_logs` writes, per trial, an expert log and a novice log as a lab's
robots would: each on its own clock (an arbitrary reading at the trial start,
so the two clocks are offset) and with its own irregular sample instants, the
values interpolated from the simulated samples at those instants. It also
writes ``manifest.csv`` (one row per trial, with each trial's clock offset of
the novice relative to the expert) and ``mapping.toml`` that read them back::

    dsest ingest synth --duration 20 --emit-logs logs --log-format csv -o direct.parquet
    dsest ingest csv --manifest logs/manifest.csv --mapping logs/mapping.toml -o logs.parquet

What each format looks like:

- ``csv``: H-MAN-like MATLAB/.NET logger at about 200 Hz with irregular
  intervals (±20 %), time in ms since the logger started, positions in mm,
  the novice's force with the sensor's sign (mapping ``scale = -1``).
- ``mcap``: ROS 2 at 100 Hz with ±5 % timer jitter, written with
  ``mcap_ros2.writer``: expert ``geometry_msgs/msg/PoseStamped`` (x1),
  ``WrenchStamped`` (f1) and ``PointStamped`` (the received x2_hat), novice
  ``sensor_msgs/msg/JointState`` with joints ``axis_x``/``axis_y`` (x2 as
  position, f2 as effort); time from ``header.stamp`` (Unix epoch).
- ``mat``: HEBI-like 500 Hz export written with ``scipy.io.savemat``: the
  expert as a struct of vectors plus the received x2_hat as a timeseries struct
  (Time, Data); the novice as a Simulink "Structure With Time" scope.

The expert logs x1, f1 and the received x2_hat; x1_tilde is left to alignment
(x1 shifted by 2δ). Clocks and sample instants come from a random stream per
trial derived from ``seed`` and the trial id, so a trial's logs do not depend
on the other trials.

Network trials (the packet model: tables with ``delay_x2_hat_s``) are logged as
a packet-based controller does: at each expert row the packet it holds, i.e.
the received ``x2_hat`` with its send stamp ``x2_hat_sent`` (the novice's
clock) and, for the ``echo`` observer, the echo copy ``x1_tilde`` with its stamp
``x1_tilde_sent`` (the expert's own clock); the ``shift`` observer's logs have
no echo. Before the first packet arrived the stamps are those of the rest
(≤ 0 s trial time, where every position is 0). Trials of the two observers
need two mappings, so with both the ``shift`` ones go to ``manifest_shift.csv``
and ``mapping_shift.toml``; ``manifest.csv`` holds the others.

``novice_drift_ppm`` makes the novice's clock run fast by that many parts per
million (``t_n = (1 + ρ) t_e + c``, its stamps included), with the manifest's
offset right at the trial start: the test case of ``--drift``
(docs/clock-drift.md).
"""

from __future__ import annotations

import functools
import hashlib
from collections.abc import Iterable
from pathlib import Path
from typing import Any

import numpy as np
import pyarrow as pa

from dsest.errors import ConfigError
from dsest.ingest import schema
from dsest.ingest.drift import MAX_DRIFT_PPM, PPM
from dsest.ingest.emit_formats import (
    MAPPINGS,
    MCAP_PACKET_X2_HAT,
    STAMP_LINES,
    Log,
    atomic,
    write_csv_frame,
)
from dsest.ingest.emit_formats import write_csv as _write_csv  # emit._write_csv: tests patch it
from dsest.ingest.emit_formats import write_mat as _write_mat
from dsest.ingest.emit_formats import write_mcap as _write_mcap

__all__ = [
    "EPOCH_S",
    "JITTER",
    "LOG_FORMATS",
    "LOG_RATE_HZ",
    "emit_logs",
    "is_network",
    "mapping_text",
    "observer_of",
]

LOG_FORMATS: tuple[str, ...] = ("csv", "mcap", "mat")
#: Nominal log rate (Hz) and relative timing irregularity per format.
LOG_RATE_HZ: dict[str, float] = {"csv": 200.0, "mcap": 100.0, "mat": 500.0}
JITTER: dict[str, float] = {"csv": 0.2, "mcap": 0.05, "mat": 0.01}
#: The ROS 2 clock of emitted MCAP logs starts near this Unix time (s).
EPOCH_S = 1_700_000_000.0


def _rng(seed: int, trial_id: str) -> np.random.Generator:
    digest = hashlib.sha256(trial_id.encode()).digest()
    return np.random.default_rng([int(seed), int.from_bytes(digest[:8], "little")])


def _instants(rng: np.random.Generator, duration: float, fmt: str) -> np.ndarray:
    """Sample instants (s, simulation time) from 0 to ``duration`` for format ``fmt``."""
    period = 1.0 / LOG_RATE_HZ[fmt]
    n = int(np.floor(duration / period)) + 1
    if fmt == "csv":  # a free-running logger: irregular intervals that accumulate
        steps = period * (1.0 + rng.uniform(-JITTER[fmt], JITTER[fmt], size=n - 1))
        t = np.concatenate([[0.0], np.cumsum(steps)])
    else:  # a periodic timer with jitter around its ticks
        t = np.arange(n) * period
        t[1:] += period * rng.uniform(-JITTER[fmt], JITTER[fmt], size=n - 1)
    return t[t <= duration]


def _held(table: pa.Table, t: np.ndarray, instants: np.ndarray, name: str) -> np.ndarray:
    """What a controller holds at ``instants``: the value of the latest 1-kHz sample."""
    i = np.maximum(np.searchsorted(t, instants + 1e-9, side="right") - 1, 0)
    held: np.ndarray = schema.signal_array(table, name)[i]
    return held


def _sent(
    table: pa.Table, t: np.ndarray, instants: np.ndarray, age: str, base_s: float
) -> tuple[np.ndarray, bool]:
    """Send times (s, simulation time) of the packets held at ``instants`` from the age
    column ``age``; before the first arrival, the rest's (``min(t - base, 0)``). Also
    whether they never go backwards."""
    i = np.maximum(np.searchsorted(t, instants + 1e-9, side="right") - 1, 0)
    d = table.column(age).to_numpy(zero_copy_only=False).astype(np.float64)[i]
    sent = np.where(np.isnan(d), np.minimum(t[i] - base_s, 0.0), t[i] - d)
    return sent, bool(np.all(np.diff(sent) >= 0))


def is_network(table: pa.Table) -> bool:
    """Whether ``table`` is a trial of the packet network (it has the packet ages)."""
    return "delay_x2_hat_s" in table.column_names


def observer_of(table: pa.Table) -> str | None:
    """The observer (``echo`` or ``shift``) of a network trial, None for other trials."""
    if not is_network(table) or "observer" not in table.column_names:
        return None
    return str(table.column("observer")[0].as_py())


def _logs(
    table: pa.Table, rng: np.random.Generator, fmt: str, drift_ppm: float = 0.0
) -> tuple[Log, Log, float, bool]:
    """The expert and novice logs of one trial, the novice's clock offset (s) at the trial
    start and whether the packet stamps never go backwards. The novice's clock runs at
    ``1 + drift_ppm`` ppm of the expert's."""
    t = schema.signal_array(table, "t")
    t0 = t[0]
    t = t - t0
    duration = float(t[-1])

    def at(name: str, instants: np.ndarray) -> np.ndarray:
        values: np.ndarray = np.interp(instants, t, schema.signal_array(table, name))
        return values

    expert_at = _instants(rng, duration, fmt)
    novice_at = _instants(rng, duration, fmt)
    expert_clock0 = float(rng.uniform(100.0, 1000.0))
    novice_clock0 = float(rng.uniform(100.0, 1000.0))
    if fmt == "mcap":
        expert_clock0 += EPOCH_S
        novice_clock0 += EPOCH_S
    rate = 1.0 + drift_ppm * PPM

    values = {c: at(c, expert_at) for c in ("x1", "f1")}
    monotonic = True
    if is_network(table):
        values["x2_hat"] = _held(table, t, expert_at, "x2_hat")
        d12 = float(table.column("delay_12_s")[0].as_py())
        d21 = float(table.column("delay_21_s")[0].as_py())
        sent2, ordered = _sent(table, t, expert_at, "delay_x2_hat_s", d21)
        values["x2_hat_sent"] = novice_clock0 + rate * sent2
        monotonic &= ordered
        if observer_of(table) == "echo":
            values["x1_tilde"] = _held(table, t, expert_at, "x1_tilde")
            sent1, ordered = _sent(table, t, expert_at, "delay_x1_tilde_s", d12 + d21)
            values["x1_tilde_sent"] = expert_clock0 + sent1
            monotonic &= ordered
    else:
        values["x2_hat"] = at("x2_hat", expert_at)
    expert = Log(expert_at + expert_clock0, values)
    novice = Log(novice_clock0 + rate * novice_at, {c: at(c, novice_at) for c in ("x2", "f2")})
    return expert, novice, expert_clock0 - novice_clock0, monotonic


def mapping_text(
    log_format: str, network: bool = False, echo: bool = False, monotonic: bool = True
) -> str:
    """The mapping of emitted logs in ``log_format``: with ``network``, the packet stamps
    (``monotonic = false`` unless ``monotonic``) and, with ``echo``, the echo copy."""
    text = MAPPINGS[log_format]
    if not network:
        return text.replace("{network}\n", "")
    lines = STAMP_LINES[log_format]
    extra = (lines[0] + (lines[1] if echo else "")).replace(
        "{monotonic}", "" if monotonic else ", monotonic = false"
    )
    if log_format == "mcap":
        start = text.index("x2_hat = ")
        text = text[:start] + MCAP_PACKET_X2_HAT + text[text.index("\n", start) + 1 :]
    return text.replace("{network}\n", extra)


def emit_logs(
    trials: Iterable[pa.Table],
    folder: Path,
    log_format: str,
    seed: int,
    *,
    novice_drift_ppm: float = 0.0,
) -> Path:
    """Write hardware-style logs of ``trials`` into ``folder``; return the manifest's path.

    ``trials`` are trials-schema tables (with ``x2`` and ``f2``; network trials
    with their packet ages and observer); ``log_format`` is ``csv``, ``mcap`` or
    ``mat``; ``seed`` fixes the clocks and sample instants; the novice's clock
    runs ``novice_drift_ppm`` ppm fast (0: no drift). Writes
    ``<trial_id>_expert.<ext>`` and ``<trial_id>_novice.<ext>`` per trial, then
    ``mapping.toml`` and, last, ``manifest.csv`` (so a complete manifest means
    complete logs); with network trials of both observers, the ``shift`` ones
    are listed in ``manifest_shift.csv`` with ``mapping_shift.toml``. Every file
    is written atomically.
    """
    import polars as pl  # start-up time: polars only when logs are emitted

    if log_format not in LOG_FORMATS:
        raise ConfigError(
            f"must be one of {', '.join(LOG_FORMATS)}, got {log_format!r}", key="log_format"
        )
    if not (np.isfinite(novice_drift_ppm) and abs(novice_drift_ppm) <= MAX_DRIFT_PPM):
        raise ConfigError(
            f"must be a finite drift of at most ±{MAX_DRIFT_PPM:g} ppm, got {novice_drift_ppm!r}",
            key="novice_drift_ppm",
        )
    folder = Path(folder)
    if folder.exists() and not folder.is_dir():
        raise ConfigError("exists and is not a folder", key=str(folder))
    folder.mkdir(parents=True, exist_ok=True)
    rows: dict[str | None, list[dict[str, Any]]] = {}
    monotonic = True
    for table in trials:
        tid = schema.trial_id_of(table)
        for name in ("x2", "f2"):
            if not schema.has_signal(table, name):
                raise ValueError(f"trial {tid!r} has no {name}; logs need the novice's own sensors")
        axis = str(table.column("axis")[0].as_py())
        rng = _rng(seed, tid)
        expert, novice, offset, ordered = _logs(table, rng, log_format, novice_drift_ppm)
        monotonic &= ordered
        if log_format == "csv":
            files = _write_csv(folder, tid, axis, expert, novice)
        elif log_format == "mcap":
            files = _write_mcap(folder, tid, axis, expert, novice, rng)
        else:
            files = _write_mat(folder, tid, axis, expert, novice)
        rows.setdefault(observer_of(table), []).append(
            {
                "trial_id": tid,
                "expert": files[0],
                "novice": files[1],
                "axis": axis,
                "delay_s": float(table.column("delay_s")[0].as_py()),
                "k0_nominal": table.column("k0_nominal")[0].as_py(),
                "repeat": table.column("repeat")[0].as_py(),
                "novice_offset_s": f"{offset:.9f}",  # ns, without 9 decimals on other numbers
            }
        )
    groups = list(rows) or [None]
    main = "echo" if "echo" in groups else groups[0]
    for observer in sorted(groups, key=lambda g: g == main):  # the main manifest last
        suffix = "" if observer == main else f"_{observer}"
        text = mapping_text(
            log_format, network=observer is not None, echo=observer == "echo", monotonic=monotonic
        )

        def write_mapping(tmp: str, text: str = text) -> None:
            Path(tmp).write_text(text, encoding="utf-8")

        frame = pl.DataFrame(
            rows.get(observer, []),
            schema={
                "trial_id": pl.String,
                "expert": pl.String,
                "novice": pl.String,
                "axis": pl.String,
                "delay_s": pl.Float64,
                "k0_nominal": pl.Float64,
                "repeat": pl.Int64,
                "novice_offset_s": pl.String,
            },
        )
        atomic(folder / f"mapping{suffix}.toml", write_mapping)
        atomic(folder / f"manifest{suffix}.csv", functools.partial(write_csv_frame, frame))
    return folder / "manifest.csv"
