"""``dsest report``: a results file (and optionally its trials and tracks) in, a report folder out.

This module only orchestrates: it opens the inputs, hands their tables to the
pure functions of :mod:`dsest.reports` and :mod:`dsest.stats` (checks, sample
density, statistics, claims, figures, tables, captions) and writes the files.
The folder is built in a staging folder beside the destination and published
in one atomic swap (:func:`dsest.publish.staged_folder`): bad input (exit 3),
a failure or an interrupt leaves the destination as it was.

When the results hold several observers of the same simulated trials (the
network protocol writes each trial once per observer, ``echo`` and ``shift``),
the standard report is made per observer, each in its own subfolder
``observer_<name>/``, and the top page compares the observers with paired
signed-rank tests; ``ReportConfig.observer`` picks one observer instead.
"""

from __future__ import annotations

import os
from collections.abc import Callable, Mapping, Sequence
from dataclasses import asdict, dataclass, field, replace
from html import escape as _escape
from pathlib import Path
from typing import IO, Any

import numpy as np
import polars as pl

from dsest import __version__, provenance, publish, tableio
from dsest.dataset import glob_root, is_dataset
from dsest.errors import ConfigError, InputError
from dsest.ingest import schema
from dsest.jobs.report_data import LOCAL_ID, Origin, ResultsInput, open_named
from dsest.progress import Progress, no_progress
from dsest.reports.k0_labels import K0Labels, schedule_label

BOXPLOT, SIGNED, REGRESSION, TRACKING, GRID = (
    "ape_boxplot", "signed_error", "regression", "tracking", "network_grid")
SUMMARY_CSV, METHODS_CSV, DELAYS_CSV = "summary.csv", "wilcoxon_methods.csv", "wilcoxon_delays.csv"
TRIALS_CSV, OBSERVERS_CSV, TRACKING_CSV = "trials.csv", "wilcoxon_observers.csv", \
    "tracking_metrics.csv"
GRID_CSV, GRID_MD = "network_grid.csv", "network_grid.md"
#: The groups compared, on the top page of a report split by partition keys (``by``).
GROUPS_CSV, GROUPS_FIGURE = "groups.csv", "groups"
#: The velocity section of limb trials (docs/report.md, "Limb trials: velocity dependence").
RESISTANCE, VDI_FIGURE = "velocity_resistance", "velocity_index"
VDI_CSV, BINS_CSV, BINS_SUMMARY_CSV, SEPARATION_CSV = (
    "velocity_index.csv", "velocity_bins.csv", "velocity_bins_summary.csv",
    "velocity_separation.csv")
SUMMARY_MD, INDEX_HTML = "summary.md", "index.html"
VECTOR_FORMATS = ("pdf", "svg")
P_ADJUST = ("none", "holm")
#: CSS pixels per inch of figure in index.html (a 3.4 in column shows 540 px wide).
CSS_PX_PER_IN = 160
#: Prefix of the per-observer subfolders.
OBSERVER_DIR = "observer_"
#: Columns of a trials file that describe a trial's network cell and observer, a
#: simulated limb trial's limb and expert profile, and a simulated trial's k0 schedule (the
#: name of its K0 when its stiffness varies: :mod:`dsest.reports.k0_labels`).
DESIGN_COLUMNS = ("observer", "jitter_sd_s", "loss_rate", "limb", "profile", "k0_schedule")

#: Every name a report may write: an old one the new report does not write is dropped.
OWNED: frozenset[str] = frozenset(
    {f"{stem}.{ext}" for stem in (BOXPLOT, SIGNED, REGRESSION, TRACKING, GRID, RESISTANCE,
                                  VDI_FIGURE, GROUPS_FIGURE)
     for ext in ("png", *VECTOR_FORMATS)}
    | {SUMMARY_CSV, METHODS_CSV, DELAYS_CSV, TRIALS_CSV, OBSERVERS_CSV, TRACKING_CSV, GRID_CSV,
       GRID_MD, SUMMARY_MD, INDEX_HTML, VDI_CSV, BINS_CSV, BINS_SUMMARY_CSV, SEPARATION_CSV,
       GROUPS_CSV})


@dataclass(frozen=True)
class ReportConfig:
    """Parameters of a report (stored in the provenance of the report step).

    ``test``: the methods family's test, "rank-sum" (the paper's) or "signed-rank"
    (paired by trial); ``alpha``: significance level of the marks and claims;
    ``p_adjust``: which p the figures' marks use, "none" (the paper's rule) or
    "holm"; ``vector``: format of the figures' vector copy; ``dpi``: PNG
    resolution; ``free_y``: each panel its own vertical scale (default: shared
    along a row); ``observer``: report only this observer of a file with several;
    ``jobs``: readers of the trials file; ``by``: partition keys of a results dataset
    to split the report by (one report per combination of their values, and the groups
    compared on the top page).
    """

    test: str = "rank-sum"
    alpha: float = 0.05
    vector: str = "pdf"
    dpi: int = 300
    jobs: int = 1
    p_adjust: str = "none"
    free_y: bool = False
    observer: str | None = None
    by: tuple[str, ...] = ()

    def __post_init__(self) -> None:
        from dsest.stats.compare import TESTS

        if self.test not in TESTS:
            raise ConfigError(f"unknown test {self.test!r}; choose from {', '.join(TESTS)}",
                              key="test")
        if not (np.isfinite(self.alpha) and 0 < self.alpha < 1):
            raise ConfigError(f"must be between 0 and 1, got {self.alpha}", key="alpha")
        if self.vector not in VECTOR_FORMATS:
            raise ConfigError(f"must be one of {', '.join(VECTOR_FORMATS)}, got {self.vector!r}",
                              key="vector")
        if not 50 <= self.dpi <= 1200:
            raise ConfigError(f"must be between 50 and 1200, got {self.dpi}", key="dpi")
        if self.jobs < 1:
            raise ConfigError(f"must be >= 1, got {self.jobs}", key="jobs")
        if self.p_adjust not in P_ADJUST:
            raise ConfigError(f"must be one of {', '.join(P_ADJUST)}, got {self.p_adjust!r}",
                              key="p_adjust")


@dataclass
class ReportOutcome:
    """What a report wrote: the folder, the file names, the notes, the claims' verdicts.

    ``trials``: trials per observer group (one group, key None, without observers);
    ``marks``: per group the boxplot's marks, (axis, k0, delay_s, method, direction).
    """

    directory: Path
    files: list[str]
    notes: list[str] = field(default_factory=list)
    verdicts: dict[str, str] = field(default_factory=dict)
    trials: dict[str | None, int] = field(default_factory=dict)
    marks: dict[str | None, list[tuple]] = field(default_factory=dict)


# ----------------------------------------------------------------------------- reading


_open = open_named


def read_results(source: tableio.TableSource) -> pl.DataFrame:
    """The checked results of ``source`` (see :func:`dsest.reports.input_checks.check_results`)."""
    from dsest.reports.input_checks import check_results, check_results_columns

    check_results_columns(source.schema.names, source.provenance, source.name)
    frame = pl.from_arrow(source.read_all())
    assert isinstance(frame, pl.DataFrame)
    return check_results(frame, source.name)


@dataclass(frozen=True)
class VelocitySpec:
    """How the velocity measures of limb trials are computed: as the results were estimated.

    ``methods``: the expert-side methods (the reference is added when the trials have the
    novice's sensors); ``robot``: the robots' dynamics per axis taken off the fits, or None;
    ``window_s``: the differentiator's window (s); ``eps_m``: NWLS's ε (m); ``ci_level``: the
    intervals' level; ``notes``: what the report says about these choices.
    """

    methods: tuple[str, ...]
    robot: Mapping[str, Any] | None
    window_s: float
    eps_m: float
    ci_level: float
    notes: tuple[str, ...] = ()


def velocity_spec(provenance: Mapping[str, Any] | None, results: pl.DataFrame,
                  source_name: str) -> VelocitySpec:
    """The :class:`VelocitySpec` of a results file: its estimate step's ``robot``,
    ``velocity_window_s``, ``eps_m`` and ``ci_level`` (the defaults where it has none; a
    stiffness-only estimate: no robots, said in a note)."""
    from dsest.estimators.derivative import DEFAULT_VELOCITY_WINDOW_S
    from dsest.estimators.driver import DEFAULT_CI_LEVEL
    from dsest.estimators.methods import METHODS
    from dsest.estimators.regressions import DEFAULT_EPS_M
    from dsest.estimators.robot import RobotDynamics

    steps = [s for s in (provenance or {}).get("steps", []) if s.get("step") == "estimate"]
    cfg: Mapping[str, Any] = (steps[-1].get("config") or {}) if steps else {}
    have = set(results["method"].to_list())
    methods = tuple(m for m in METHODS if m in have)
    notes = []
    if not steps:
        notes.append(f"{source_name} does not record its estimate's configuration: the "
                     "velocity measures use the default window and no robot dynamics.")
    robot = None
    if cfg.get("robot"):
        robot = {axis: RobotDynamics(**{k: float(v[k]) for k in RobotDynamics.keys()})
                 for axis, v in cfg["robot"].items()}
    elif steps:
        model = cfg.get("model", "k")
        notes.append(
            ("The results are stiffness-only (--model k)" if model == "k" else
             "The results were estimated without the robots' dynamics (no --robot)")
            + ": the velocity index and bins are computed without them too (robot=None), so "
            "the robots' dry friction, which does not grow with speed, pulls the expert-side "
            "index below 0. Estimate with --model kb --robot h-man|FILE to take them off.")
    level = cfg.get("ci_level")
    if steps and level is None:
        notes.append(f"The results have no intervals (--ci none); the velocity measures' "
                     f"intervals are at {DEFAULT_CI_LEVEL * 100:g} %.")
    return VelocitySpec(methods, robot, float(cfg.get("velocity_window_s",
                                                      DEFAULT_VELOCITY_WINDOW_S)),
                        float(cfg.get("eps_m", DEFAULT_EPS_M)),
                        float(level) if level is not None else DEFAULT_CI_LEVEL, tuple(notes))


@dataclass
class _Velocity:
    """The velocity measures of limb trials: rows of velocity_index and velocity_bins, each
    trial's axis, limb, profile, delay and repeat, and the spec they were computed with."""

    spec: VelocitySpec
    index: list[dict[str, Any]] = field(default_factory=list)
    bins: list[dict[str, Any]] = field(default_factory=list)
    trials: dict[str, dict[str, Any]] = field(default_factory=dict)
    no_robot: set[str] = field(default_factory=set)  # axes without robot dynamics

    def restricted(self, trial_ids: set[str]) -> _Velocity:
        """The measures of the trials ``trial_ids`` only (one group of a split report)."""
        return _Velocity(self.spec, [r for r in self.index if r["trial_id"] in trial_ids],
                         [r for r in self.bins if r["trial_id"] in trial_ids],
                         {t: v for t, v in self.trials.items() if t in trial_ids},
                         set(self.no_robot))

    def add(self, table: Any, file: str, info: Mapping[str, Any]) -> None:
        """Compute one trial's velocity index and bins (:func:`velocity_measures`)."""
        from dsest.estimators.velocity import velocity_measures
        from dsest.jobs.estimate import trial_from_table

        trial = trial_from_table(table, file)
        robot = None
        if self.spec.robot is not None:
            robot = self.spec.robot.get(trial.axis)
            if robot is None:
                self.no_robot.add(trial.axis)
        try:
            index, binned = velocity_measures(
                trial, (*self.spec.methods, "reference"), eps=self.spec.eps_m,
                ci_level=self.spec.ci_level, window_s=self.spec.window_s, robot=robot)
        except InputError as exc:
            raise exc.located(file=file) from None
        self.index += index
        self.bins += binned
        self.trials[trial.trial_id] = dict(info)


@dataclass
class _Samples:
    mode: str
    densities: dict[tuple[str | None, str | None], Any]  # (group, observer) -> SampleDensity
    design: dict[str, dict[str, Any]]  # trial id -> observer, jitter_sd_s, loss_rate, limb, …
    notes: list[str]
    origin: Origin
    velocity: _Velocity | None = None  # limb trials only


def read_samples(path: str | Path, results: pl.DataFrame | ResultsInput, jobs: int,
                 progress: Progress, stdin: IO[bytes] | None = None,
                 names: Mapping[str, str] | None = None,
                 velocity: VelocitySpec | None = None,
                 groups: Mapping[str, str] | None = None) -> _Samples:
    """One pass over a trials file, or over the files of a trials dataset one at a time
    (matched to the results by partition keys and trial id, see
    :func:`dsest.jobs.report_data.sample_files`): the force–displacement density of every
    condition (per group and observer), each trial's network cell and observer, and, when
    the trials are simulated limbs (a ``limb`` column) and ``velocity`` is given, each
    trial's velocity index and bins computed as ``velocity`` says.

    ``groups``: trial id -> the label of its ``--by`` group (the densities are kept per
    group, so that each group's regression figure has its own trials). Memory: one file's
    reader (a few trials) and the densities' fixed grids.
    """
    from dsest.jobs import report_data
    from dsest.reports.sample_density import SIGNALS, SampleDensity, mode_for

    res = report_data.as_results_input(results)
    frame = res.frame
    names = names or {}
    shown, files = report_data.sample_files(path, res, stdin, names)
    keys = ("trial_id", "axis", "delay_s", "k0_nominal")
    result_obs: dict[str, str | None] = {}
    if "observer" in frame.columns:
        result_obs = dict(frame.select("trial_id", "observer").unique("trial_id").rows())
    group_of = groups or {}
    densities: dict[tuple[str | None, str | None], SampleDensity] = {}
    design: dict[str, dict[str, Any]] = {}
    records: list[dict[str, str]] = []
    first_prov: dict[str, Any] | None = None
    mode: str | None = None
    vel: _Velocity | None = None
    probe: SampleDensity | None = None
    for i, (f, source) in enumerate(report_data.iter_sources(files, stdin, names), 1):
        name = source.name
        schema.validate_schema(source.schema, name, required=keys)
        has = set(source.schema.names)
        file_mode = mode_for(has)
        if mode is None:
            mode = file_mode
            probe = SampleDensity(frame, mode)  # condition checks and the unmatched count
            first_prov = source.provenance
            if velocity is not None and "limb" in has:
                vel = _Velocity(velocity)
        elif file_mode != mode:
            raise InputError(f"has {'the' if file_mode == 'novice' else 'no'} novice sensors (x2, "
                             f"f2), unlike {files[0].name}: one regression figure cannot "
                             "show both", file=name)
        assert probe is not None
        signals = SIGNALS[mode]
        schema.validate_schema(source.schema, name, required=signals)
        design_cols = [c for c in DESIGN_COLUMNS if c in has]
        columns = [*keys, *signals, *design_cols]
        if vel is not None:  # the whole trial: every canonical column it has
            columns += [c for c in schema.NAMES if c in has and c not in columns]
        from dsest.jobs.estimate import trial_total

        total = trial_total(source)  # trials, not row groups (None: known at the end)
        seen = 0
        for table in source.iter_trials(columns, jobs=jobs):
            seen += 1
            if len(files) == 1:
                progress(seen, total, "trials")
            schema.validate_trial(table, name, required=(*keys, *signals))
            table = report_data.qualified(table, f.prefix)
            tid = schema.trial_id_of(table)
            first = {c: table.column(c)[0].as_py() for c in (*keys, *design_cols)}
            if not probe.check_condition(tid, first, name):
                continue
            if design_cols:
                design[tid] = {c: first[c] for c in design_cols}
            obs = result_obs.get(tid, first.get("observer"))
            key = (group_of.get(tid), obs)
            density = densities.get(key)
            if density is None:
                density = densities[key] = SampleDensity(frame, mode)
            recorded = all(schema.has_signal(table, s) for s in signals)
            a, b = ((schema.signal_array(table, s) for s in signals) if recorded
                    else (None, None))
            density.add(tid, a, b)
            if vel is not None:
                vel.add(table, name, {"axis": first["axis"], "delay_s": first["delay_s"],
                                      "repeat": table.column("repeat")[0].as_py()
                                      if "repeat" in table.column_names else None,
                                      "limb": first.get("limb"),
                                      "profile": first.get("profile"),
                                      "partition": f.prefix})
        if len(files) == 1 and total != seen:
            progress(seen, seen, "trials")
        records.append(source.input_record())
        if len(files) > 1:
            progress(i, len(files), "files")
    assert mode is not None and probe is not None
    if not densities:
        probe.notes(shown)  # raises: none of the results' trials is in the file
    notes = [] if not probe.unmatched else [
        f"{shown}: {probe.unmatched} trial(s) not in the results were left out of the "
        "regression figure"]
    origin = Origin(shown if is_dataset(path) else name, first_prov, records, len(files))
    return _Samples(mode, dict(densities), design, notes, origin, vel)


@dataclass
class _Tracks:
    frame: pl.DataFrame
    metrics: pl.DataFrame
    summary: pl.DataFrame
    notes: list[str]
    origin: Origin
    labels: dict[str, str]  # k0 schedule -> label for people


def read_tracks(path: str | Path, results: pl.DataFrame | ResultsInput,
                stdin: IO[bytes] | None = None, names: Mapping[str, str] | None = None) -> _Tracks:
    """Read and check a tracks file (output of ``dsest track``), or the files of a tracks
    dataset (``dsest track STUDY/``, matched to the results as samples are, see
    :func:`read_samples`), and compute the metrics.

    Raises :class:`InputError` (file, trial, column named) for a results or trials
    file given as tracks or a bad tracks table (see
    :func:`dsest.reports.input_checks.check_tracks`).
    """
    from dsest.estimators.tracks_schema import ESTIMATORS
    from dsest.jobs import report_data
    from dsest.reports.captions import tracking_notes
    from dsest.reports.figures_tracking import tracking_metrics_table, tracking_summary
    from dsest.reports.input_checks import (
        TRACKS_OPTIONAL,
        TRACKS_REQUIRED,
        check_tracks,
        check_tracks_columns,
    )

    res = report_data.as_results_input(results)
    names = names or {}
    shown, files = report_data.sample_files(path, res, stdin, names, what="tracks")
    parts: list[pl.DataFrame] = []
    records: list[dict[str, str]] = []
    first_prov: dict[str, Any] | None = None
    name = shown
    for i, (f, source) in enumerate(report_data.iter_sources(files, stdin, names)):
        name = source.name
        present = set(source.schema.names)
        check_tracks_columns(present, source.provenance, source.name)
        wanted = [c for c in (*TRACKS_REQUIRED, *TRACKS_OPTIONAL) if c in present]
        part = pl.from_arrow(report_data.qualified(source.read_all(wanted), f.prefix))
        assert isinstance(part, pl.DataFrame)
        parts.append(part)
        records.append(source.input_record())
        if i == 0:
            first_prov = source.provenance
    shown = shown if is_dataset(path) else name
    raw = pl.concat(parts, how="diagonal_relaxed")
    frame, notes = check_tracks(raw, res.frame, shown, tuple(ESTIMATORS))
    labels = {s: schedule_label(s) for s in frame["k0_schedule"].drop_nulls().unique()
              } if "k0_schedule" in frame.columns else {}
    metrics = tracking_metrics_table(frame, schedule_labels=labels)
    notes += tracking_notes(metrics, shown)
    origin = Origin(shown, first_prov, records, len(files))
    return _Tracks(frame, metrics, tracking_summary(metrics), notes, origin, labels)


def _schedules(tracks: pl.DataFrame) -> dict[str, str | None]:
    """trial id -> k0 schedule of a tracks frame (for the names of the trials whose
    stiffness varies, :func:`dsest.reports.k0_labels.k0_labels`)."""
    if "k0_schedule" not in tracks.columns:
        return {}
    per = tracks.select("trial_id", "k0_schedule").unique("trial_id", keep="first")
    return dict(zip(per["trial_id"].to_list(), per["k0_schedule"].to_list(), strict=True))


def _attach_design(frame: pl.DataFrame, design: Mapping[str, Mapping[str, Any]]) -> pl.DataFrame:
    """The results with the samples' observer / network cell per trial (when not there yet)."""
    if not design:
        return frame
    cols = [c for c in DESIGN_COLUMNS if c not in frame.columns
            and any(c in d for d in design.values())]
    if not cols:
        return frame
    rows = [{"trial_id": t, **{c: d.get(c) for c in cols}} for t, d in design.items()]
    types = {"trial_id": pl.String, "observer": pl.String, "jitter_sd_s": pl.Float64,
             "loss_rate": pl.Float64, "limb": pl.String, "profile": pl.String,
             "k0_schedule": pl.String}
    table = pl.DataFrame(rows, schema={c: types[c] for c in ("trial_id", *cols)})
    return frame.join(table, on="trial_id", how="left")


# ----------------------------------------------------------------------------- writing


def report_dir(
    results: str | Path,
    dest: str | Path,
    config: ReportConfig,
    command: str,
    samples: str | Path | None = None,
    tracks: str | Path | None = None,
    progress: Progress = no_progress,
    warn: Callable[[str], None] | None = None,
    stdin: IO[bytes] | None = None,
    names: Mapping[str, str] | None = None,
) -> ReportOutcome:
    """Write the report of ``results`` (and ``samples``, its trials) as folder ``dest``.

    ``results``, ``samples`` and ``tracks`` are each a file (``-``: ``stdin``) or a
    dataset (a folder, recursively, or a glob: see :mod:`dsest.jobs.report_data`).
    ``tracks`` (of ``dsest track``) adds the tracking figure, the tracking metrics per
    trial x method (``tracking_metrics.csv``) and their summary. ``names`` maps a path
    read to the name it gets in errors and the provenance (see :func:`build_report`).
    The folder is built beside ``dest`` and swapped in when complete. Raises
    :class:`ConfigError` for a bad destination (also one that holds or is an input)
    before any work and :class:`InputError` for bad input; either leaves ``dest`` as
    it was.
    """
    _check_stdio(results, samples, tracks)
    dest = publish.check_folder_destination(dest)
    check_not_input(dest, results, samples, tracks)
    with publish.staged_folder(dest, REPORT_WRITES) as staging:
        return build_report(results, staging, config, command, samples=samples,
                            tracks=tracks, progress=progress, warn=warn, stdin=stdin,
                            directory=dest, names=names)


def check_not_input(dest: Path, *inputs: str | Path | None) -> None:
    """Refuse a report folder that is an input, or holds one, or lies inside an input's
    folder where it would be read as part of it (ConfigError naming ``output``)."""
    real = str(dest)
    for given in inputs:
        if given is None or str(given) == tableio.STDIO:
            continue
        text = str(given)
        root = text if os.path.isdir(text) else (str(glob_root(text)) if is_dataset(text)
                                                  else os.path.dirname(text) or ".")
        root_real = os.path.realpath(root)
        path_real = os.path.realpath(text)
        if (real == path_real or path_real.startswith(real + os.sep)
                or (os.path.isdir(text) and real == root_real)):
            raise ConfigError(f"{dest} holds the input {text}: the report would replace it; "
                              "write the report to another folder", key="output")


#: Where a report writes in its folder (:class:`dsest.publish.Layout`): the names of
#: :data:`OWNED` at the top and inside its sub-reports, which are the per-observer
#: (``observer_*``) and per-group (``KEY=VALUE``, nested for several ``by`` keys)
#: sub-folders. A file there that dsest did not write is refused before any work; a
#: user's file anywhere else, in the folder or in a sub-report, is kept
#: (:func:`dsest.publish.staged_folder`).
REPORT_WRITES = publish.Layout(files=OWNED, folders=(f"{OBSERVER_DIR}*", "*=*"), sub_files=OWNED)


def _check_stdio(*inputs: str | Path | None) -> None:
    labels = ("results", "samples", "tracks")
    stdio = [k for k, v in zip(labels, inputs, strict=True)
             if v is not None and str(v) == tableio.STDIO]
    if len(stdio) > 1:
        flags = {"results": "RESULTS", "samples": "--samples", "tracks": "--tracks"}
        raise ConfigError(f"only one of {' and '.join(flags[s] for s in stdio)} can be read "
                          "from stdin", key=stdio[-1])


@dataclass
class _Job:
    """What every part of one report shares: the inputs read, the provenance, the keys."""

    config: ReportConfig
    results: ResultsInput
    sampled: _Samples | None
    tracked: _Tracks | None
    files_prov: list[tuple[str, str, Any]]
    step: dict[str, Any]

    @property
    def name(self) -> str:
        """The results as shown."""
        return self.results.origin.name

    @property
    def keys(self) -> tuple[str, ...]:
        """The results' partition keys (none for one file)."""
        return tuple(self.results.keys)


@dataclass
class _Node:
    """One report folder written (a standard report, a per-observer or a per-group report):
    its files (relative to it), notes, claims' verdicts, trials per group, marks and what
    the page above it shows of it."""

    label: str | None
    files: list[str]
    notes: list[str]
    verdicts: dict[str, str]
    counts: dict[str | None, int]
    marks: dict[str | None, list[tuple]]
    skipped: list[str]
    n_trials: int
    std: _Standard | None = None  # a standard report (not split further)
    flagged: list[list[str]] = field(default_factory=list)


@dataclass(frozen=True)
class _Part:
    """One part of a split: its label, its subfolder (relative), its rows, and the
    observer and ``--by`` group it is (None where it is not split so)."""

    label: str
    path: str
    frame: pl.DataFrame
    observer: str | None = None
    group: str | None = None


def _split(folder: Path, parts: Sequence[_Part], build: Callable[[_Part, Path], _Node]
           ) -> list[_Node]:
    """The one mechanism of split reports (per observer, per ``--by`` group): each part's
    report is built by ``build`` into its own subfolder ``folder/PART.path`` (created);
    its files and skipped figures are then named from ``folder``."""
    nodes = []
    for part in parts:
        sub = folder / part.path
        sub.mkdir(parents=True)
        node = build(part, sub)
        node.files = [f"{part.path}/{f}" for f in node.files]
        node.skipped = [f"{part.label}: {s}" for s in node.skipped]
        nodes.append(node)
    return nodes


def build_report(
    results: str | Path,
    folder: Path,
    config: ReportConfig,
    command: str,
    samples: str | Path | None = None,
    tracks: str | Path | None = None,
    progress: Progress = no_progress,
    warn: Callable[[str], None] | None = None,
    stdin: IO[bytes] | None = None,
    directory: Path | None = None,
    names: Mapping[str, str] | None = None,
) -> ReportOutcome:
    """Write the report files into the existing folder ``folder`` (a staging folder).

    ``directory``: where the folder will be published (for the outcome; a dataset
    input skips it); ``names``: path read -> name recorded in the provenance and the
    errors. ``config.by``: partition keys to split the report by (ConfigError for a
    key that is not one).
    """
    from dsest.jobs import report_data
    from dsest.reports import groups as groups_mod
    from dsest.reports import observers as obs_mod

    names = names or {}
    _check_stdio(results, samples, tracks)
    exclude = [p for p in (directory, folder) if p is not None]
    res = report_data.read_results_input(results, stdin, names, exclude=exclude)
    by = report_data.check_by(config.by, res)
    frame = res.frame
    group_of: dict[str, str] = {}
    if by:
        for g in groups_mod.groups_of(frame, by):
            ids = frame.filter(groups_mod.in_group(by, g))["trial_id"].unique().to_list()
            group_of.update(dict.fromkeys(ids, g.label))
    sampled = None
    if samples is not None:
        sampled = read_samples(samples, res, config.jobs, progress, stdin=stdin, names=names,
                               velocity=velocity_spec(res.origin.provenance, frame,
                                                      res.origin.name), groups=group_of)
        frame = _attach_design(frame, sampled.design)
    tracked = None
    if tracks is not None:
        tracked = read_tracks(tracks, replace(res, frame=frame), stdin=stdin,
                              names=names)
    observers = obs_mod.observers_in(frame)
    if config.observer is not None:
        if config.observer not in observers:
            have = ", ".join(g for g in observers if g) or "none (the results have no observer)"
            raise ConfigError(f"{config.observer!r} is not an observer of these results "
                              f"(observers: {have})", key="observer")
        frame = frame.filter(pl.col("observer") == config.observer)
    records = list(res.origin.records)
    for extra in (sampled, tracked):
        if extra is not None:
            records += extra.origin.records
    step = provenance.step("report", command, {
        **asdict(config), "samples": None if samples is None else names.get(str(samples),
                                                                            str(samples)),
        "tracks": None if tracks is None else names.get(str(tracks), str(tracks))}, records)
    files_prov = [("Results", _shown(res.origin), res.origin.provenance)]
    if sampled is not None:
        files_prov.append(("Samples (trials)", _shown(sampled.origin),
                           sampled.origin.provenance))
    if tracked is not None:
        files_prov.append(("Tracks", _shown(tracked.origin), tracked.origin.provenance))
    job = _Job(config, res, sampled, tracked, files_prov, step)
    if by:
        node = _by_node(frame, folder, job, by)
    else:
        node = _node(frame, folder, job, group=None, tracked=tracked, up=None, label=None)
    if warn is not None:
        for s in node.skipped:
            warn(s)
    return ReportOutcome(directory or folder, node.files, node.notes, node.verdicts,
                         node.counts, node.marks)


def _shown(origin: Origin) -> str:
    """An input as the provenance section shows it (a dataset: with its file count)."""
    if origin.files == 1 and not is_dataset(origin.name):
        return origin.name
    return (f"{origin.name} ({origin.files} file{'s' if origin.files != 1 else ''}; the "
            "first file's provenance is shown, the report step lists every file)")


def _node(frame: pl.DataFrame, folder: Path, job: _Job, group: str | None,
          tracked: _Tracks | None, up: str | None, label: str | None) -> _Node:
    """The report of ``frame`` into ``folder``: a standard report, or one per observer
    (:func:`_split`) with the observers compared on this folder's page."""
    from dsest.reports import observers as obs_mod
    from dsest.reports import tables

    config, sampled = job.config, job.sampled
    observers = obs_mod.observers_in(frame)
    if len(observers) <= 1:
        observer = observers[0] if observers else None
        written: list[str] = []
        skipped: list[str] = []
        density = None if sampled is None else _density_for(sampled, frame, group, observer)
        std = _standard(frame, folder, job, observer, density, tracked, skipped, label)
        written += std.files
        grid = _network_grid(frame, folder, config, written)
        if sampled is not None and sampled.velocity is not None:
            vel = sampled.velocity.restricted(set(frame["trial_id"].to_list()))
            if vel.trials:
                std.sections.insert(0, _velocity_section(vel, folder, config, written))
        page = _page(std, config, job.files_prov, job.step, grid=grid, skipped=skipped, up=up)
        (folder / INDEX_HTML).write_text(page, encoding="utf-8")
        written.append(INDEX_HTML)
        return _Node(label, written, std.notes, {c.key: c.verdict for c in std.claims},
                     {observer if label is None else label: std.n_trials},
                     {observer if label is None else label: std.marks}, skipped,
                     std.n_trials, std, std.flagged)

    def build(part: _Part, sub: Path) -> _Node:
        sub_skipped: list[str] = []
        density = None if sampled is None else _density_for(sampled, part.frame, group,
                                                             part.observer)
        std = _standard(part.frame, sub, job, part.observer, density, None, sub_skipped, label)
        page = _page(std, config, job.files_prov, job.step, skipped=sub_skipped,
                     up=f"../{INDEX_HTML}")
        (sub / INDEX_HTML).write_text(page, encoding="utf-8")
        return _Node(part.observer, [*std.files, INDEX_HTML], std.notes, {}, {}, {},
                     sub_skipped, std.n_trials, std, std.flagged)

    parts = [_Part(o, f"{OBSERVER_DIR}{o}", frame.filter(pl.col("observer") == o), observer=o)
             for o in observers]
    nodes = _split(folder, parts, build)
    per = [n.std for n in nodes if n.std is not None]
    written = [f for n in nodes for f in n.files]
    skipped = [s for n in nodes for s in n.skipped]
    paired = obs_mod.observer_tests(frame, config.alpha)
    tables.write_csv(paired.table, folder / OBSERVERS_CSV)
    tables.write_csv(_trials_csv(frame, job.keys), folder / TRIALS_CSV)
    written += [OBSERVERS_CSV, TRIALS_CSV]
    grid = _network_grid(frame, folder, config, written)
    track_block = None if tracked is None else _write_tracking(tracked, folder, config,
                                                               written, skipped)
    page, md = _overview_page(frame, per, paired, config, job.name, job.files_prov, job.step,
                              grid, track_block, skipped, pooled=_pooled(frame, job),
                              label=label, up=up)
    (folder / INDEX_HTML).write_text(page, encoding="utf-8")
    (folder / SUMMARY_MD).write_text(md, encoding="utf-8")
    written += [INDEX_HTML, SUMMARY_MD]
    notes = [f"{s.observer}: {n}" for s in per for n in s.notes] + paired.notes
    if tracked is not None:
        notes += tracked.notes
    prefix = "" if label is None else f"{label}/"
    return _Node(label, written, notes,
                 {f"{s.observer}:{c.key}": c.verdict for s in per for c in s.claims},
                 {f"{prefix}{s.observer}": s.n_trials for s in per},
                 {f"{prefix}{s.observer}": s.marks for s in per}, skipped,
                 frame["trial_id"].n_unique(), None, [r for s in per for r in s.flagged])


def _pooled(frame: pl.DataFrame, job: _Job) -> str | None:
    from dsest.reports import captions

    return captions.pooled_text(frame, job.keys) if job.results.is_dataset else None


def _by_node(frame: pl.DataFrame, folder: Path, job: _Job, by: Sequence[str]) -> _Node:
    """One report per combination of the ``by`` keys in ``folder/KEY=VALUE/…/`` (each the
    report of that group's results alone, :func:`_node`), and on this folder's page the
    groups compared (``groups.csv``)."""
    from dsest.reports import groups as groups_mod
    from dsest.reports import tables

    config = job.config
    groups = groups_mod.groups_of(frame, by)
    up = "../" * len(by) + INDEX_HTML

    def build(part: _Part, sub: Path) -> _Node:
        return _node(part.frame, sub, job, group=part.group, tracked=None, up=up,
                     label=part.label)

    parts = [_Part(g.label, g.path, frame.filter(groups_mod.in_group(by, g)), group=g.label)
             for g in groups]
    nodes = _split(folder, parts, build)
    written = [f for n in nodes for f in n.files]
    skipped = [s for n in nodes for s in n.skipped]
    table = groups_mod.comparison(frame, by, groups)
    tables.write_csv(table, folder / GROUPS_CSV)
    tables.write_csv(_trials_csv(frame, job.keys), folder / TRIALS_CSV)
    written += [GROUPS_CSV, TRIALS_CSV]
    track_block = None if job.tracked is None else _write_tracking(
        job.tracked, folder, config, written, skipped)
    figure = None
    if table.height and frame["ape_pct"].is_not_null().any():
        from dsest.reports import html
        from dsest.reports.figures_groups import group_caption, group_figure

        vec = config.vector
        labels = [g.label for g in groups]
        group_figure(table, labels, folder / f"{GROUPS_FIGURE}.png",
                     folder / f"{GROUPS_FIGURE}.{vec}", config.dpi)
        names = [f"{GROUPS_FIGURE}.png", f"{GROUPS_FIGURE}.{vec}"]
        written += names
        figure = html.FigureBlock(title="Median APE per group", caption=group_caption(labels, by),
                                  png=(folder / names[0]).read_bytes(), files=names,
                                  css_px_per_in=CSS_PX_PER_IN, dpi=config.dpi)
    page, md = _groups_page(frame, by, groups, nodes, table, job, track_block, skipped,
                            figure)
    (folder / INDEX_HTML).write_text(page, encoding="utf-8")
    (folder / SUMMARY_MD).write_text(md, encoding="utf-8")
    written += [INDEX_HTML, SUMMARY_MD]
    notes = [f"{n.label}: {x}" for n in nodes for x in n.notes]
    if job.tracked is not None:
        notes += job.tracked.notes
    counts: dict[str | None, int] = {}
    marks: dict[str | None, list[tuple]] = {}
    verdicts: dict[str, str] = {}
    for n in nodes:
        counts.update(n.counts)
        marks.update(n.marks)
        verdicts.update({f"{n.label}:{k}": v for k, v in n.verdicts.items()})
    return _Node(None, written, notes, verdicts, counts, marks, skipped,
                 frame["trial_id"].n_unique(), None, [r for n in nodes for r in n.flagged])


def _density_for(sampled: _Samples, frame: pl.DataFrame, group: str | None,
                 observer: str | None) -> Any:
    density = sampled.densities.get((group, observer))
    mine = [d for (g, _), d in sampled.densities.items() if g == group]
    if density is None and len(mine) == 1 and observer is None:
        density = mine[0]
    if density is not None:
        density.restrict(frame)
    return density


@dataclass
class _Standard:
    """What one standard report wrote and what its page shows."""

    observer: str | None
    files: list[str]
    claims: list[Any]
    figures: list[Any]
    tables: list[Any]
    sections: list[Any]
    notes: list[str]
    context: str
    n_trials: int
    flagged: list[list[str]]
    marks: list[tuple] = field(default_factory=list)
    label: str | None = None  # the --by group


def _trial_table(frame: pl.DataFrame) -> pl.DataFrame:
    from dsest.stats.summary import per_trial_table

    return per_trial_table(frame)


def _trials_csv(frame: pl.DataFrame, keys: Sequence[str],
                trial_frame: pl.DataFrame | None = None) -> pl.DataFrame:
    """trials.csv: the per-trial table with the partition keys in front and each trial's
    id as its own file has it (the report's ``trial_id`` of a dataset is qualified)."""
    table = _trial_table(frame) if trial_frame is None else trial_frame
    if LOCAL_ID not in frame.columns:
        return table
    ids = frame.select("trial_id", *keys, LOCAL_ID).unique("trial_id")
    out = table.with_row_index("_row").join(ids, on="trial_id", how="left").sort("_row")
    out = out.with_columns(pl.col(LOCAL_ID).alias("trial_id"))
    return out.select(*keys, *table.columns)


def _standard(frame: pl.DataFrame, folder: Path, job: _Job, observer: str | None,
              density: Any, tracked: _Tracks | None, skipped: list[str],
              label: str | None = None) -> _Standard:
    """The standard report of one observer (of one group) into ``folder``: figures, CSVs,
    summary.md."""
    from dsest.reports import captions, html, tables
    from dsest.reports import claims as claims_mod
    from dsest.reports.figures_ape import ape_boxplot, signed_error_boxplot
    from dsest.reports.figures_regression import regression_figure
    from dsest.reports.k0_labels import k0_labels
    from dsest.reports.style import ci_label
    from dsest.stats.compare import delay_tests, method_tests
    from dsest.stats.summary import condition_summary

    config, sampled, source_name = job.config, job.sampled, job.name
    notes = captions.data_notes(frame)
    # Trials whose stiffness varies are named by their k0 schedule (the samples' column, or
    # the tracks'), and a note says what their APE is scored against.
    k0 = k0_labels(frame, None if job.tracked is None else _schedules(job.tracked.frame))
    if k0:
        notes.append(str(k0.note()))
    summary = condition_summary(frame)
    meth = method_tests(frame, config.test, alpha=config.alpha)
    meth.table = tables.with_direction(meth.table)
    dels = delay_tests(frame, alpha=config.alpha)
    claim_list = claims_mod.evaluate(frame, meth.table, dels.table, config.alpha)
    if sampled is not None:
        notes += sampled.notes
        if density is not None:
            notes += density.notes(sampled.origin.name)
    else:
        skipped.append("Regression figure skipped: it needs the trials' samples "
                       "(dsest report RESULTS --samples TRIALS -o DIR).")
    notes += [k0.relabel(n) for n in meth.notes + dels.notes]
    if tracked is not None:
        notes += tracked.notes
    vec = config.vector
    share = not config.free_y
    files: list[str] = []
    figures: list[html.FigureBlock] = []

    def figure(stem: str, title: str, caption: str) -> None:
        names = [f"{stem}.png", f"{stem}.{vec}"]
        files.extend(names)
        figures.append(html.FigureBlock(title=title, caption=caption,
                                        png=(folder / names[0]).read_bytes(), files=names,
                                        css_px_per_in=CSS_PX_PER_IN, dpi=config.dpi))

    marks: list[tuple] = []
    if frame["ape_pct"].is_not_null().any():
        marks = ape_boxplot(frame, meth.table, folder / f"{BOXPLOT}.png",
                            folder / f"{BOXPLOT}.{vec}", config.alpha, config.dpi,
                            test_name=config.test, p_adjust=config.p_adjust,
                            share_y=share, k0_labels=k0).stars
        figure(BOXPLOT, "APE per trial",
               captions.boxplot_caption(config.test, config.alpha, config.p_adjust, bool(k0)))
        signed_error_boxplot(frame, folder / f"{SIGNED}.png", folder / f"{SIGNED}.{vec}",
                             config.dpi, share_y=share, k0_labels=k0)
        figure(SIGNED, "Signed error per trial", captions.signed_caption(bool(k0)))
    else:
        skipped.append("APE and signed-error figures skipped: no trial has an APE (no "
                       "reference stiffness).")
    ci_text = ci_label(frame["ci_level"].to_list() if "ci_level" in frame.columns else [])
    if density is not None:
        regression_figure(density.sorted_panels(), folder / f"{REGRESSION}.png",
                          folder / f"{REGRESSION}.{vec}", config.dpi, density.mode, ci_text,
                          k0_labels=k0)
        figure(REGRESSION, "Force–displacement regression",
               captions.regression_caption(density.mode, density.has_intervals, ci_text))
    sections = []
    if tracked is not None:
        sections.append(_write_tracking(tracked, folder, config, files, skipped))

    trial_frame = _trial_table(frame)
    tables.write_csv(summary, folder / SUMMARY_CSV)
    tables.write_csv(meth.table, folder / METHODS_CSV)
    tables.write_csv(dels.table, folder / DELAYS_CSV)
    tables.write_csv(_trials_csv(frame, job.keys, trial_frame), folder / TRIALS_CSV)
    files += [SUMMARY_CSV, METHODS_CSV, DELAYS_CSV, TRIALS_CSV]
    context = captions.context(frame, source_name if label is None else
                               f"{source_name}, the group {label}", config.test, config.alpha,
                               tables.condition_count_text(summary, k0), observer)
    pooled = _pooled(frame, job)
    if pooled:
        context += " " + pooled
    t_head, t_rows = tables.trial_rows(trial_frame, ci_text, k0)
    flagged = tables.flagged_rows(trial_frame, k0)
    md = tables.summary_markdown(summary, meth, dels, claim_list, notes, config.alpha, context,
                                 tracking=None if tracked is None else
                                 (tracked.summary, captions.tracking_context(
                                     tracked.frame, tracked.metrics, tracked.origin.name)),
                                 flagged=flagged, k0=k0)
    (folder / SUMMARY_MD).write_text(md, encoding="utf-8")
    files.append(SUMMARY_MD)
    blocks = _table_blocks(summary, meth, dels, config, k0)
    blocks.append(html.TableBlock(
        "Per trial", f"{len(t_rows)} trials: the estimate of each method (with its "
        f"{ci_text or 'confidence'} interval when the results have one), the reference, the "
        "APE and the signed error in "
        "%, and the estimator's flags when the results have them.", t_head, t_rows, TRIALS_CSV,
        collapsed=True, anchor="per-trial"))
    return _Standard(observer, files, claim_list, figures, blocks, sections, notes, context,
                     frame["trial_id"].n_unique(), flagged, marks, label)


def _table_blocks(summary: pl.DataFrame, meth: Any, dels: Any, config: ReportConfig,
                  k0: K0Labels | None = None) -> list[Any]:
    from dsest.reports import html, tables

    k0 = k0 or K0Labels()
    head, rows = tables.summary_rows(summary, k0)
    return [
        html.TableBlock("Error by condition", "Median [q1, q3] (n trials) of the APE and the "
                        "median signed error in percent, and the mean reference stiffness.",
                        head, rows, SUMMARY_CSV, anchor="summary"),
        html.TableBlock("Estimators compared within each condition",
                        tables.test_description(meth.test) + f"Bold: p < {config.alpha:g}. Holm: "
                        f"over the {meth.tested} tests of this table. Negative r: a has the "
                        "lower APE; direction: a is better (lower median APE) or worse than b.",
                        *tables.method_rows(meth, config.alpha, k0), METHODS_CSV,
                        anchor="methods"),
        html.TableBlock("Delays compared within each axis × K0 × method",
                        f"Wilcoxon rank-sum test, two-sided. Bold: p < {config.alpha:g}. Holm: "
                        f"over the {dels.tested} tests of this table. Negative r: the shorter "
                        "delay has the lower APE.", *tables.delay_rows(dels, config.alpha, k0),
                        DELAYS_CSV, anchor="delays"),
    ]


def _write_tracking(tracked: _Tracks, folder: Path, config: ReportConfig, written: list[str],
                    skipped: list[str]) -> Any:
    """Write tracking.png/.vec and tracking_metrics.csv into ``folder``; the HTML section."""
    from dsest.reports import captions, html, tables
    from dsest.reports.figures_tracking import tracking_figure

    vec = config.vector
    figures = []
    if tracked.frame["k_hat"].is_not_null().any():
        out = tracking_figure(tracked.frame, folder / TRACKING, vector=vec, dpi=config.dpi,
                              schedule_labels=tracked.labels)
        names = [p.name for p in out]
        written += names
        figures.append(html.FigureBlock(title="Stiffness tracks",
                                        caption=captions.tracking_caption(tracked.frame),
                                        png=out[0].read_bytes(), files=names,
                                        css_px_per_in=CSS_PX_PER_IN, dpi=config.dpi))
    else:
        skipped.append("Tracking figure skipped: the tracks hold no estimate (k_hat is null "
                       "everywhere; was the robot moving?).")
    tables.write_csv(tracked.metrics, folder / TRACKING_CSV)
    written.append(TRACKING_CSV)
    head, rows = tables.tracking_summary_rows(tracked.summary)
    t_head, t_rows = tables.tracking_metric_rows(tracked.metrics)
    return html.SectionBlock(
        title="Tracking", anchor="tracking",
        paragraphs=[captions.tracking_context(tracked.frame, tracked.metrics,
                                              tracked.origin.name)],
        figures=figures,
        tables=[
            html.TableBlock("Tracking metrics by condition",
                            "Medians over the trials of each condition and method; settled: "
                            "trials that settled after every change of k0, of those with a "
                            "change.", head, rows, None),
            html.TableBlock("Tracking metrics per trial", f"{len(t_rows)} trial × method rows, "
                            "as in the CSV (rounded).", t_head, t_rows, TRACKING_CSV,
                            collapsed=True),
        ],
        extra_html=html.file_provenance_html("Tracks", tracked.origin.name,
                                             tracked.origin.provenance))


def _network_grid(frame: pl.DataFrame, folder: Path, config: ReportConfig,
                  written: list[str]) -> Any:
    """network_grid.csv/.md/.png(+vector) when the trials carry a network cell; its section."""
    from dsest.reports import captions, html, tables
    from dsest.reports import network_grid as grid_mod

    if not {"observer", "jitter_sd_s", "loss_rate"} <= set(frame.columns):
        return None
    if frame["jitter_sd_s"].is_null().all():
        return None
    rows = grid_mod.grid_rows(frame.to_dicts(), {
        r["trial_id"]: r for r in frame.select("trial_id", "observer", "jitter_sd_s",
                                                "loss_rate").unique("trial_id").to_dicts()
        if r["jitter_sd_s"] is not None})
    if not rows:
        return None
    tables.write_csv(pl.DataFrame(rows, schema=grid_mod.COLUMN_TYPES, orient="row"),
                     folder / GRID_CSV)
    (folder / GRID_MD).write_text(grid_mod.markdown(rows) + "\n", encoding="utf-8")
    vec = config.vector
    grid_mod.figure(rows, folder / f"{GRID}.png", folder / f"{GRID}.{vec}", config.dpi,
                    share_y=not config.free_y)
    names = [GRID_CSV, GRID_MD, f"{GRID}.png", f"{GRID}.{vec}"]
    written += names
    observers = sorted({r["observer"] for r in rows})
    head, body = grid_mod.headline_table(rows)
    return html.SectionBlock(
        title="Network grid", anchor="network-grid",
        paragraphs=[grid_mod.INTRO],
        figures=[html.FigureBlock(title="Median APE across delay × jitter × loss",
                                  caption=captions.network_grid_caption(observers),
                                  png=(folder / f"{GRID}.png").read_bytes(),
                                  files=[f"{GRID}.png", f"{GRID}.{vec}"],
                                  css_px_per_in=CSS_PX_PER_IN, dpi=config.dpi)],
        tables=[html.TableBlock(grid_mod.HEADLINE_TITLE.format(
            delay=grid_mod.HEADLINE_DELAY_S * 1e3), grid_mod.HEADLINE_INTRO, head, body,
            GRID_CSV)] if body else [],
        extra_html=(f'<p>Every cell, per axis × K0: <a href="{GRID_MD}">{GRID_MD}</a>, '
                    f'<a href="{GRID_CSV}">{GRID_CSV}</a>.</p>'))


def _paired_within_partitions(index: pl.DataFrame, vel: _Velocity) -> pl.DataFrame:
    """The velocity index with ``repeat`` made unique per partition, for the separation:
    it pairs the two limbs' trials by repeat, and repeat 0 of one session is not repeat 0
    of another (the CSV keeps the repeats as the trials have them)."""
    part = {t: str(v.get("partition") or "") for t, v in vel.trials.items()}
    if index.height == 0 or not any(part.values()):
        return index
    keyed = index.with_columns(pl.col("trial_id").replace_strict(
        part, default="", return_dtype=pl.String).alias("_partition"))
    return keyed.with_columns(pl.struct("_partition", "repeat").rank("dense").cast(
        index.schema["repeat"]).alias("repeat")).drop("_partition")


def _velocity_section(vel: _Velocity, folder: Path, config: ReportConfig,
                      written: list[str]) -> Any:
    """The velocity section of limb trials: velocity_index.csv, velocity_bins.csv,
    velocity_bins_summary.csv, velocity_separation.csv, the two figures (PNG + vector), its
    part of summary.md (appended) and its HTML section."""
    from dsest.reports import figures_velocity as fv
    from dsest.reports import html, tables
    from dsest.reports import velocity_claims as vc

    index = vc.trial_frame(vel.index, vel.trials, vc.INDEX_TYPES)
    bins = vc.trial_frame(vel.bins, vel.trials, vc.BIN_TYPES)
    summary = fv.bins_summary(bins)
    sep = vc.separation(_paired_within_partitions(index, vel))
    claim_list = vc.claims(sep)
    for frame, name in ((index, VDI_CSV), (bins, BINS_CSV), (summary, BINS_SUMMARY_CSV),
                        (sep, SEPARATION_CSV)):
        tables.write_csv(frame, folder / name)
        written.append(name)
    vec = config.vector
    figures = []
    notes = list(vel.spec.notes)
    if sep.height == 0:
        notes.append(f"The separation needs trials of both the {vc.REFLEX_ON!r} and the "
                     f"{vc.REFLEX_OFF!r} limb with the same repeats; these trials have "
                     f"{', '.join(sorted({str(t.get('limb')) for t in vel.trials.values()}))}.")
    if vel.no_robot:
        notes.append(f"No robot dynamics for axis {', '.join(sorted(vel.no_robot))} in the "
                     "results' estimate: its trials' velocity measures are without them.")
    for stem, draw, data, title, caption in (
            (RESISTANCE, fv.resistance_figure, summary, "Resistance against stretch velocity",
             fv.resistance_caption()),
            (VDI_FIGURE, fv.index_figure, index, "Velocity-dependence index per trial",
             fv.index_caption(vel.spec.ci_level))):
        if data.height == 0 or (stem == VDI_FIGURE and index["vdi"].is_null().all()):
            notes.append(f"{title}: no trial has an estimate to draw.")
            continue
        draw(data, folder / f"{stem}.png", folder / f"{stem}.{vec}", config.dpi)
        names = [f"{stem}.png", f"{stem}.{vec}"]
        written.extend(names)
        figures.append(html.FigureBlock(title=title, caption=caption,
                                        png=(folder / names[0]).read_bytes(), files=names,
                                        css_px_per_in=CSS_PX_PER_IN, dpi=config.dpi))
    intro = vc.intro(vel.trials, vel.spec.robot is not None, vel.spec.window_s)
    c_head, c_rows = vc.claim_rows(claim_list)
    s_head, s_rows = vc.separation_rows(sep)
    claims_intro = vc.CLAIMS_INTRO.format(pct=vc.HOLDS_FRACTION * 100, profile=vc.CLAIM_PROFILE)
    sep_intro = vc.SEPARATION_INTRO.format(pct=vc.HOLDS_FRACTION * 100)
    md = ["", "## Limb trials: velocity dependence", "", intro, "", claims_intro, "",
          tables.md_table(c_head, c_rows), "", "### Separation per delay × profile × method",
          "", sep_intro, "", tables.md_table(s_head, s_rows), ""]
    for b in figures:
        md += [f"### {b.title}", "", f"![{b.title}]({b.files[0]})", "", b.caption, ""]
    if notes:
        md += [*[f"- {n}" for n in notes], ""]
    md += [f"Files: `{VDI_CSV}`, `{BINS_CSV}`, `{BINS_SUMMARY_CSV}`, `{SEPARATION_CSV}`"
           + "".join(f", `{f}`" for b in figures for f in b.files) + ".", ""]
    with open(folder / SUMMARY_MD, "a", encoding="utf-8") as out:
        out.write("\n".join(md))
    links = ", ".join(f'<a href="{n}">{n}</a>' for n in (VDI_CSV, BINS_CSV, BINS_SUMMARY_CSV))
    return html.SectionBlock(
        title="Limb trials: velocity dependence", anchor="velocity",
        paragraphs=[intro, *notes], figures=figures,
        tables=[html.TableBlock("Velocity dependence: what holds", claims_intro, c_head,
                                c_rows, None),
                html.TableBlock("Separation per delay × profile × method", sep_intro, s_head,
                                s_rows, SEPARATION_CSV, collapsed=len(s_rows) > 12)],
        extra_html=f"<p>Per trial: {links}.</p>")


def _page(std: _Standard, config: ReportConfig, files_prov: list[tuple[str, str, Any]],
          step: Mapping[str, Any], grid: Any = None, skipped: list[str] | None = None,
          up: str | None = None) -> str:
    from dsest.reports import html

    title = "dsest report" + (f" — {std.label}" if std.label else "") + (
        f" — {std.observer} observer" if std.observer else "")
    sections = list(std.sections)
    if grid is not None:
        sections.insert(0, grid)
    return html.render(
        title=title, context=std.context, claims=std.claims, figures=std.figures,
        skipped_figures=skipped or [], tables=std.tables, notes=std.notes,
        provenance=html.provenance_html(files_prov, step), version=__version__,
        sections=sections, flagged=std.flagged, up=up)


def _overview_page(frame: pl.DataFrame, per: list[_Standard], paired: Any,
                   config: ReportConfig, source_name: str,
                   files_prov: list[tuple[str, str, Any]], step: Mapping[str, Any], grid: Any,
                   tracking: Any, skipped: list[str], pooled: str | None = None,
                   label: str | None = None, up: str | None = None) -> tuple[str, str]:
    """The overview page of a report per observer, and its summary.md."""
    from dsest.reports import html, observers, tables

    n = frame["trial_id"].n_unique()
    if label is not None:
        source_name = f"{source_name}, the group {label}"
    context = (f"Results: {source_name}, {n} trial rows = {len(per)} observers × the same "
               f"simulated trials ({', '.join(f'{s.observer}: {s.n_trials}' for s in per)}). "
               "Each observer gets its own standard report (statistics with n = the trials of "
               "that observer; a trial is never counted twice); the observers are compared "
               "with the Wilcoxon signed-rank test paired by simulated trial.")
    if pooled:
        context += " " + pooled
    sections = []
    if grid is not None:
        sections.append(grid)
    head, rows = observers.observer_rows(paired.table, config.alpha)
    sections.append(html.SectionBlock(
        title="Observers compared", anchor="observers",
        paragraphs=[observers.DESCRIPTION.format(alpha=config.alpha)],
        tables=[html.TableBlock("Observers compared within each condition and method",
                                f"{paired.tested} paired tests; Holm over them.", head, rows,
                                OBSERVERS_CSV)]))
    claims_head, claims_rows = observers.claims_by_observer(per)
    figs = []
    for s in per:
        for f in s.figures[:1]:
            figs.append(html.FigureBlock(title=f"{f.title} — {s.observer} observer",
                                         caption=f.caption, png=f.png,
                                         files=[f"{OBSERVER_DIR}{s.observer}/{x}"
                                                for x in f.files],
                                         css_px_per_in=f.css_px_per_in, dpi=f.dpi))
    links = "".join(f'<li><a href="{OBSERVER_DIR}{s.observer}/{INDEX_HTML}">{s.observer} '
                    f"observer</a>: {s.n_trials} trials</li>" for s in per)
    sections.append(html.SectionBlock(
        title="Per observer", anchor="per-observer",
        paragraphs=["The full standard report of each observer (figures, tables, claims, per-"
                    "trial table) is in its own folder:"],
        tables=[html.TableBlock("Claims of the paper per observer", "The verdict of each claim "
                                "in each observer's report.", claims_head, claims_rows, None)],
        figures=figs, extra_html=f"<ul>{links}</ul>", first_html=True))
    if tracking is not None:
        sections.append(tracking)
    notes = [f"{s.observer}: {x}" for s in per for x in s.notes] + paired.notes
    title = "dsest report — " + (f"{label} — " if label else "") + "observers"
    page = html.render(
        title=title, context=context, claims=[], figures=[],
        skipped_figures=skipped, tables=[], notes=notes,
        provenance=html.provenance_html(files_prov, step), version=__version__,
        sections=sections, flagged=[r for s in per for r in s.flagged], up=up)
    md = [f"# {title}", "", context, "",
          "Each observer's full report: "
          + ", ".join(f"`{OBSERVER_DIR}{s.observer}/summary.md`" for s in per) + ".", "",
          "## Claims of the paper per observer", "", tables.md_table(claims_head, claims_rows),
          "", "## Observers compared", "", observers.DESCRIPTION.format(alpha=config.alpha), "",
          tables.md_table(head, rows), ""]
    if grid is not None:
        md += ["## Network grid", "", f"See `{GRID_MD}` (every cell) and `{GRID}.png`.", ""]
    if notes:
        md += ["## Notes", "", *[f"- {n}" for n in notes], ""]
    return page, "\n".join(md)



#: At most this many groups show their first figure on the top page (the others: a link).
MAX_GROUP_FIGURES = 12


def _groups_page(frame: pl.DataFrame, by: Sequence[str], groups: Sequence[Any],
                 nodes: Sequence[_Node], table: pl.DataFrame, job: _Job, tracking: Any,
                 skipped: list[str], figure: Any = None) -> tuple[str, str]:
    """The top page of a report split by partition keys, and its summary.md: the groups
    compared (median APE side by side, rank tests), their claims, links to their reports."""
    from dsest.reports import captions, html, tables
    from dsest.reports import groups as groups_mod

    config = job.config
    n = frame["trial_id"].n_unique()
    per = ", ".join(f"{g.label}: {node.n_trials}" for g, node in zip(groups, nodes,
                                                                        strict=True))
    context = (f"Results: {job.name}, {n} trials in {len(groups)} groups by "
               f"{', '.join(by)} ({per}). Each group gets its own report, of its results alone "
               "(statistics with n = the trials of that group), in its folder; here the groups "
               "are compared.")
    pooled = captions.pooled_text(frame, job.keys)
    if pooled:
        context += " " + pooled
    description = groups_mod.DESCRIPTION.format(min_n=groups_mod.MIN_N,
                                                tested=groups_mod.tested(table),
                                                alpha=config.alpha)
    head, rows = groups_mod.comparison_rows(table, groups, config.alpha)
    sections = [html.SectionBlock(
        title="Groups compared", anchor="groups", paragraphs=[description],
        figures=[figure] if figure is not None else [],
        tables=[html.TableBlock(f"Median APE per group ({', '.join(by)})",
                                f"{len(rows)} condition × method rows; {GROUPS_CSV} has the "
                                "same numbers unrounded.", head, rows, GROUPS_CSV)])]
    standard = [node.std for node in nodes if node.std is not None]
    claims_head: list[str] = []
    claims_rows: list[list[str]] = []
    if len(standard) == len(nodes):
        claims_head, claims_rows = groups_mod.claims_by_group(
            [g.label for g in groups], [s.claims for s in standard])
    figs = []
    for g, node in zip(groups[:MAX_GROUP_FIGURES], nodes[:MAX_GROUP_FIGURES], strict=False):
        if node.std is None:
            continue
        for f in node.std.figures[:1]:
            figs.append(html.FigureBlock(title=f"{f.title} — {g.label}", caption=f.caption,
                                         png=f.png, files=[f"{g.path}/{x}" for x in f.files],
                                         css_px_per_in=f.css_px_per_in, dpi=f.dpi))
    links = "".join(f'<li><a href="{_escape(g.path)}/{INDEX_HTML}">{_escape(g.label)}'
                    f"</a>: {node.n_trials} trials</li>" for g, node in zip(groups, nodes,
                                                                           strict=True))
    more = (f" The first figure of the first {MAX_GROUP_FIGURES} groups is shown here."
            if len(groups) > MAX_GROUP_FIGURES else "")
    sections.append(html.SectionBlock(
        title="Per group", anchor="per-group",
        paragraphs=["The full report of each group (figures, tables, claims, per-trial "
                    "table) is in its own folder:" + more],
        tables=[html.TableBlock("Claims of the paper per group", "The verdict of each claim "
                                "in each group's report.", claims_head, claims_rows, None)]
        if claims_rows else [],
        figures=figs, extra_html=f"<ul>{links}</ul>", first_html=True))
    if tracking is not None:
        sections.append(tracking)
    notes = [f"{node.label}: {x}" for node in nodes for x in node.notes]
    title = f"dsest report — by {', '.join(by)}"
    page = html.render(
        title=title, context=context, claims=[], figures=[], skipped_figures=skipped,
        tables=[], notes=notes, provenance=html.provenance_html(job.files_prov, job.step),
        version=__version__, sections=sections,
        flagged=[r for node in nodes for r in node.flagged])
    md = [f"# {title}", "", context, "",
          "Each group's full report: "
          + ", ".join(f"`{g.path}/summary.md`" for g in groups) + ".", "",
          "## Groups compared", "", description, "", tables.md_table(head, rows), ""]
    if figure is not None:
        md += [f"![{figure.title}]({figure.files[0]})", "", figure.caption, ""]
    if claims_rows:
        md += ["## Claims of the paper per group", "", tables.md_table(claims_head, claims_rows),
               ""]
    if notes:
        md += ["## Notes", "", *[f"- {x}" for x in notes], ""]
    return page, "\n".join(md)
