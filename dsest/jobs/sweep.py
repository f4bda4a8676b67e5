"""``dsest sweep GRID.toml -o SWEEP/``: a simulation study over simulator keys, on an engine,
incremental (docs/sweeps.md).

A grid file names the simulator keys to vary (:func:`load_grid`): ``[base]`` is a
simulator configuration (the keys of docs/simulator.md, over the built-in H-MAN preset),
``[grid]`` maps keys to lists of levels (their Cartesian product), ``[[linked]]`` tables
vary several keys together (element by element), ``[sample]`` draws ``n`` random points
from ranges with its own seed; ``[estimate]`` sets the estimators. Every configuration is
the base with one level of each factor.

Each configuration is simulated in memory (:func:`dsest.jobs.synth.iter_synth_trials`),
every trial is fitted by the trial step of ``dsest estimate``
(:func:`dsest.jobs.estimate.trial_fitter`), and the fits are reduced per condition x
method (:func:`dsest.stats.summary.condition_summary`): a few rows per configuration.
Configurations go to the engine (:mod:`dsest.engine`) in chunks, one task per chunk;
each task publishes its rows as one Parquet part, ``SWEEP/parts/part-HASH.parquet``,
atomically (:mod:`dsest.publish`). A part's metadata lists the hashes of its
configurations (:func:`config_hash`: the resolved simulator configuration, the
estimator options and the dsest version), so a rerun, or a run after a kill, only
computes the configurations that no part holds; ``force`` removes the parts of this
sweep's configurations first. At the end the results table, the summary tables and
the figures are written from the parts (:func:`finish`).
"""

from __future__ import annotations

import hashlib
import itertools
import json
import math
import os
import time
import tomllib
import zlib
from collections.abc import Callable, Iterator, Mapping, Sequence
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np
import polars as pl
import pyarrow as pa
import pyarrow.parquet as pq

import dsest
from dsest import engine as engines
from dsest import provenance, publish, tableio
from dsest.engine import EngineSpec, check_engine, open_engine, run_time_problem
from dsest.errors import ConfigError, DegenerateFitError, InputError
from dsest.ingest import guards
from dsest.ingest.synth import config as synth_config
from dsest.ingest.synth.config import SynthConfig
from dsest.jobs.estimate import EstimateConfig, trial_fitter
from dsest.progress import Progress, no_progress
from dsest.stats.summary import SUMMARY_COLUMNS, condition_summary

#: Version of the configuration hash and of the part layout (a change redoes every part).
FORMAT_VERSION = 1
#: Key of a part's record (its configurations' hashes) in its Parquet key-value metadata.
PART_KEY = b"dsest_sweep_part"
PARTS = "parts"
RESULTS = "results.parquet"
SUMMARY_CSV, SUMMARY_MD = "summary.csv", "summary.md"
#: The grid file's top-level tables.
GRID_TABLES = ("base", "grid", "linked", "sample", "estimate")
#: ``[estimate]`` keys (EstimateConfig fields); intervals are not computed in a sweep.
ESTIMATE_KEYS = ("methods", "eps_m", "offsets")
#: Distributions of ``[sample.ranges]``: ``[low, high]`` is uniform.
DISTRIBUTIONS = ("uniform", "log", "choice")

#: Measured cost of a configuration (bench/bench_sweep.py, 3 methods): a fixed part (setting
#: up its simulation), seconds per internal step (the trials of a configuration are stepped
#: together), per fitted trial and per sample of a fitted trial (the sensitivity grid's
#: 40 trials of 60 s at 1 kHz: 0.83 s per configuration, 0.39 s of it stepping).
CONFIG_S = 0.012
STEP_S = 6.5e-6
FIT_S = 2e-3
FIT_SAMPLE_S = 1.4e-7
#: Estimated work per task when the chunk size is automatic, s (a task costs the engine
#: about 1-10 ms: 1 s keeps that below 1 % and a kill loses at most a second per worker).
TASK_TARGET_S = 1.0
MAX_CHUNK = 256
#: What a configuration holds in this process, bytes: resolved, hashed, its swept values
#: and its row of the key frame (measured 0.9 KiB resolved, sharing the base's tables).
CONFIG_BYTES = 2048
#: A results row (configuration x condition x method) in the parts read back, the results
#: frame and the summary's working copies, bytes.
ROW_BYTES = 1024
#: Resolving, validating and hashing one configuration in this process, s (measured 0.95 ms).
RESOLVE_S = 1e-3
#: Configurations whose simulation is projected before any work (the size guard): each
#: factor's levels (at most this many each) and as many spread over the whole grid.
PROBES = 32

#: Names a linked group may not take (the results table's own columns).
RESERVED = ("config", "config_hash", "status", "error", *SUMMARY_COLUMNS)
#: Columns of a part and of the results table after the configuration's keys: the status,
#: then the report's summary row (text: axis, method; n an integer; the rest numbers).
PART_SCHEMA = pa.schema(
    [pa.field("config_hash", pa.string(), nullable=False),
     pa.field("status", pa.string(), nullable=False), pa.field("error", pa.string())]
    + [pa.field(c, pa.string() if c in ("axis", "method") else
                pa.int64() if c == "n" else pa.float64()) for c in SUMMARY_COLUMNS])


@dataclass(frozen=True)
class Factor:
    """One swept dimension: ``keys`` (dotted simulator keys: one for a ``[grid]`` key,
    several for a ``[[linked]]`` group or the ``[sample]``) and ``levels`` (one value per
    key in each level). ``kind``: ``grid``, ``linked`` or ``sample``."""

    keys: tuple[str, ...]
    levels: tuple[tuple[Any, ...], ...]
    kind: str = "grid"
    #: a ``[[linked]]`` group's ``name`` and one label per level (``labels``): the group is
    #: then summarised and drawn as that one text column, not key by key
    name: str | None = None
    labels: tuple[str, ...] = ()


@dataclass(frozen=True)
class SweepSpec:
    """A parsed grid file: the base configuration data (nested, as a simulator TOML
    file), the factors in file order, the estimator options and where it came from."""

    base: Mapping[str, Any]
    factors: tuple[Factor, ...]
    estimate: EstimateConfig = field(default_factory=lambda: EstimateConfig(ci_level=None))
    source: str = ""

    @property
    def keys(self) -> tuple[str, ...]:
        """Every swept key, in factor order."""
        return tuple(k for f in self.factors for k in f.keys)

    @property
    def summary_keys(self) -> tuple[str, ...]:
        """The columns summarised and drawn: each swept key, but a named linked group's
        name in place of its keys."""
        return tuple(k for f in self.factors for k in ((f.name,) if f.name else f.keys))

    def labels(self, index: int) -> dict[str, str]:
        """The named groups' labels of configuration ``index`` (name -> label)."""
        out: dict[str, str] = {}
        for f in reversed(self.factors):
            index, level = divmod(index, len(f.levels))
            if f.name:
                out[f.name] = f.labels[level]
        return out

    @property
    def size(self) -> int:
        """The number of configurations: the product of the factors' level counts."""
        return math.prod(len(f.levels) for f in self.factors)

    def assignments(self) -> Iterator[dict[str, Any]]:
        """Each configuration's swept values (key -> value), the first factor slowest."""
        for combo in itertools.product(*(f.levels for f in self.factors)):
            out: dict[str, Any] = {}
            for factor, level in zip(self.factors, combo, strict=True):
                out.update(zip(factor.keys, level, strict=True))
            yield out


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


@dataclass
class SweepSummary:
    """The outcome of a sweep: configuration counts, failures, the files written."""

    configurations: int = 0
    computed: int = 0
    skipped: int = 0
    failed: int = 0
    tasks: int = 0
    chunk: int = 0
    trials: int = 0
    seconds: float = 0.0
    task_seconds: float = 0.0
    files: list[str] = field(default_factory=list)
    #: the first failures' messages (configuration index: message)
    failures: list[str] = field(default_factory=list)


# -- the grid file ---------------------------------------------------------------------------


def _grid_error(source: str, where: str, problem: str) -> ConfigError:
    return ConfigError(f"{source}: {where}: {problem}", key="grid")


def _flatten(table: Mapping[str, Any], prefix: str = "",
             stop: Callable[[Any], bool] = lambda v: False) -> dict[str, Any]:
    """Dotted keys of a nested table (``{"axis": {"x": {"m1": v}}}`` -> ``axis.x.m1``);
    a value for which ``stop`` is true is a leaf even when it is a table."""
    out: dict[str, Any] = {}
    for key, value in table.items():
        name = f"{prefix}{key}"
        if isinstance(value, Mapping) and not stop(value):
            out.update(_flatten(value, f"{name}.", stop))
        else:
            out[name] = value
    return out


def _nest(assignments: Mapping[str, Any]) -> dict[str, Any]:
    """Dotted keys back to a nested table (the shape a simulator TOML file has)."""
    out: dict[str, Any] = {}
    for key, value in assignments.items():
        synth_config.set_key(out, key, value)
    return out


def _check_key(source: str, where: str, base: Mapping[str, Any], key: str, value: Any) -> None:
    """Refuse a swept key the simulator does not know, or a level it refuses."""
    try:
        synth_config.validate(synth_config.merge(resolved_base(base), _nest({key: value})))
    except ConfigError as exc:
        raise _grid_error(source, f"{where} {key} = {json.dumps(value)}",
                          str(exc)) from None


def _levels(source: str, where: str, key: str, value: Any, distinct: bool = True
            ) -> list[Any]:
    if not isinstance(value, list) or not value:
        raise _grid_error(source, f"{where} {key}",
                          "must be a non-empty list of levels, e.g. [0.0, 0.1]")
    seen = [json.dumps(v, sort_keys=True) for v in value]
    if distinct and len(set(seen)) != len(seen):
        raise _grid_error(source, f"{where} {key}", f"has repeated levels {value}")
    return list(value)


def _distribution(value: Any) -> bool:
    return isinstance(value, Mapping) and len(value) == 1 and next(iter(value)) in DISTRIBUTIONS


def _draw(source: str, key: str, spec: Any, n: int, seed: int) -> list[Any]:
    """``n`` values of one sampled key from its own stream (keyed by the seed and the key's
    name, so adding a key or raising n leaves the other draws as they were)."""
    rng = np.random.default_rng([seed, zlib.crc32(key.encode())])
    where = f"[sample.ranges] {key}"
    kind, args = ("uniform", spec) if isinstance(spec, list) else next(iter(spec.items()))
    if kind == "choice":
        if not isinstance(args, list) or not args:
            raise _grid_error(source, where, "choice needs a non-empty list of values")
        return [args[int(i)] for i in rng.integers(0, len(args), size=n)]
    if (not isinstance(args, list) or len(args) != 2
            or not all(isinstance(v, int | float) and not isinstance(v, bool) for v in args)
            or not args[0] < args[1]):
        raise _grid_error(source, where, "needs a range [low, high] of numbers with low < high "
                                         "(or {log = [low, high]}, {choice = [...]})")
    low, high = float(args[0]), float(args[1])
    if kind == "log":
        if low <= 0:
            raise _grid_error(source, where, "a log-uniform range needs low > 0")
        return [float(v) for v in np.exp(rng.uniform(np.log(low), np.log(high), size=n))]
    return [float(v) for v in rng.uniform(low, high, size=n)]


def resolved_base(base: Mapping[str, Any]) -> SynthConfig:
    """The H-MAN preset with the grid's ``[base]`` keys, not validated."""
    from dsest.ingest.synth.preset import hman

    return synth_config.merge(hman(), base)


def parse_grid(data: Mapping[str, Any], source: str = "grid") -> SweepSpec:
    """A :class:`SweepSpec` from a grid file's tables (``source`` names it in errors).

    Raises :class:`ConfigError` (key ``grid``) for an unknown table, a key the simulator
    does not know, a level it refuses, empty or repeated levels, linked lists of unequal
    length, a key swept twice, a bad range, a sweep with no factor, or more
    configurations than the memory holds (:func:`check_count`: counted from the lists'
    lengths and ``[sample] n`` before any level is checked or drawn).
    """
    unknown = [k for k in data if k not in GRID_TABLES]
    if unknown:
        raise _grid_error(source, unknown[0], f"unknown table (known: {', '.join(GRID_TABLES)})")
    base = data.get("base", {})
    if not isinstance(base, Mapping):
        raise _grid_error(source, "base", "must be a table of simulator keys")
    try:
        synth_config.validate(resolved_base(base))
    except ConfigError as exc:
        raise _grid_error(source, "[base]", str(exc)) from None
    _precount(data, source, base)
    factors: list[Factor] = []
    grid = data.get("grid", {})
    if not isinstance(grid, Mapping):
        raise _grid_error(source, "grid", "must be a table of keys and lists of levels")
    for key, value in _flatten(grid).items():
        levels = _levels(source, "[grid]", key, value)
        for level in levels:
            _check_key(source, "[grid]", base, key, level)
        factors.append(Factor((key,), tuple((v,) for v in levels)))
    linked = data.get("linked", [])
    if not isinstance(linked, list) or not all(isinstance(t, Mapping) for t in linked):
        raise _grid_error(source, "linked", "must be tables [[linked]] of keys and lists")
    for i, table in enumerate(linked, 1):
        table = dict(table)
        name, labels = table.pop("name", None), table.pop("labels", None)
        flat = _flatten(table)
        where = f"[[linked]] #{i}"
        if not flat:
            raise _grid_error(source, where, "has no keys")
        lists = {k: _levels(source, where, k, v, distinct=False) for k, v in flat.items()}
        lengths = {len(v) for v in lists.values()}
        if len(lengths) != 1:
            raise _grid_error(source, where, "its lists vary together, element by element, "
                              f"so they need equal lengths (got {sorted(lengths)})")
        rows = tuple(zip(*lists.values(), strict=True))
        texts = [json.dumps(row) for row in rows]
        if len(set(texts)) != len(texts):
            raise _grid_error(source, where, "has repeated levels (two columns of its lists "
                                             "are the same)")
        for row in rows:
            try:
                synth_config.validate(synth_config.merge(
                    resolved_base(base), _nest(dict(zip(lists, row, strict=True)))))
            except ConfigError as exc:
                raise _grid_error(source, f"{where} {dict(zip(lists, row, strict=True))}",
                                  str(exc)) from None
        factors.append(Factor(tuple(lists), rows, "linked",
                              *_group_labels(source, where, name, labels, len(rows))))
    sample = data.get("sample")
    if sample is not None:
        factors.append(_sample_factor(source, base, sample))
    keys = [k for f in factors for k in f.keys] + [f.name for f in factors if f.name]
    twice = sorted({k for k in keys if keys.count(k) > 1})
    if twice:
        raise _grid_error(source, twice[0], "is swept twice (in [grid], [[linked]] or [sample])")
    if not factors:
        raise _grid_error(source, "[grid]", "no key to sweep: give [grid], [[linked]] or "
                                            "[sample] keys")
    estimate = _estimate_options(source, data.get("estimate", {}))
    spec = SweepSpec(base, tuple(factors), estimate, source)
    check_count(spec)
    return spec


def _precount(data: Mapping[str, Any], source: str, base: Mapping[str, Any]) -> None:
    """The size guard on the grid file's tables as given: the product of the ``[grid]``
    lists' and ``[[linked]]`` groups' lengths and ``[sample] n`` (whatever is malformed is
    left to the checks that name it)."""
    counts: list[int] = []
    grid = data.get("grid", {})
    if isinstance(grid, Mapping):
        counts += [len(v) for v in _flatten(grid).values() if isinstance(v, list) and v]
    linked = data.get("linked", [])
    for table in linked if isinstance(linked, list) else []:
        if isinstance(table, Mapping):
            lists = [v for k, v in _flatten(table).items()
                     if k not in ("name", "labels") and isinstance(v, list) and v]
            counts += [min(len(v) for v in lists)] if lists else []
    sample = data.get("sample")
    n = sample.get("n") if isinstance(sample, Mapping) else None
    if isinstance(n, int) and not isinstance(n, bool) and n >= 1:
        counts.append(n)
    if counts:
        _check_configurations(source, "[sample] n" if isinstance(n, int) and len(counts) == 1
                              else "[grid]", math.prod(counts), resolved_base(base),
                              " x ".join(f"{c:,}" for c in counts) + " levels")


def _group_labels(source: str, where: str, name: Any, labels: Any, levels: int
                  ) -> tuple[str | None, tuple[str, ...]]:
    """A linked group's ``name`` and ``labels`` (both or neither; a label per level)."""
    if name is None and labels is None:
        return None, ()
    if not isinstance(name, str) or not name or "." in name or name in RESERVED:
        raise _grid_error(source, f"{where} name", "must be a column name without dots, not "
                          f"one of {', '.join(RESERVED)}, got {name!r}")
    if (not isinstance(labels, list) or len(labels) != levels
            or not all(isinstance(v, str) for v in labels) or len(set(labels)) != levels):
        raise _grid_error(source, f"{where} labels", f"needs {levels} distinct texts, one per "
                          "level of the group")
    return name, tuple(labels)


def _sample_factor(source: str, base: Mapping[str, Any], sample: Any) -> Factor:
    if not isinstance(sample, Mapping):
        raise _grid_error(source, "sample", "must be a table with n, seed and [sample.ranges]")
    extra = [k for k in sample if k not in ("n", "seed", "ranges")]
    if extra:
        raise _grid_error(source, f"[sample] {extra[0]}", "unknown key (known: n, seed, "
                                                          "ranges)")
    n, seed = sample.get("n"), sample.get("seed", 0)
    if not isinstance(n, int) or isinstance(n, bool) or n < 1:
        raise _grid_error(source, "[sample] n", f"must be an integer >= 1, got {n!r}")
    if not isinstance(seed, int) or isinstance(seed, bool) or seed < 0:
        raise _grid_error(source, "[sample] seed", f"must be an integer >= 0, got {seed!r}")
    ranges = _flatten(sample.get("ranges", {}), stop=_distribution)
    if not ranges:
        raise _grid_error(source, "[sample.ranges]", "has no keys")
    columns = {k: _draw(source, k, v, n, seed) for k, v in ranges.items()}
    rows = tuple(zip(*columns.values(), strict=True))
    for key, values in columns.items():
        numeric = all(isinstance(v, int | float) and not isinstance(v, bool) for v in values)
        # a range's smallest and largest draws bound the others; a choice's values each
        checked = (min(values), max(values)) if numeric else \
            list({json.dumps(v): v for v in values}.values())
        for value in checked:
            _check_key(source, "[sample.ranges]", base, key, value)
    return Factor(tuple(columns), rows, "sample")


def _estimate_options(source: str, table: Any) -> EstimateConfig:
    if not isinstance(table, Mapping):
        raise _grid_error(source, "estimate", "must be a table")
    unknown = [k for k in table if k not in ESTIMATE_KEYS]
    if unknown:
        raise _grid_error(source, f"[estimate] {unknown[0]}",
                          f"unknown key (known: {', '.join(ESTIMATE_KEYS)})")
    options = dict(table)
    if "methods" in options:
        methods = options["methods"]
        options["methods"] = tuple([methods] if isinstance(methods, str) else methods)
    try:
        return EstimateConfig(ci_level=None, **options)
    except (ConfigError, TypeError) as exc:
        raise _grid_error(source, "[estimate]", str(exc)) from None


def _rows_per_configuration(config: SynthConfig, methods: int = 3) -> int:
    """Results rows of a configuration like ``config``: its conditions x methods."""
    p = config.protocol
    novices = len(p.limbs) if config.limb_model else len(p.k0)
    return len(p.axes) * novices * len(p.delays_s) * methods


def _check_configurations(source: str, where: str, count: int, base: SynthConfig,
                          product: str, methods: int = 3) -> None:
    """Refuse (ConfigError naming ``where`` in the grid file) ``count`` configurations
    whose bookkeeping in this process would not fit in the available memory
    (:func:`dsest.ingest.guards.memory_problem`), before any of them exists."""
    each = CONFIG_BYTES + _rows_per_configuration(base, methods) * ROW_BYTES
    problem = guards.memory_problem(float(count) * each,
                                    f"{count:,} configurations ({product})")
    if problem is not None:
        fit = int(guards.MEMORY_SHARE * guards.available_memory() // each)
        raise _grid_error(source, where, f"{problem}; at most about {fit:,} configurations "
                                         "fit: sweep fewer levels or a smaller [sample] n")


def _size_key(spec: SweepSpec) -> str:
    """Where a grid's size is set, for its errors: ``[sample] n`` for a sample alone."""
    return "[sample] n" if [f.kind for f in spec.factors] == ["sample"] else "[grid]"


def check_count(spec: SweepSpec) -> None:
    """Refuse (ConfigError, key ``grid``) a grid whose configurations would not fit in the
    available memory: counted as the product of the factors' level counts, nothing built."""
    counts = [len(f.levels) for f in spec.factors]
    _check_configurations(spec.source, _size_key(spec), spec.size, resolved_base(spec.base),
                          " x ".join(f"{c:,}" for c in counts) + " levels",
                          len(spec.estimate.methods))


def assignment_at(spec: SweepSpec, index: int) -> dict[str, Any]:
    """The swept values of configuration ``index`` (as :meth:`SweepSpec.assignments`
    gives them, without going through the others)."""
    levels = []
    for f in reversed(spec.factors):
        index, level = divmod(index, len(f.levels))
        levels.append((f, level))
    values: dict[str, Any] = {}
    for f, level in reversed(levels):
        values.update(zip(f.keys, f.levels[level], strict=True))
    return values


def configuration_at(spec: SweepSpec, index: int) -> SynthConfig:
    """Configuration ``index`` of ``spec``, resolved and validated, without building the
    others (ConfigError as :func:`configurations`)."""
    return synth_config.validate(synth_config.merge(resolved_base(spec.base),
                                                    _nest(assignment_at(spec, index))))


def simulation_bytes(config: SynthConfig) -> int:
    """Peak memory of simulating and fitting one configuration in a worker, bytes: its
    trial list, the batch of trials stepped together (at most the simulator's batch) and
    the trial tables alive at once (:func:`dsest.jobs.synth.protocol_size`'s terms)."""
    from dsest.ingest.synth import simulator
    from dsest.jobs.synth import SPEC_BYTES, TABLES_IN_FLIGHT, protocol_size

    size = protocol_size(config)
    one = simulator.batch_bytes(config, 1)
    batch = min(max(int(simulator.BATCH_BYTES), one), size.trials * one)
    return (size.trials * SPEC_BYTES + batch
            + TABLES_IN_FLIGHT * size.samples * size.columns * guards.SAMPLE_BYTES)


def _probe_indices(spec: SweepSpec) -> tuple[list[int], list[int]]:
    """Configurations to project: (every level of each factor, at most :data:`PROBES`
    each, with the other factors at their first level; :data:`PROBES` spread evenly over
    the whole grid, for the mean cost)."""
    sizes = [len(f.levels) for f in spec.factors]
    strides = [math.prod(sizes[i + 1:]) for i in range(len(sizes))]
    extremes = sorted({stride * level for size, stride in zip(sizes, strides, strict=True)
                       for level in np.unique(np.linspace(0, size - 1, min(size, PROBES))
                                              .round().astype(np.int64)).tolist()})
    spread = np.unique(np.linspace(0, spec.size - 1, min(spec.size, PROBES)).round()
                       .astype(np.int64)).tolist()
    return extremes, [min(int(i), spec.size - 1) for i in spread]


def _held_configurations(parts: Path) -> int:
    """How many configuration hashes the parts in ``parts`` hold (read-only; an upper
    bound of this grid's configurations already done)."""
    if not parts.is_dir():
        return 0
    return sum(len(read_part_record(p) or ()) for p in parts.glob("part-*.parquet"))


def check_resources(spec: SweepSpec, engine: EngineSpec, done: int = 0) -> None:
    """Refuse (ConfigError, key ``grid``) a sweep that would not fit, before any work:
    its configurations in this process' memory (:func:`check_count`), one configuration's
    simulation per local worker in memory (the largest of the probed configurations), or
    its projected time (:func:`estimated_seconds` of the probed configurations, the ``done``
    ones left out) beyond :data:`dsest.engine.MAX_RUN_S` on the engine's workers. Each
    message says the estimate and what would fit."""
    from dsest.jobs.synth import protocol_size

    check_count(spec)
    extremes, spread = _probe_indices(spec)
    probed: dict[int, SynthConfig] = {}
    for index in (*extremes, *spread):
        if index not in probed:
            try:
                probed[index] = configuration_at(spec, index)
            except ConfigError:  # configurations() names it, with its values
                continue
    if not probed:
        return
    if engine.kind == "local":  # elsewhere the workers' memory is not this machine's
        index, worst = max(((i, simulation_bytes(c)) for i, c in probed.items()),
                           key=lambda item: item[1])
        size = protocol_size(probed[index])
        what = (f"simulating it ({size.trials:,} trials of {size.samples:,} samples) on "
                f"{engine.jobs} worker{'s' if engine.jobs > 1 else ''} at once")
        problem = guards.memory_problem(float(worst) * engine.jobs, what)
        if problem is not None:
            raise _grid_error(spec.source, f"configuration {index} "
                              f"{json.dumps(assignment_at(spec, index))}",
                              f"{problem}; lower duration_s, sample_rate_hz or "
                              "protocol.repeats" + (", or --jobs" if engine.jobs > 1 else ""))
    costs = [estimated_seconds(probed[i], spec.estimate) for i in spread if i in probed]
    each = float(np.mean(costs)) if costs else 0.0
    todo = max(0, spec.size - done)
    what = (f"the sweep ({spec.size:,} configurations"
            + (f", {todo:,} of them to compute" if done else "")
            + f", about {each:.3g} s of work each)")
    problem = run_time_problem(spec.size * RESOLVE_S, todo * each, engine, what)
    if problem is not None:
        workers = engine.parallelism
        per = RESOLVE_S + (each / workers if workers else 0.0)
        fit = int(engines.MAX_RUN_S // per)
        raise _grid_error(spec.source, _size_key(spec), f"{problem}; at most about {fit:,} "
                          "configurations fit in that time: sweep fewer levels or a smaller "
                          "[sample] n, or run on more workers (--jobs, --scheduler)")


def load_grid(path: str | Path) -> SweepSpec:
    """Read and check a grid file (TOML; docs/sweeps.md). ConfigError (key ``grid``)."""
    try:
        data = tomllib.loads(Path(path).read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise ConfigError(f"no such file {str(path)!r}", key="grid") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise ConfigError(f"cannot read {str(path)!r}: {exc}", key="grid") from None
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(f"{str(path)!r} is not valid TOML: {exc}", key="grid") from None
    return parse_grid(data, str(path))


# -- configurations --------------------------------------------------------------------------


def config_hash(config: SynthConfig, estimate: EstimateConfig) -> str:
    """What identifies a configuration's results: SHA-256 of the resolved simulator
    configuration, the estimator options and the dsest version (hex)."""
    record = {"format": FORMAT_VERSION, "dsest_version": dsest.__version__,
              "config": config.to_dict(),
              "estimate": {k: v for k, v in estimate.record().items() if k != "jobs"}}
    return hashlib.sha256(json.dumps(record, sort_keys=True).encode()).hexdigest()


def configurations(spec: SweepSpec) -> list[Configuration]:
    """Every configuration of ``spec``, resolved and validated, in order (ConfigError
    naming the configuration's swept values for one the simulator refuses)."""
    base = resolved_base(spec.base)
    out = []
    for index, values in enumerate(spec.assignments()):
        try:
            config = synth_config.validate(synth_config.merge(base, _nest(values)))
        except ConfigError as exc:
            raise _grid_error(spec.source, f"configuration {index} {values}", str(exc)) from None
        out.append(Configuration(index, config_hash(config, spec.estimate), config,
                                 tuple(values.values())))
    return out


def estimated_seconds(config: SynthConfig, estimate: EstimateConfig) -> float:
    """Projected seconds to simulate and fit one configuration (:data:`CONFIG_S`,
    :data:`STEP_S`, :data:`FIT_S`, :data:`FIT_SAMPLE_S`; the trials of a configuration are
    stepped together)."""
    from dsest.jobs.synth import protocol_size

    size = protocol_size(config)
    steps = config.n_samples * config.substeps
    fit = FIT_S + config.n_samples * FIT_SAMPLE_S
    return CONFIG_S + steps * STEP_S + size.tables * fit * len(estimate.methods) / 3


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
    from dsest.jobs.synth import iter_synth_trials

    fit = trial_fitter(estimate, "sweep")
    rows: list[dict[str, Any]] = []
    trials = 0
    for table in iter_synth_trials(config):
        fitted, _ = fit(table)
        rows.extend({k: r[k] for k in ("axis", "k0_nominal", "delay_s", "method", "k_hat",
                                       "k_ref")} for r in fitted)
        trials += 1
    frame = pl.DataFrame(rows, schema={"axis": pl.String, "k0_nominal": pl.Float64,
                                       "delay_s": pl.Float64, "method": pl.String,
                                       "k_hat": pl.Float64, "k_ref": pl.Float64})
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
            frames.append(pl.DataFrame({"config_hash": [c.digest], "status": ["failed"],
                                        "error": [str(exc).replace("\n", " ")]}))
            continue
        trials += n
        frames.append(rows.with_columns(pl.lit(c.digest).alias("config_hash"),
                                        pl.lit("ok").alias("status"),
                                        pl.lit(None, pl.String).alias("error")))
    table = pa.Table.from_pylist(
        pl.concat(frames, how="diagonal_relaxed").to_dicts(), schema=PART_SCHEMA)
    record = {"version": FORMAT_VERSION, "dsest_version": dsest.__version__,
              "configs": [c.digest for c in task.configurations]}
    tableio.write_table(task.part, table, {PART_KEY: json.dumps(record).encode()})
    return ChunkOutcome(task.part, len(task.configurations), failed, trials,
                        time.perf_counter() - start)


# -- the sweep folder ------------------------------------------------------------------------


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


def check_sweep_output(dest: str | Path) -> Path:
    """The sweep folder, resolved; ConfigError before any work for ``-``, a file, a
    missing parent or a table-file name."""
    if str(dest) == tableio.STDIO:
        raise ConfigError("a sweep is a folder; give a folder name, not -", key="output")
    if Path(dest).suffix.lower() in tableio.EXTENSIONS:
        raise ConfigError(f"a sweep is a folder (parts, results, summary, figures), not one "
                          f"{Path(dest).suffix} file; give a folder name", key="output")
    out = publish.check_folder_destination(dest, sweep_writes())
    if os.path.lexists(out / PARTS) and not (out / PARTS).is_dir():
        raise ConfigError(f"{out / PARTS} is not a folder, where a sweep keeps its parts; "
                          f"move it out of {out}, or choose another output folder",
                          key="output")
    return out


def sweep_writes() -> publish.Layout:
    """Where a sweep writes in its folder, besides its parts: the results, the summaries
    and the figures (a file there that dsest did not write is refused, any other kept)."""
    from dsest.reports.figures_sweep import FIGURE_GLOB

    return publish.Layout(files=frozenset({RESULTS, SUMMARY_CSV, SUMMARY_MD}),
                          patterns=(FIGURE_GLOB,))


def sweep(
    spec: SweepSpec,
    dest: str | Path,
    command: str,
    engine: EngineSpec | None = None,
    *,
    chunk: int | None = None,
    force: bool = False,
    dpi: int = 200,
    grid_record: Mapping[str, str] | None = None,
    progress: Progress = no_progress,
    warn: Callable[[str], None] | None = None,
) -> SweepSummary:
    """Run the sweep ``spec`` into the folder ``dest``; returns what it did.

    ``engine``: where the tasks run (None: inline). ``chunk``: configurations per task
    (None: :func:`auto_chunk`). ``force``: compute every configuration again.
    ``grid_record``: the grid file's provenance record (path, SHA-256). ``progress`` is
    told the configurations done; ``warn`` gets one line per failed configuration (the
    first few) and a count. Raises :class:`ConfigError` before any work, and before
    anything is created, for a bad ``dest`` or chunk, a sweep that would not fit in the
    memory or the time (:func:`check_resources`), or an engine that cannot start (a
    ``dask://`` address that is not a dask scheduler: :func:`dsest.engine.check_engine`).
    """
    started = time.perf_counter()
    out = check_sweep_output(dest)
    if chunk is not None and chunk < 1:
        raise ConfigError(f"must be >= 1, got {chunk}", key="chunk")
    spec_engine = engine or EngineSpec()
    check_resources(spec, spec_engine, done=0 if force else _held_configurations(out / PARTS))
    check_engine(spec_engine)
    configs = configurations(spec)
    summary = SweepSummary(configurations=len(configs))
    parts_dir = out / PARTS
    # The parts land in the sweep folder itself as they are computed (a killed sweep
    # resumes from them); the results, summaries and figures are built in a staging
    # folder and swapped in together with the parts (hard links), so an interrupted
    # finish never leaves new results beside an old summary. The swap holds the lock.
    out.mkdir(exist_ok=True)
    with publish.staged_folder(out, sweep_writes()) as staging:
        parts = existing_parts(parts_dir)
        wanted = {c.digest for c in configs}
        if force:
            for path, digests in list(parts.items()):
                if wanted.intersection(digests):
                    path.unlink()
                    del parts[path]
        done = {d for digests in parts.values() for d in digests}
        todo = [c for c in configs if c.digest not in done]
        summary.skipped = len(configs) - len(todo)
        workers = spec_engine.jobs if spec_engine.kind == "local" else 1
        size = chunk or auto_chunk(todo, spec.estimate, workers)
        summary.chunk = size
        tasks = [ChunkTask(str(parts_dir / part_name([c.digest for c in todo[i:i + size]])),
                           tuple(todo[i:i + size]), spec.estimate)
                 for i in range(0, len(todo), size)]
        summary.tasks = len(tasks)
        if tasks:
            run_spec = spec_engine
            if run_spec.kind == "local":  # never more processes than tasks
                run_spec = replace(run_spec, jobs=min(run_spec.jobs, len(tasks)))
            progress(0, len(todo), "configurations")
            count = 0
            with open_engine(run_spec) as runner:
                parts_dir.mkdir(parents=True, exist_ok=True)  # once the engine is up
                for outcome in runner.map(run_chunk, tasks):
                    count += outcome.configurations
                    summary.computed += outcome.configurations
                    summary.trials += outcome.trials
                    summary.task_seconds += outcome.seconds
                    progress(count, len(todo), "configurations")
        summary.files = finish(spec, configs, staging, command, parts_dir=parts_dir, dpi=dpi,
                               grid_record=grid_record, summary=summary, warn=warn)
    summary.seconds = time.perf_counter() - started
    return summary


def results_frame(spec: SweepSpec, configs: Sequence[Configuration], parts_dir: Path
                  ) -> pl.DataFrame:
    """The rows of this sweep's configurations, from the parts, with the configuration
    index and its swept values in front (one row per configuration x condition x method;
    one row with status ``failed`` for a configuration that failed)."""
    parts = existing_parts(parts_dir)
    wanted = {c.digest: c for c in configs}
    frames = []
    for path, digests in parts.items():
        if wanted.keys() & set(digests):
            frames.append(pl.read_parquet(path))
    rows = (pl.concat(frames, how="vertical_relaxed") if frames
            else pl.DataFrame(schema=pl.from_arrow(PART_SCHEMA.empty_table()).schema))
    rows = rows.filter(pl.col("config_hash").is_in(list(wanted)))
    keys = key_frame(spec, configs)
    joined = keys.join(rows, on="config_hash", how="inner", maintain_order="left")
    return joined.unique(subset=["config", "axis", "k0_nominal", "delay_s", "method"],
                         keep="first", maintain_order=True)


def key_frame(spec: SweepSpec, configs: Sequence[Configuration]) -> pl.DataFrame:
    """One row per configuration: ``config`` (index), each swept key as a column (numbers
    as float64, integers as int64, booleans, text; a list level as its JSON text), a named
    linked group's label, and ``config_hash``."""
    data: dict[str, Any] = {"config": [c.index for c in configs]}
    for i, key in enumerate(spec.keys):
        data[key] = _column([c.values[i] for c in configs])
    for f in spec.factors:
        if f.name:
            data[f.name] = pl.Series([spec.labels(c.index)[f.name] for c in configs],
                                     dtype=pl.String)
    data["config_hash"] = [c.digest for c in configs]
    return pl.DataFrame(data, strict=False)


def _column(values: list[Any]) -> pl.Series:
    if all(isinstance(v, bool) for v in values):
        return pl.Series(values, dtype=pl.Boolean)
    if all(isinstance(v, int) and not isinstance(v, bool) for v in values):
        return pl.Series(values, dtype=pl.Int64)
    if all(isinstance(v, int | float) and not isinstance(v, bool) for v in values):
        return pl.Series([float(v) for v in values], dtype=pl.Float64)
    return pl.Series([v if isinstance(v, str) else json.dumps(v) for v in values],
                     dtype=pl.String)


def finish(spec: SweepSpec, configs: Sequence[Configuration], out: Path, command: str,
           *, parts_dir: Path | None = None, dpi: int = 200,
           grid_record: Mapping[str, str] | None = None,
           summary: SweepSummary | None = None,
           warn: Callable[[str], None] | None = None) -> list[str]:
    """Write the sweep's results table, summary tables and figures from its parts.

    ``results.parquet`` (:func:`results_frame`, with the provenance), ``summary.csv``
    and ``summary.md`` (:func:`dsest.stats.sweep_summary.marginal_summary`) and one
    figure per swept key (:func:`dsest.reports.figures_sweep.sweep_figure`), each
    published atomically, into ``out`` (the sweep's staging folder); the parts are read
    from ``parts_dir`` (default ``out/parts``). Returns the file names written.
    """
    from dsest.reports.figures_sweep import figure_name, sweep_figure
    from dsest.stats.sweep_summary import marginal_summary

    results = results_frame(spec, configs, out / PARTS if parts_dir is None else parts_dir)
    failed = results.filter(pl.col("status") == "failed")
    if summary is not None:
        summary.failed = failed.height
        summary.failures = [f"configuration {r['config']}: {r['error']}"
                            for r in failed.head(3).iter_rows(named=True)]
    if warn is not None and failed.height:
        for line in (summary.failures if summary is not None else []):
            warn(line)
        warn(f"{failed.height} of {len(configs)} configurations failed (listed in "
             f"{SUMMARY_MD}, marked in the figures; status 'failed' in {RESULTS}, with the "
             "simulator's message)")
    record = {"grid": dict(grid_record) if grid_record else {"path": spec.source},
              "configurations": len(configs), "keys": list(spec.keys),
              "estimate": {k: v for k, v in spec.estimate.record().items() if k != "jobs"},
              "base": json.loads(json.dumps(spec.base))}
    step = provenance.step("sweep", command, record,
                           [dict(grid_record)] if grid_record else [])
    meta = provenance.encode(provenance.build("sweep", [step]))
    tableio.write_table(out / RESULTS, results.to_arrow(), meta)
    written = [RESULTS]
    methods = [m for m in spec.estimate.methods]
    rows = summary_rows(results, methods)
    table = marginal_summary(rows, spec.summary_keys)
    with publish.atomic_file(out / SUMMARY_CSV) as tmp:
        table.write_csv(tmp)
    with publish.atomic_file(out / SUMMARY_MD) as tmp:
        Path(tmp).write_text(summary_markdown(spec, table, failed, len(configs)),
                             encoding="utf-8")
    written += [SUMMARY_CSV, SUMMARY_MD]
    for key in spec.summary_keys:
        name = figure_name(key)
        with publish.atomic_file(out / name) as tmp:
            sweep_figure(rows, key, methods, tmp, dpi=dpi)
        written.append(name)
    return written


#: Failed configurations summary.md lists one by one (the others: results.parquet).
MAX_LISTED_FAILURES = 100


def failure_reason(message: str | None) -> str:
    """A failed configuration's reason in a word or two, from its message: ``unstable``
    (the dyad diverges), ``too stiff to simulate``, ``no excitation``, ``fit not finite``,
    else the message's first clause."""
    text = (message or "").strip()
    lower = text.lower()
    if "diverge" in lower or "unstable" in lower or "non-finite" in lower:
        return "unstable"
    if "too stiff" in lower:
        return "too stiff to simulate"
    if "excitation" in lower or "collinear" in lower:
        return "no excitation"
    if "not finite" in lower or "overflow" in lower:
        return "fit not finite"
    first = text.split(":")[0].split(";")[0].split(" (")[0].strip()
    return (first[:40] + "…" if len(first) > 40 else first) or "failed"


def summary_rows(results: pl.DataFrame, methods: Sequence[str]) -> pl.DataFrame:
    """The rows the summary and the figures are made of: every ``ok`` row, and for each
    failed configuration one row per method with its ``reason`` (:func:`failure_reason`)
    and no APE, so that it counts at its levels (``failed``, ``status``) and is drawn."""
    ok = results.filter(pl.col("status") == "ok").with_columns(
        pl.lit(None, pl.String).alias("reason"))
    failed = results.filter(pl.col("status") == "failed")
    if failed.height == 0:
        return ok
    reasons = failed.with_columns(pl.col("error").map_elements(
        failure_reason, return_dtype=pl.String).alias("reason")).drop("method")
    expanded = reasons.join(pl.DataFrame({"method": list(methods)}, schema={
        "method": pl.String}), how="cross")
    return pl.concat([ok, expanded.select(ok.columns)], how="vertical_relaxed")


def _cell(value: Any) -> str:
    if isinstance(value, float):
        return f"{value:g}"
    return "" if value is None else str(value).replace("|", "\\|").replace("\n", " ")


def summary_markdown(spec: SweepSpec, table: pl.DataFrame, failed: pl.DataFrame,
                     total: int) -> str:
    """summary.md: a line saying how many configurations failed (when any did), the
    tables of :func:`dsest.stats.sweep_summary.markdown_table` (with each level's
    ``status``) and a section naming every failed configuration (its swept values, the
    reason and the message; the first :data:`MAX_LISTED_FAILURES`)."""
    from dsest.stats.sweep_summary import markdown_table

    if failed.height == 0:
        return markdown_table(table)
    lines = [f"**{failed.height} of {total} configurations failed** and are not in the "
             "medians below: the status column says at which levels, \"Failed "
             "configurations\" at the end names them.", "", markdown_table(table),
             "### Failed configurations", "",
             "| " + " | ".join(["config", *spec.summary_keys, "reason", "message"]) + " |",
             "|" + "---|" * (3 + len(spec.summary_keys))]
    for r in failed.head(MAX_LISTED_FAILURES).iter_rows(named=True):
        cells = [str(r["config"]), *(_cell(r[k]) for k in spec.summary_keys),
                 failure_reason(r["error"]), _cell(r["error"])]
        lines.append("| " + " | ".join(cells) + " |")
    if failed.height > MAX_LISTED_FAILURES:
        lines += ["", f"… and {failed.height - MAX_LISTED_FAILURES} more: status 'failed' "
                      f"in {RESULTS}."]
    return "\n".join(lines) + "\n"


__all__ = ["ChunkTask", "Configuration", "Factor", "SweepSpec", "SweepSummary", "auto_chunk",
           "check_count", "check_resources", "config_hash", "configurations", "evaluate",
           "failure_reason", "finish", "load_grid", "parse_grid", "run_chunk", "summary_rows",
           "sweep"]
