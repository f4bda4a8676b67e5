"""``dsest plan``: how many repeats (or how long a trial) an experiment needs to detect a
stiffness change, by simulation on an engine (docs/sweeps.md, "Planning an experiment").

For each trial length, the simulator runs ``experiments`` independent experiments of
``n_max`` repeats at each of the two stiffnesses (one protocol: the two k0, one delay,
one axis, ``experiments x n_max`` repeats; every trial has its own random streams, keyed
by its identity, so the estimates do not depend on how the trials are split into tasks).
Every trial is fitted by the trial step of ``dsest estimate`` with the chosen method.
Experiment ``s`` with ``n`` repeats takes repeats ``s n_max .. s n_max + n - 1`` of each
stiffness and compares their ``k_hat`` by the report's two-sided rank-sum test at
``alpha`` (:mod:`dsest.stats.power`): the power at ``n`` is the fraction of experiments
that detect the change, with its Clopper–Pearson interval.

Outputs (a folder, published at once): ``power.csv`` (per trial length x repeats: the
experiments, detections, power and interval), ``power.md`` (the same and the answer),
``power.png`` (the power curve, :func:`dsest.reports.figures_power.power_figure`) and
``estimates.parquet`` (every trial's ``k_hat``).
"""

from __future__ import annotations

import dataclasses
import json
import math
import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np
import polars as pl

from dsest import engine as engines
from dsest import provenance, publish, tableio
from dsest.engine import EngineSpec, check_engine, open_engine, run_time_problem
from dsest.errors import ConfigError
from dsest.ingest import guards
from dsest.ingest.synth import config as synth_config
from dsest.ingest.synth import simulator
from dsest.ingest.synth.config import SynthConfig
from dsest.ingest.synth.protocol import SimTrialSpec
from dsest.ingest.synth.simulator import check_stability
from dsest.jobs.context import JobContext
from dsest.jobs.defaults import (
    DEFAULT_ALPHA,
    DEFAULT_PLAN_AXIS,
    DEFAULT_PLAN_DPI,
    DEFAULT_PLAN_EXPERIMENTS,
    DEFAULT_PLAN_METHOD,
    DEFAULT_PLAN_POWER,
    DEFAULT_PLAN_REPEATS,
)
from dsest.jobs.estimate import EstimateConfig, trial_fitter
from dsest.jobs.sweep_costs import FIT_S, FIT_SAMPLE_S, STEP_S
from dsest.jobs.synth import SPEC_BYTES, TABLES_IN_FLIGHT, iter_synth_trials, specs_of
from dsest.reports.figures_power import power_figure
from dsest.reports.tables import md_table
from dsest.stats.power import POWER_CI_LEVEL, PowerPoint, power_curve, smallest_n

__all__ = [
    "ESTIMATES",
    "MIN_TASK_TRIALS",
    "OUTPUTS",
    "PLAN_TRIAL_BYTES",
    "POWER_COLUMNS",
    "POWER_CSV",
    "POWER_MD",
    "POWER_PNG",
    "STEPPED_TOGETHER",
    "TEST_S",
    "PlanOutcome",
    "PlanSpec",
    "PlanTask",
    "answer",
    "check_size",
    "estimate_matrix",
    "fit_trials",
    "plan",
    "plan_record",
    "power_markdown",
    "power_table",
    "tasks_of",
]

POWER_CSV, POWER_MD, POWER_PNG, ESTIMATES = (
    "power.csv",
    "power.md",
    "power.png",
    "estimates.parquet",
)
OUTPUTS = (POWER_CSV, POWER_MD, POWER_PNG, ESTIMATES)
#: Columns of power.csv: trial length in s, repeats per stiffness, power and its interval.
POWER_COLUMNS = (
    "duration_s",
    "repeats",
    "experiments",
    "detected",
    "power",
    "power_low",
    "power_high",
)
#: Trials a task simulates at least: the simulator steps a task's trials together, so with
#: the NWLS fit a 6 s trial at 100 Hz costs 2.7 ms in a task of 40 trials, 1.6-2.2 ms in
#: tasks of 400-800 (bench/bench_sweep.py); a dask task costs about 3 ms more.
MIN_TASK_TRIALS = 200
#: What a planned trial holds in this process, bytes: its entry in the trial list (and in
#: its task), its fitted row, its cells of the estimate matrices and its row of
#: estimates.parquet while that is built.
PLAN_TRIAL_BYTES = 1536
#: One rank-sum test (one experiment at one repeat count, exact p-values), s (measured
#: 1.1-1.3 ms for 2 to 1000 repeats): the power curve is computed here, after the trials.
TEST_S = 1.1e-3
#: Trials the simulator steps together in a task, for the projected cost per trial.
STEPPED_TOGETHER = 40


@dataclass(frozen=True)
class PlanSpec:
    """What to plan: detect ``k_from`` -> ``k_to`` (N/m) at one-way delay ``delay_s`` (s) on
    ``axis`` with ``method`` by the rank-sum test at ``alpha``, aiming at power ``target``;
    ``repeats``: the repeat counts per stiffness to try, ``durations_s``: the trial lengths
    (s); ``experiments``: Monte Carlo experiments per point; ``base``: the simulator
    configuration (its protocol is replaced)."""

    k_from: float
    k_to: float
    delay_s: float
    method: str = DEFAULT_PLAN_METHOD
    target: float = DEFAULT_PLAN_POWER
    alpha: float = DEFAULT_ALPHA
    repeats: tuple[int, ...] = DEFAULT_PLAN_REPEATS
    durations_s: tuple[float, ...] = ()
    experiments: int = DEFAULT_PLAN_EXPERIMENTS
    axis: str = DEFAULT_PLAN_AXIS
    base: SynthConfig = field(default_factory=lambda: synth_config.load())

    def __post_init__(self) -> None:
        for key in ("k_from", "k_to"):
            value = getattr(self, key)
            if not (math.isfinite(value) and value > 0):
                raise ConfigError(f"must be a stiffness > 0 N/m, got {value}", key=key)
        if self.k_from == self.k_to:
            raise ConfigError(
                f"is the stiffness it starts from ({self.k_from:g} N/m): there "
                "is no change to detect",
                key="k_to",
            )
        if not 0 < self.target < 1:
            raise ConfigError(f"must be in (0, 1), e.g. 0.8, got {self.target}", key="target")
        if not 0 < self.alpha < 1:
            raise ConfigError(f"must be in (0, 1), e.g. 0.05, got {self.alpha}", key="alpha")
        if (
            not self.repeats
            or any(n < 1 for n in self.repeats)
            or len(set(self.repeats)) != len(self.repeats)
        ):
            raise ConfigError(
                f"must be distinct counts >= 1, got {list(self.repeats)}", key="repeats"
            )
        if any(not (math.isfinite(d) and d > 0) for d in self.durations_s) or len(
            set(self.durations_s)
        ) != len(self.durations_s):
            raise ConfigError(
                f"must be distinct lengths > 0 s, got {list(self.durations_s)}", key="durations_s"
            )
        if self.experiments < 2:
            raise ConfigError(f"must be >= 2, got {self.experiments}", key="experiments")
        EstimateConfig(methods=(self.method,))  # ConfigError key methods for a bad name

    @property
    def lengths(self) -> tuple[float, ...]:
        """The trial lengths planned (the base's when none is given), s."""
        return self.durations_s or (self.base.duration_s,)

    def protocol_config(self, duration_s: float) -> SynthConfig:
        """The simulated protocol at one trial length (validated: ConfigError by key)."""
        n_max = max(self.repeats)
        data: dict[str, Any] = {
            "duration_s": duration_s,
            "protocol": {
                "axes": [self.axis],
                "k0": [self.k_from, self.k_to],
                "delays_s": [self.delay_s],
                "repeats": self.experiments * n_max,
            },
        }
        return synth_config.validate(synth_config.merge(self.base, data))


def _trial_seconds(config: SynthConfig) -> float:
    """Projected seconds to simulate and fit one trial of ``config`` with one method
    (the sweep's measured costs, :mod:`dsest.jobs.sweep_costs`, the trials of a task
    stepped together)."""
    fit = (FIT_S + config.n_samples * FIT_SAMPLE_S) / 3  # the sweep's cost is of 3 methods
    return fit + config.n_samples * config.substeps * STEP_S / STEPPED_TOGETHER


def check_size(
    *,
    counts: int,
    n_max: int,
    experiments: int,
    durations_s: Sequence[float],
    base: SynthConfig,
    engine: EngineSpec | None = None,
) -> None:
    """Refuse (:class:`ConfigError`) a plan that would not fit, before anything is built:
    ``counts`` repeat counts up to ``n_max``, ``experiments`` experiments, a trial length of
    each of ``durations_s`` (s) over ``base``, on ``engine`` (None: inline).

    Its trials (2 stiffnesses x experiments x n_max per length) in this process' memory
    (:func:`dsest.ingest.guards.memory_problem`), a task's simulation per local worker,
    and its projected time (the trials on the engine's workers, the rank-sum tests here)
    beyond :data:`dsest.engine.MAX_RUN_S`. The error names what to lower (``repeats``,
    ``experiments`` or ``durations_s``) and says the estimate and what would fit; it is
    what ``dsest plan --repeats 2..1000000000`` gets, in well under a second.
    """
    engine = engine or EngineSpec()
    lengths = tuple(durations_s) or (base.duration_s,)
    configs = [dataclasses.replace(base, duration_s=float(d)) for d in lengths]
    per_length = 2 * experiments * n_max
    trials = per_length * len(configs)
    samples = max(c.n_samples for c in configs)
    what = (
        f"the plan ({len(configs)} trial length{'s' if len(configs) > 1 else ''} x 2 "
        f"stiffnesses x {experiments:,} experiments x {n_max:,} repeats = {trials:,} "
        f"trials of up to {samples:,} samples, {counts:,} repeat counts to test)"
    )
    # what is too big: the larger of repeats and experiments against their defaults
    key, value, name = (
        ("repeats", n_max, "repeats")
        if n_max / 20 >= experiments / 200
        else ("experiments", experiments, "experiments")
    )
    other = f"at {experiments:,} experiments" if key == "repeats" else f"at {n_max:,} repeats"
    need = float(trials) * PLAN_TRIAL_BYTES + float(counts) * experiments * len(configs) * 64
    problem = guards.memory_problem(need, what)
    if problem is not None:
        fit = int(value * guards.MEMORY_SHARE * guards.available_memory() / need)
        raise ConfigError(f"{problem}; at most about {fit:,} {name} fit {other}", key=key)
    if engine.kind == "local":  # a task's trials stepped in each worker at once
        workers = engine.jobs
        experiments_per_task = min(
            experiments,
            max(math.ceil(MIN_TASK_TRIALS / (2 * n_max)), math.ceil(experiments / (4 * workers))),
        )
        task = experiments_per_task * 2 * n_max
        alone = worst = 0
        for c in configs:
            one = simulator.batch_bytes(c, 1)
            table = TABLES_IN_FLIGHT * c.n_samples * 20 * guards.SAMPLE_BYTES
            alone = max(alone, one + table)
            worst = max(
                worst,
                task * SPEC_BYTES + min(max(int(simulator.BATCH_BYTES), one), task * one) + table,
            )
        at_once = f" ({workers} at once)" if workers > 1 else ""
        problem = guards.memory_problem(
            float(alone) * workers, f"a trial of {samples:,} samples{at_once}"
        )
        if problem is not None:
            raise ConfigError(
                f"{problem}; shorten the trials or lower the sample rate",
                key="durations_s" if durations_s else "duration_s",
            )
        problem = guards.memory_problem(
            float(worst) * workers + need, f"{what}, in tasks of {task:,} trials{at_once}"
        )
        if problem is not None:
            raise ConfigError(
                f"{problem}; lower {name}" + (" or --jobs" if workers > 1 else ""), key=key
            )
    work = sum(per_length * _trial_seconds(c) for c in configs)
    tests = float(counts) * experiments * len(configs) * TEST_S
    problem = run_time_problem(tests, work, engine, what)
    if problem is not None:
        parallel = engine.parallelism
        total = tests + (work / parallel if parallel else 0.0)
        fit = int(value * engines.MAX_RUN_S / total)
        raise ConfigError(
            f"{problem}; at most about {fit:,} {name} fit in that time "
            f"{other} (or run on more workers: --jobs, --scheduler)",
            key=key,
        )


@dataclass(frozen=True)
class PlanTask:
    """The trials one engine task simulates and fits (picklable)."""

    config: SynthConfig
    specs: tuple[SimTrialSpec, ...]
    estimate: EstimateConfig


@dataclass
class PlanOutcome:
    """What a plan found: the power points per trial length, the smallest repeat counts
    reaching the target (point estimate, and with the interval's lower end), the files."""

    points: dict[float, list[PowerPoint]]
    smallest: dict[float, int | None]
    conservative: dict[float, int | None]
    trials: int = 0
    tasks: int = 0
    seconds: float = 0.0
    files: list[str] = field(default_factory=list)


def fit_trials(task: PlanTask) -> list[tuple[float, int, float | None, float | None]]:
    """Simulate and fit one task's trials: (k0_nominal N/m, repeat, k_hat, k_ref N/m) each."""
    fit = trial_fitter(task.estimate, "plan")
    out = []
    for table in iter_synth_trials(task.config, specs=task.specs):
        rows, _ = fit(table)
        r = rows[0]
        out.append((float(r["k0_nominal"]), int(r["repeat"]), r["k_hat"], r["k_ref"]))
    return out


def tasks_of(spec: PlanSpec, config: SynthConfig, workers: int) -> list[PlanTask]:
    """The protocol's trials in tasks of whole experiments: at least :data:`MIN_TASK_TRIALS`
    trials each, and at least 4 tasks per worker when there are enough experiments."""
    n_max = max(spec.repeats)
    per_experiment = 2 * n_max
    size = max(
        math.ceil(MIN_TASK_TRIALS / per_experiment), math.ceil(spec.experiments / (4 * workers))
    )
    size = min(size, spec.experiments)
    by_repeat: dict[int, list[SimTrialSpec]] = {}
    for s in specs_of(config):
        by_repeat.setdefault(s.repeat // n_max, []).append(s)
    estimate = EstimateConfig(methods=(spec.method,), ci_level=None)
    return [
        PlanTask(
            config,
            tuple(
                s for e in range(first, min(first + size, spec.experiments)) for s in by_repeat[e]
            ),
            estimate,
        )
        for first in range(0, spec.experiments, size)
    ]


def estimate_matrix(
    rows: Sequence[tuple[float, int, float | None, float | None]], spec: PlanSpec
) -> tuple[np.ndarray, np.ndarray]:
    """The fitted ``k_hat`` as two arrays of shape (experiments, n_max), N/m: row ``s`` holds
    repeats ``s n_max ..`` at ``k_from`` and at ``k_to`` (NaN for a failed fit)."""
    n_max = max(spec.repeats)
    a = np.full((spec.experiments, n_max), np.nan)
    b = np.full((spec.experiments, n_max), np.nan)
    for k0, repeat, k_hat, _ in rows:
        target = a if k0 == spec.k_from else b
        target[repeat // n_max, repeat % n_max] = np.nan if k_hat is None else k_hat
    return a, b


def plan(
    spec: PlanSpec,
    dest: str | Path,
    context: JobContext,
    engine: EngineSpec | None = None,
    *,
    dpi: int = DEFAULT_PLAN_DPI,
    inputs: Sequence[Mapping[str, str]] = (),
) -> PlanOutcome:
    """Estimate the power curve of ``spec`` by simulation and write the plan folder ``dest``.

    The context's ``progress`` counts the simulated trials; its ``warn`` gets, per trial
    length, how many fits gave no estimate. Raises :class:`ConfigError` for a bad
    ``dest``, engine or simulator key, or a plan too big for the memory or the time
    (:func:`check_size`), before any work,
    :class:`~dsest.errors.InputError` for a protocol the simulator cannot run (unstable)
    before any work.
    """
    started = time.perf_counter()
    out = publish.check_folder_destination(dest, OUTPUTS)
    run_spec = engine or EngineSpec()
    check_size(
        counts=len(spec.repeats),
        n_max=max(spec.repeats),
        experiments=spec.experiments,
        durations_s=spec.durations_s,
        base=spec.base,
        engine=run_spec,
    )
    check_engine(run_spec)
    configs = {d: spec.protocol_config(d) for d in spec.lengths}
    for config in configs.values():
        one = replace(config, protocol=replace(config.protocol, repeats=1))
        check_stability(config.effective(), specs_of(one))
    workers = run_spec.jobs if run_spec.kind == "local" else 8
    tasks = [(d, t) for d, c in configs.items() for t in tasks_of(spec, c, workers)]
    total = sum(len(t.specs) for _, t in tasks)
    if run_spec.kind == "local":
        run_spec = replace(run_spec, jobs=min(run_spec.jobs, len(tasks)))
    rows: dict[float, list[tuple[float, int, float | None, float | None]]] = {
        d: [] for d in configs
    }
    done = 0
    context.progress(0, total, "trials")
    with open_engine(run_spec) as runner:
        for (duration, _), fitted in zip(
            tasks, runner.map(fit_trials, [t for _, t in tasks]), strict=True
        ):
            rows[duration].extend(fitted)
            done += len(fitted)
            context.progress(done, total, "trials")
    outcome = PlanOutcome({}, {}, {}, trials=total, tasks=len(tasks))
    estimates = []
    for duration, fitted in rows.items():
        a, b = estimate_matrix(fitted, spec)
        missing = int(np.isnan(a).sum() + np.isnan(b).sum())
        if missing:
            context.warning(
                f"{missing} of {a.size + b.size} fits at {duration:g} s gave no estimate "
                "(left out of their experiments)"
            )
        points = power_curve(a, b, sorted(spec.repeats), spec.alpha)
        outcome.points[duration] = points
        outcome.smallest[duration] = smallest_n(points, spec.target)
        outcome.conservative[duration] = smallest_n(points, spec.target, conservative=True)
        n_max = max(spec.repeats)
        estimates.append(
            pl.DataFrame(
                [
                    {
                        "duration_s": duration,
                        "k0_nominal": k0,
                        "repeat": r,
                        "experiment": r // n_max,
                        "position": r % n_max,
                        "k_hat": k,
                        "k_ref": ref,
                    }
                    for k0, r, k, ref in fitted
                ],
                schema={
                    "duration_s": pl.Float64,
                    "k0_nominal": pl.Float64,
                    "repeat": pl.Int64,
                    "experiment": pl.Int64,
                    "position": pl.Int64,
                    "k_hat": pl.Float64,
                    "k_ref": pl.Float64,
                },
            ).sort("k0_nominal", "repeat")
        )
    table = power_table(outcome)
    record = plan_record(spec)
    step = provenance.step("plan", context.command, record, inputs)
    meta = provenance.encode(provenance.build("plan", [step]))
    with publish.staged_folder(out, OUTPUTS) as staging:
        table.write_csv(staging / POWER_CSV)
        (staging / POWER_MD).write_text(power_markdown(spec, outcome, table), encoding="utf-8")
        power_figure(spec, outcome.points, staging / POWER_PNG, dpi)
        tableio.write_table(staging / ESTIMATES, pl.concat(estimates).to_arrow(), meta)
    outcome.files = list(OUTPUTS)
    outcome.seconds = time.perf_counter() - started
    return outcome


def plan_record(spec: PlanSpec) -> dict[str, Any]:
    """The plan's resolved parameters for the provenance (simulator configuration in full)."""
    given = {f.name: getattr(spec, f.name) for f in dataclasses.fields(spec) if f.name != "base"}
    out: dict[str, Any] = json.loads(json.dumps(given))  # JSON-safe (tuples as lists)
    out["base"] = spec.base.to_dict()
    out["test"] = "rank-sum, two-sided"
    out["power_ci"] = f"Clopper-Pearson {POWER_CI_LEVEL:g}"
    return out


def power_table(outcome: PlanOutcome) -> pl.DataFrame:
    """power.csv: one row per trial length x repeat count (:data:`POWER_COLUMNS`)."""
    rows = [
        {
            "duration_s": d,
            "repeats": p.n,
            "experiments": p.experiments,
            "detected": p.detected,
            "power": p.power,
            "power_low": p.low,
            "power_high": p.high,
        }
        for d, points in outcome.points.items()
        for p in points
    ]
    return pl.DataFrame(
        rows,
        schema={
            "duration_s": pl.Float64,
            "repeats": pl.Int64,
            "experiments": pl.Int64,
            "detected": pl.Int64,
            "power": pl.Float64,
            "power_low": pl.Float64,
            "power_high": pl.Float64,
        },
    )


def answer(spec: PlanSpec, outcome: PlanOutcome, duration: float) -> str:
    """One line: the smallest repeat count reaching the target at one trial length."""
    n, safe = outcome.smallest[duration], outcome.conservative[duration]
    what = (
        f"{spec.k_from:g} -> {spec.k_to:g} N/m at {spec.delay_s * 1000:g} ms, "
        f"{spec.method}, {duration:g} s trials"
    )
    if n is None:
        best = max(outcome.points[duration], key=lambda p: p.power)
        return (
            f"{what}: power {spec.target:g} not reached up to {max(spec.repeats)} "
            f"repeats (best {best.power:.2f} at {best.n})"
        )
    tail = (
        f"; {safe} with the interval's lower end above it"
        if safe is not None
        else "; no count tried has the interval's lower end above it"
    )
    return f"{what}: {n} repeats per stiffness reach power {spec.target:g}{tail}"


def power_markdown(spec: PlanSpec, outcome: PlanOutcome, table: pl.DataFrame) -> str:
    """power.md: the answer per trial length and the power table."""
    lines = [
        f"# Plan: {spec.k_from:g} -> {spec.k_to:g} N/m, delay {spec.delay_s * 1000:g} ms, "
        f"{spec.method}",
        "",
        f"Two-sided rank-sum test at alpha {spec.alpha:g}; {spec.experiments} simulated "
        f"experiments per point; power with its {POWER_CI_LEVEL * 100:g} % "
        "Clopper–Pearson interval.",
        "",
    ]
    lines += [f"- {answer(spec, outcome, d)}" for d in outcome.points]
    rows = [
        [
            f"{r['duration_s']:g}",
            str(r["repeats"]),
            f"{r['detected']}/{r['experiments']}",
            f"{r['power']:.3f} [{r['power_low']:.3f}, {r['power_high']:.3f}]",
        ]
        for r in table.iter_rows(named=True)
    ]
    lines += [
        "",
        md_table(["trial length (s)", "repeats", "detected", "power [95 % interval]"], rows),
    ]
    return "\n".join(lines) + "\n"
