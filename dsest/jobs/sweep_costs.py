"""What a sweep costs, and the guards that refuse one that would not fit, before any work.

The cost model (measured by bench/bench_sweep.py) projects a configuration's seconds of
work; the guards count a grid's configurations without building them and refuse (a
:class:`~dsest.errors.ConfigError` with key ``grid``, naming where the size is set) a
sweep whose bookkeeping would not fit in this process' memory, whose simulation would
not fit in a local worker's, or whose projected time is beyond
:data:`dsest.engine.MAX_RUN_S`. Each message says the estimate and what would fit.
"""

from __future__ import annotations

import json
import math

import numpy as np

from dsest import engine as engines
from dsest.engine import EngineSpec, run_time_problem
from dsest.errors import ConfigError
from dsest.ingest import guards
from dsest.ingest.synth import simulator
from dsest.ingest.synth.config import SynthConfig
from dsest.jobs.estimate import EstimateConfig
from dsest.jobs.sweep_spec import (
    SweepSpec,
    assignment_at,
    configuration_at,
    grid_error,
    resolved_base,
)
from dsest.jobs.synth import SPEC_BYTES, TABLES_IN_FLIGHT, protocol_size

#: Measured cost of a configuration (bench/bench_sweep.py, 3 methods): a fixed part (setting
#: up its simulation), seconds per internal step (the trials of a configuration are stepped
#: together), per fitted trial and per sample of a fitted trial (the sensitivity grid's
#: 40 trials of 60 s at 1 kHz: 0.83 s per configuration, 0.39 s of it stepping).
CONFIG_S = 0.012
STEP_S = 6.5e-6
FIT_S = 2e-3
FIT_SAMPLE_S = 1.4e-7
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


def estimated_seconds(config: SynthConfig, estimate: EstimateConfig) -> float:
    """Projected seconds to simulate and fit one configuration (:data:`CONFIG_S`,
    :data:`STEP_S`, :data:`FIT_S`, :data:`FIT_SAMPLE_S`; the trials of a configuration are
    stepped together)."""
    size = protocol_size(config)
    steps = config.n_samples * config.substeps
    fit = FIT_S + config.n_samples * FIT_SAMPLE_S
    return CONFIG_S + steps * STEP_S + size.tables * fit * len(estimate.methods) / 3


def _rows_per_configuration(config: SynthConfig, methods: int = 3) -> int:
    """Results rows of a configuration like ``config``: its conditions x methods."""
    p = config.protocol
    novices = len(p.limbs) if config.limb_model else len(p.k0)
    return len(p.axes) * novices * len(p.delays_s) * methods


def check_configurations(
    source: str, where: str, count: int, base: SynthConfig, product: str, methods: int = 3
) -> None:
    """Refuse (ConfigError naming ``where`` in the grid file) ``count`` configurations
    whose bookkeeping in this process would not fit in the available memory
    (:func:`dsest.ingest.guards.memory_problem`), before any of them exists. ``product``
    says how the count is made (``"10 x 4 levels"``)."""
    each = CONFIG_BYTES + _rows_per_configuration(base, methods) * ROW_BYTES
    problem = guards.memory_problem(float(count) * each, f"{count:,} configurations ({product})")
    if problem is not None:
        fit = int(guards.MEMORY_SHARE * guards.available_memory() // each)
        raise grid_error(
            source,
            where,
            f"{problem}; at most about {fit:,} configurations "
            "fit: sweep fewer levels or a smaller [sample] n",
        )


def _size_key(spec: SweepSpec) -> str:
    """Where a grid's size is set, for its errors: ``[sample] n`` for a sample alone."""
    return "[sample] n" if [f.kind for f in spec.factors] == ["sample"] else "[grid]"


def check_count(spec: SweepSpec) -> None:
    """Refuse (ConfigError, key ``grid``) a grid whose configurations would not fit in the
    available memory: counted as the product of the factors' level counts, nothing built."""
    counts = [len(f.levels) for f in spec.factors]
    check_configurations(
        spec.source,
        _size_key(spec),
        spec.size,
        resolved_base(spec.base),
        " x ".join(f"{c:,}" for c in counts) + " levels",
        len(spec.estimate.methods),
    )


def simulation_bytes(config: SynthConfig) -> int:
    """Peak memory of simulating and fitting one configuration in a worker, bytes: its
    trial list, the batch of trials stepped together (at most the simulator's batch) and
    the trial tables alive at once (:func:`dsest.jobs.synth.protocol_size`'s terms)."""
    size = protocol_size(config)
    one = simulator.batch_bytes(config, 1)
    batch = min(max(int(simulator.BATCH_BYTES), one), size.trials * one)
    return (
        size.trials * SPEC_BYTES
        + batch
        + TABLES_IN_FLIGHT * size.samples * size.columns * guards.SAMPLE_BYTES
    )


def _probe_indices(spec: SweepSpec) -> tuple[list[int], list[int]]:
    """Configurations to project: (every level of each factor, at most :data:`PROBES`
    each, with the other factors at their first level; :data:`PROBES` spread evenly over
    the whole grid, for the mean cost)."""
    sizes = [len(f.levels) for f in spec.factors]
    strides = [math.prod(sizes[i + 1 :]) for i in range(len(sizes))]
    extremes = sorted(
        {
            stride * level
            for size, stride in zip(sizes, strides, strict=True)
            for level in np.unique(
                np.linspace(0, size - 1, min(size, PROBES)).round().astype(np.int64)
            ).tolist()
        }
    )
    spread = np.unique(
        np.linspace(0, spec.size - 1, min(spec.size, PROBES)).round().astype(np.int64)
    ).tolist()
    return extremes, [min(int(i), spec.size - 1) for i in spread]


def check_resources(spec: SweepSpec, engine: EngineSpec, done: int = 0) -> None:
    """Refuse (ConfigError, key ``grid``) a sweep that would not fit, before any work:
    its configurations in this process' memory (:func:`check_count`), one configuration's
    simulation per local worker in memory (the largest of the probed configurations), or
    its projected time (:func:`estimated_seconds` of the probed configurations, the ``done``
    ones left out) beyond :data:`dsest.engine.MAX_RUN_S` on the engine's workers. Each
    message says the estimate and what would fit."""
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
        index, worst = max(
            ((i, simulation_bytes(c)) for i, c in probed.items()), key=lambda item: item[1]
        )
        size = protocol_size(probed[index])
        what = (
            f"simulating it ({size.trials:,} trials of {size.samples:,} samples) on "
            f"{engine.jobs} worker{'s' if engine.jobs > 1 else ''} at once"
        )
        problem = guards.memory_problem(float(worst) * engine.jobs, what)
        if problem is not None:
            raise grid_error(
                spec.source,
                f"configuration {index} {json.dumps(assignment_at(spec, index))}",
                f"{problem}; lower duration_s, sample_rate_hz or "
                "protocol.repeats" + (", or --jobs" if engine.jobs > 1 else ""),
            )
    costs = [estimated_seconds(probed[i], spec.estimate) for i in spread if i in probed]
    each = float(np.mean(costs)) if costs else 0.0
    todo = max(0, spec.size - done)
    what = (
        f"the sweep ({spec.size:,} configurations"
        + (f", {todo:,} of them to compute" if done else "")
        + f", about {each:.3g} s of work each)"
    )
    problem = run_time_problem(spec.size * RESOLVE_S, todo * each, engine, what)
    if problem is not None:
        workers = engine.parallelism
        per = RESOLVE_S + (each / workers if workers else 0.0)
        fit = int(engines.MAX_RUN_S // per)
        raise grid_error(
            spec.source,
            _size_key(spec),
            f"{problem}; at most about {fit:,} "
            "configurations fit in that time: sweep fewer levels or a smaller "
            "[sample] n, or run on more workers (--jobs, --scheduler)",
        )


__all__ = [
    "CONFIG_BYTES",
    "CONFIG_S",
    "FIT_S",
    "FIT_SAMPLE_S",
    "PROBES",
    "RESOLVE_S",
    "ROW_BYTES",
    "STEP_S",
    "check_configurations",
    "check_count",
    "check_resources",
    "estimated_seconds",
    "simulation_bytes",
]
