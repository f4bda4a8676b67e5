"""The tracks of ``dsest report`` (``--tracks``, the output of ``dsest track``): a tracks
file or the files of a tracks dataset, matched to the results as the samples are
(:func:`dsest.jobs.report_data.sample_files`), checked, and their tracking metrics.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import IO, Any

import polars as pl

from dsest.dataset import is_dataset
from dsest.estimators.tracks_schema import ESTIMATORS
from dsest.jobs import report_data
from dsest.jobs.report_data import Origin, ResultsInput
from dsest.reports.captions import tracking_notes
from dsest.reports.figures_tracking import tracking_metrics_table, tracking_summary
from dsest.reports.input_checks import (
    TRACKS_OPTIONAL,
    TRACKS_REQUIRED,
    check_tracks,
    check_tracks_columns,
)
from dsest.reports.k0_labels import schedule_label

__all__ = ["Tracks", "read_tracks", "schedules"]


@dataclass
class Tracks:
    """The checked tracks (one row per trial x method x time), their tracking metrics per
    trial x method and the metrics' summary per condition, the notes, where they came from
    and the people's label of each k0 schedule."""

    frame: pl.DataFrame
    metrics: pl.DataFrame
    summary: pl.DataFrame
    notes: list[str]
    origin: Origin
    labels: dict[str, str]  # k0 schedule -> label for people


def read_tracks(
    path: str | Path,
    results: pl.DataFrame | ResultsInput,
    stdin: IO[bytes] | None = None,
    names: Mapping[str, str] | None = None,
) -> Tracks:
    """Read and check a tracks file (output of ``dsest track``), or the files of a tracks
    dataset (``dsest track STUDY/``, matched to the results as samples are, see
    :func:`dsest.jobs.report_samples.read_samples`), and compute the metrics.

    Raises :class:`InputError` (file, trial, column named) for a results or trials
    file given as tracks or a bad tracks table (see
    :func:`dsest.reports.input_checks.check_tracks`).
    """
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
    labels = (
        {s: schedule_label(s) for s in frame["k0_schedule"].drop_nulls().unique()}
        if "k0_schedule" in frame.columns
        else {}
    )
    metrics = tracking_metrics_table(frame, schedule_labels=labels)
    notes += tracking_notes(metrics, shown)
    origin = Origin(shown, first_prov, records, len(files))
    return Tracks(frame, metrics, tracking_summary(metrics), notes, origin, labels)


def schedules(tracks: pl.DataFrame) -> dict[str, str | None]:
    """trial id -> k0 schedule of a tracks frame (for the names of the trials whose
    stiffness varies, :func:`dsest.reports.k0_labels.k0_labels`)."""
    if "k0_schedule" not in tracks.columns:
        return {}
    per = tracks.select("trial_id", "k0_schedule").unique("trial_id", keep="first")
    return dict(zip(per["trial_id"].to_list(), per["k0_schedule"].to_list(), strict=True))
