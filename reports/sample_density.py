"""The regression figure's data: the force–displacement density of every condition.

:class:`SampleDensity` is built from the checked results (which trials exist,
their conditions and estimates) and is fed one trial's signals at a time by the
job that reads the trials file; it never opens a file. Each condition
(axis x K0 x delay) becomes a :class:`~dsest.reports.figures_regression.Panel`:
a 2-D histogram of the samples plus the per-trial estimates (N/m) by method.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any

import numpy as np
import polars as pl

from dsest.errors import InputError
from dsest.estimators.methods import METHODS
from dsest.reports.figures_regression import (
    EXPERT,
    NOVICE,
    X_LIMIT_M,
    DensityGrid,
    Panel,
    force_limit,
)
from dsest.stats.summary import CONDITION

__all__ = ["MAX_SHAPE", "SIGNALS", "Condition", "SampleDensity", "grid_window", "mode_for"]

#: The signals drawn, per mode: (displacement source, force source).
SIGNALS = {NOVICE: ("x2", "f2"), EXPERT: ("x2_hat", "f1")}

Condition = tuple[str, float | None, float]


def _is(col: str, value: Any) -> pl.Expr:
    return pl.col(col).is_null() if value is None else pl.col(col) == value


#: The largest grid of a panel (columns, rows): a unit slip (43 m of displacement) gets a
#: coarse grid, not a huge one.
MAX_SHAPE = (2400, 1000)


def grid_window(results: pl.DataFrame) -> tuple[float, tuple[int, int]]:
    """The half-width (m) of every panel's displacement window and the grid's (nx, ny): the
    window holds every trial's peak-to-peak displacement (``disp_range_m``, +10 %; at least
    ±X_LIMIT_M), and the grid is fine enough that the half of it a symmetric movement
    fills has about 240 x 200 cells, as the fixed ±X_LIMIT_M window had."""
    ranges = (
        results["disp_range_m"].drop_nulls().to_numpy()
        if "disp_range_m" in results.columns
        else np.array([])
    )
    ranges = ranges[np.isfinite(ranges) & (ranges > 0)]
    if ranges.size == 0:
        return X_LIMIT_M, (240, 200)
    widest = float(ranges.max())
    window = max(X_LIMIT_M, 1.1 * widest)
    scale = max(1.0, window / max(0.5 * widest, 1e-12) if window > X_LIMIT_M else 1.0)
    nx, ny = min(MAX_SHAPE[0], math.ceil(240 * scale)), min(MAX_SHAPE[1], math.ceil(200 * scale))
    return window, (nx, ny)


def mode_for(columns: set[str]) -> str:
    """``novice`` when the trials have the novice's sensors (x2, f2), else ``expert``."""
    return NOVICE if {"x2", "f2"} <= columns else EXPERT


class SampleDensity:
    """Accumulates the samples of the results' trials per condition.

    ``results``: the checked results (one row per trial x method, k in N/m);
    ``mode``: :data:`NOVICE` (−f2 against x2 − x2(0)) or :data:`EXPERT` (f1
    against x̂2 − x̂2(0)). The force window of each axis x K0 row is set by
    the steepest estimate of the row over the displacement window, which is wide enough
    for every trial's peak-to-peak displacement (``disp_range_m``; at least ±X_LIMIT_M):
    the figure then shows the part that holds samples (:func:`~dsest.reports.
    figures_regression.display_limit`).
    Interval columns (``ci_low``, ``ci_high``) of the results, when present,
    go to each panel's ``intervals``.
    """

    def __init__(self, results: pl.DataFrame, mode: str) -> None:
        self.mode = mode
        self.trials: dict[str, dict[str, Any]] = {
            r["trial_id"]: r
            for r in results.select(*CONDITION, "trial_id").unique("trial_id").iter_rows(named=True)
        }
        self.x_window, self.shape = grid_window(results)
        limits: dict[tuple[str, float | None], float] = {}
        for axis, k0 in results.select("axis", "k0_nominal").unique().rows():
            sub = results.filter(_is("axis", axis) & _is("k0_nominal", k0))
            values = sub["k_hat"].to_list() + sub["k_ref"].to_list()
            if "ci_high" in sub.columns:
                values += sub["ci_high"].to_list() + sub["ci_low"].to_list()
            limits[(axis, k0)] = force_limit(values, self.x_window)
        self.panels: dict[Condition, Panel] = {}
        self._limits = limits
        self.has_intervals = False
        self._set_estimates(results)
        self.unmatched = 0
        self.unrecorded = 0

    def _set_estimates(self, results: pl.DataFrame) -> None:
        has_ci = {"ci_low", "ci_high"} <= set(results.columns)
        self.has_intervals = False
        old = self.panels
        self.panels = {}
        for r in results.select(*CONDITION).unique().iter_rows(named=True):
            cond = (r["axis"], r["k0_nominal"], r["delay_s"])
            ylim = self._limits[(r["axis"], r["k0_nominal"])]
            sub = results.filter(
                _is("axis", r["axis"])
                & _is("delay_s", r["delay_s"])
                & _is("k0_nominal", r["k0_nominal"])
                & pl.col("k_hat").is_not_null()
            )
            present = set(sub["method"].to_list())
            estimates = {
                m: sub.filter(pl.col("method") == m)["k_hat"].to_numpy()
                for m in METHODS
                if m in present
            }
            intervals: dict[str, np.ndarray] = {}
            if has_ci:
                for m in METHODS:
                    part = sub.filter(
                        (pl.col("method") == m)
                        & pl.col("ci_low").is_not_null()
                        & pl.col("ci_high").is_not_null()
                    )
                    if part.height:
                        intervals[m] = part.select("ci_low", "ci_high").to_numpy()
            self.has_intervals |= bool(intervals)
            panel = old.get(cond)
            if panel is None:
                panel = Panel(
                    r["axis"],
                    r["k0_nominal"],
                    r["delay_s"],
                    DensityGrid((-self.x_window, self.x_window), (-ylim, ylim), *self.shape),
                    estimates,
                )
            panel.estimates, panel.intervals = estimates, intervals
            self.panels[cond] = panel

    def restrict(self, results: pl.DataFrame) -> None:
        """Keep only the trials and conditions of ``results`` (a subset of the results the
        density was made from, e.g. one observer); the force windows stay."""
        kept = set(results["trial_id"].to_list())
        self.trials = {t: v for t, v in self.trials.items() if t in kept}
        self._set_estimates(results)

    def condition(self, trial_id: str) -> dict[str, Any] | None:
        """The results' condition of ``trial_id`` (None: the trial is not in the results)."""
        return self.trials.get(trial_id)

    def check_condition(self, trial_id: str, values: Mapping[str, Any], file: str) -> bool:
        """Whether the trial is in the results; raises InputError if its condition differs."""
        info = self.trials.get(trial_id)
        if info is None:
            self.unmatched += 1
            return False
        for col in CONDITION:
            value = values[col]
            value = float(value) if col != "axis" and value is not None else value
            if value != info[col]:
                raise InputError(
                    f"is {value} here but {info[col]} in the results: the samples "
                    "are not the trials these results were estimated from",
                    file=file,
                    trial=trial_id,
                    column=col,
                )
        return True

    def add(self, trial_id: str, a: np.ndarray | None, b: np.ndarray | None) -> None:
        """Add one trial's signals (displacement source, force source; shapes (n,)).

        ``None`` for either: the trial has no recorded signal and is counted as such.
        """
        if a is None or b is None:
            self.unrecorded += 1
            return
        info = self.trials[trial_id]
        panel = self.panels[(info["axis"], info["k0_nominal"], info["delay_s"])]
        # the novice: trial_xy (displacement, restoring force); the expert: (a - a[0], b)
        panel.grid.add(a, b, x_origin=float(a[0]), y_sign=-1.0 if self.mode == NOVICE else 1.0)
        panel.n_trials += 1

    def notes(self, file: str) -> list[str]:
        """What the figure leaves out, for the report's notes; raises InputError if nothing
        of the results is in the samples."""
        signals = SIGNALS[self.mode]
        matched = sum(p.n_trials for p in self.panels.values())
        if matched == 0 and self.unrecorded == 0:
            raise InputError(
                "none of the results' trials is in this file: is it the trials file "
                "the results were estimated from?",
                file=file,
            )
        notes = []
        if self.mode == EXPERT:
            notes.append(
                f"{file} has no novice sensors (x2, f2): the regression figure shows "
                "what the expert sees, f1 against x2_hat - x2_hat(0)"
            )
        missing = len(self.trials) - matched - self.unrecorded
        if self.unmatched:
            notes.append(
                f"{file}: {self.unmatched} trial(s) not in the results were left out of "
                "the regression figure"
            )
        if missing > 0:
            notes.append(
                f"{file}: {missing} trial(s) of the results are not in the samples; "
                "their estimates are drawn but not their samples"
            )
        if self.unrecorded:
            notes.append(
                f"{file}: {self.unrecorded} trial(s) have no recorded "
                f"{' / '.join(signals)}; their samples are not drawn"
            )
        return notes

    def sorted_panels(self) -> list[Panel]:
        """The panels sorted by axis, K0 (null last), delay."""
        return sorted(
            self.panels.values(),
            key=lambda p: (p.axis, p.k0_nominal is None, p.k0_nominal or 0.0, p.delay_s),
        )
