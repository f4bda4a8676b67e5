"""A sweep's configurations, its engine tasks and their parts (docs/sweeps.md).

Each configuration is simulated in memory (:func:`dsest.jobs.synth.iter_synth_trials`),
every trial is fitted by the trial step of ``dsest estimate``
(:func:`dsest.jobs.estimate.trial_fitter`), and the fits are reduced per condition x
method (:func:`dsest.stats.summary.condition_summary`): a few rows per configuration.
Configurations go to the engine (:mod:`dsest.engine`) in chunks, one task per chunk
(:func:`run_chunk`, the task every engine runs: this module is what a worker imports);
each task publishes its rows as one Parquet part, ``SWEEP/parts/part-HASH.parquet``,
atomically. A part's metadata lists the hashes of its configurations
(:func:`config_hash`), so a rerun computes only the configurations no part holds.
"""

from __future__ import annotations

import hashlib
import json
import math
import os
import time
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import polars as pl
import pyarrow as pa
import pyarrow.parquet as pq

import dsest
from dsest import publish, tableio
from dsest.errors import ConfigError, DegenerateFitError, InputError
from dsest.ingest.synth import config as synth_config
from dsest.ingest.synth.config import SynthConfig
from dsest.jobs.estimate import EstimateConfig, trial_fitter
from dsest.jobs.sweep_costs import estimated_seconds
from dsest.jobs.sweep_spec import SweepSpec, grid_error, nest, resolved_base
from dsest.jobs.synth import iter_synth_trials
from dsest.stats.summary import SUMMARY_COLUMNS, condition_summary

#: Version of the configuration hash and of the part layout (a change redoes every part).
FORMAT_VERSION = 1
#: Key of a part's record (its configurations' hashes) in its Parquet key-value metadata.
PART_KEY = b"dsest_sweep_part"
#: The sweep folder's subfolder of parts.
PARTS = "parts"
#: Estimated work per task when the chunk size is automatic, s (a task costs the engine
#: about 1-10 ms: 1 s keeps that below 1 % and a kill loses at most a second per worker).
TASK_TARGET_S = 1.0
MAX_CHUNK = 256
#: Columns of a part and of the results table after the configuration's keys: the status,
#: then the report's summary row (text: axis, method; n an integer; the rest numbers).
PART_SCHEMA = pa.schema(
    [
        pa.field("config_hash", pa.string(), nullable=False),
        pa.field("status", pa.string(), nullable=False),
        pa.field("error", pa.string()),
    ]
    + [
        pa.field(
            c, pa.string() if c in ("axis", "method") else pa.int64() if c == "n" else pa.float64()
        )
        for c in SUMMARY_COLUMNS
    ]
)


@dataclass(frozen=True)
class Configuration:
    """One configuration of a sweep: its index (file order), hash, resolved simulator
    configuration and swept values."""

    index: int
    digest: str
    config: SynthConfig
    values: tuple[Any, ...]


@dataclass(frozen=True)
class ChunkTask:
    """The configurations one engine task simulates, estimates and publishes as one part
    (picklable: it goes to the workers). ``part``: the part's absolute path."""

    part: str
    configurations: tuple[Configuration, ...]
    estimate: EstimateConfig


@dataclass(frozen=True)
class ChunkOutcome:
    """What one task did: configurations done, how many failed, trials fitted, seconds."""

    part: str
    configurations: int
    failed: int
    trials: int
    seconds: float


# -- configurations ----------------------------------------------------------------------------


def config_hash(config: SynthConfig, estimate: EstimateConfig) -> str:
    """What identifies a configuration's results: SHA-256 of the resolved simulator
    configuration, the estimator options and the dsest version (hex)."""
    record = {
        "format": FORMAT_VERSION,
        "dsest_version": dsest.__version__,
        "config": config.to_dict(),
        "estimate": {k: v for k, v in estimate.record().items() if k != "jobs"},
    }
    return hashlib.sha256(json.dumps(record, sort_keys=True).encode()).hexdigest()


def configurations(spec: SweepSpec) -> list[Configuration]:
    """Every configuration of ``spec``, resolved and validated, in order (ConfigError
    naming the configuration's swept values for one the simulator refuses)."""
    base = resolved_base(spec.base)
    out = []
    for index, values in enumerate(spec.assignments()):
        try:
            config = synth_config.validate(synth_config.merge(base, nest(values)))
        except ConfigError as exc:
            raise grid_error(spec.source, f"configuration {index} {values}", str(exc)) from None
        out.append(
            Configuration(index, config_hash(config, spec.estimate), config, tuple(values.values()))
        )
    return out


def auto_chunk(todo: Sequence[Configuration], estimate: EstimateConfig, workers: int) -> int:
    """Configurations per task: about :data:`TASK_TARGET_S` of projected work, but at least
    4 tasks per worker when there is enough work, at most :data:`MAX_CHUNK`."""
    if not todo:
        return 1
    cost = max(estimated_seconds(todo[0].config, estimate), 1e-6)
    chunk = max(1, int(TASK_TARGET_S // cost))
    balance = max(1, math.ceil(len(todo) / (4 * workers)))
    return max(1, min(chunk, balance, MAX_CHUNK))


def part_name(digests: Sequence[str]) -> str:
    """A part's file name: ``part-`` and 16 hex digits of the hash of its configurations."""
    return f"part-{hashlib.sha256(''.join(digests).encode()).hexdigest()[:16]}.parquet"


# -- one configuration, one task -------------------------------------------------------------


def evaluate(config: SynthConfig, estimate: EstimateConfig) -> tuple[pl.DataFrame, int]:
    """Simulate ``config`` in memory, fit every trial with the trial step of ``dsest
    estimate``, reduce per condition x method; returns (summary rows, trial count).

    The rows are :func:`dsest.stats.summary.condition_summary`'s: ``axis``, ``k0_nominal``
    (N/m), ``delay_s`` (s), ``method``, ``n`` and the median and quartiles of the APE and
    of the signed error (%), mean ``k_hat`` and ``k_ref`` (N/m). An unstable or diverging
    configuration raises :class:`InputError`, a fit without excitation
    :class:`DegenerateFitError`.
    """
    fit = trial_fitter(estimate, "sweep")
    rows: list[dict[str, Any]] = []
    trials = 0
    for table in iter_synth_trials(config):
        fitted, _ = fit(table)
        rows.extend(
            {k: r[k] for k in ("axis", "k0_nominal", "delay_s", "method", "k_hat", "k_ref")}
            for r in fitted
        )
        trials += 1
    frame = pl.DataFrame(
        rows,
        schema={
            "axis": pl.String,
            "k0_nominal": pl.Float64,
            "delay_s": pl.Float64,
            "method": pl.String,
            "k_hat": pl.Float64,
            "k_ref": pl.Float64,
        },
    )
    return condition_summary(frame), trials


def run_chunk(task: ChunkTask) -> ChunkOutcome:
    """Evaluate a chunk's configurations and publish their rows as one part: the task of
    every engine. A configuration the simulator or the fits refuse becomes one ``failed``
    row with the message (the sweep goes on)."""
    start = time.perf_counter()
    frames: list[pl.DataFrame] = []
    failed = trials = 0
    for c in task.configurations:
        try:
            rows, n = evaluate(c.config, task.estimate)
        except (InputError, DegenerateFitError) as exc:
            failed += 1
            frames.append(
                pl.DataFrame(
                    {
                        "config_hash": [c.digest],
                        "status": ["failed"],
                        "error": [str(exc).replace("\n", " ")],
                    }
                )
            )
            continue
        trials += n
        frames.append(
            rows.with_columns(
                pl.lit(c.digest).alias("config_hash"),
                pl.lit("ok").alias("status"),
                pl.lit(None, pl.String).alias("error"),
            )
        )
    table = pa.Table.from_pylist(
        pl.concat(frames, how="diagonal_relaxed").to_dicts(), schema=PART_SCHEMA
    )
    record = {
        "version": FORMAT_VERSION,
        "dsest_version": dsest.__version__,
        "configs": [c.digest for c in task.configurations],
    }
    tableio.write_table(task.part, table, {PART_KEY: json.dumps(record).encode()})
    return ChunkOutcome(
        task.part, len(task.configurations), failed, trials, time.perf_counter() - start
    )


# -- the parts on disk ------------------------------------------------------------------------


def read_part_record(path: str | Path) -> list[str] | None:
    """The configuration hashes a part holds (None: not a part, or unreadable)."""
    try:
        meta = pq.read_metadata(path).metadata or {}
        record = json.loads(meta[PART_KEY])
    except (OSError, KeyError, ValueError, UnicodeDecodeError):
        return None
    configs = record.get("configs") if isinstance(record, dict) else None
    return [str(c) for c in configs] if isinstance(configs, list) else None


def existing_parts(parts: Path) -> dict[Path, list[str]]:
    """The parts in ``parts`` and their configurations; temporaries of dead runs removed."""
    out: dict[Path, list[str]] = {}
    if not parts.is_dir():
        return out
    for entry in sorted(os.scandir(parts), key=lambda e: e.name):
        if entry.name.startswith(".") and entry.name.endswith(".tmp"):
            # a killed task's temporary: removed when its process is gone
            publish.remove_stale(parts / entry.name[1:].rsplit(".", 3)[0])
            continue
        if entry.name.endswith(".parquet") and not entry.name.startswith("."):
            configs = read_part_record(entry.path)
            if configs is not None:
                out[Path(entry.path)] = configs
    return out


def held_configurations(parts: Path) -> int:
    """How many configuration hashes the parts in ``parts`` hold (read-only; an upper
    bound of this grid's configurations already done)."""
    if not parts.is_dir():
        return 0
    return sum(len(read_part_record(p) or ()) for p in parts.glob("part-*.parquet"))


__all__ = [
    "FORMAT_VERSION",
    "MAX_CHUNK",
    "PARTS",
    "PART_KEY",
    "PART_SCHEMA",
    "TASK_TARGET_S",
    "ChunkOutcome",
    "ChunkTask",
    "Configuration",
    "auto_chunk",
    "config_hash",
    "configurations",
    "evaluate",
    "existing_parts",
    "held_configurations",
    "part_name",
    "read_part_record",
    "run_chunk",
]
