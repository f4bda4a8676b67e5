"""A sweep's figures: the APE per method against each swept parameter (docs/sweeps.md).

One figure per swept key, ``ape_<key>.png``: for each method (the report's colours), the
median over the configurations at each level of the configurations' median APE, with the
band (or bar) from their first to their third quartile (the levels of
:func:`dsest.stats.sweep_summary.level_bins`). A numeric key is drawn on its own scale as
lines (a sampled key also shows every configuration as a dot), a text key (a named
linked group's labels) as points at evenly spaced positions, the methods side by side.

Failed configurations are drawn, never left out silently: each one is an ``x`` on the
axis at its level (its value, for a sampled key), one legend entry per reason (``failed
(unstable)``); a level where every configuration failed has no point and breaks the
line, and every level where some failed says how many ran (``1/2`` above it). With
failures the legend stands beside the axes.
"""

from __future__ import annotations

import itertools
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np
import polars as pl

from dsest.reports import style
from dsest.stats.sweep_summary import MAX_LEVELS, is_numeric, marginal_summary

__all__ = ["FAILED_COLOURS", "FIGURE_GLOB", "figure_name", "sweep_figure"]

#: The file names of :func:`figure_name`, as a glob (the figures a sweep folder may hold).
FIGURE_GLOB = "ape_*.png"
#: Colours of the failed configurations' markers, one per reason (in order of the reasons).
FAILED_COLOURS = ("#8B0000", "#4D4D4D", "#000000", "#7F3F00")


def figure_name(key: str) -> str:
    """The file name of a swept key's figure: ``ape_<key>.png`` (``/`` replaced)."""
    return f"ape_{key.replace('/', '_')}.png"


def sweep_figure(
    rows: pl.DataFrame, key: str, methods: Sequence[str], png: str | Path, dpi: int = 200
) -> None:
    """Draw the APE per method against the swept ``key`` into ``png`` (PNG at ``dpi``).

    ``rows``: a sweep's results rows (one per configuration x condition x method;
    ``ape_median`` in %, a column named ``key``); a failed configuration's rows have a
    ``reason`` and no APE (they are drawn as failures, see the module's doc).
    """
    summary = marginal_summary(rows, [key]) if rows.height else None
    numeric = rows.height > 0 and is_numeric(rows[key])
    many = numeric and rows[key].n_unique() > MAX_LEVELS
    longest = 0 if numeric or summary is None else max(len(v) for v in summary["level"])
    tilted = longest > 6
    bottom = 0.45 + (0.036 * longest if tilted else 0.0)  # inches: room for tilted labels
    failures = "reason" in rows.columns and rows["reason"].is_not_null().any()
    side = 1.45 if failures else 0.0  # inches: the legend beside the axes, clear of the data
    with style.rc_context():
        levels = summary["level"].n_unique() if tilted and summary is not None else 0
        fig = style.grid_figure(
            max(3.4, 0.35 * levels) + side,
            1.95 + bottom,
            style.Margins(left=0.5, right=0.1 + side, bottom=bottom, top=0.2),
        )
        ax = fig.add_subplot(1, 1, 1)
        labels: list[str] = []
        for i, method in enumerate(methods):
            part = summary.filter(pl.col("method") == method) if summary is not None else None
            if part is None or part.height == 0:
                continue
            if numeric:
                x = ((part["level_low"] + part["level_high"]) / 2).to_numpy()
            else:  # unordered levels: points with their quartiles, methods side by side
                labels = part["level"].to_list()
                x = np.arange(part.height, dtype=float) + 0.18 * (i - (len(methods) - 1) / 2)
                median = part["ape_median"].to_numpy()
                ax.errorbar(
                    x,
                    median,
                    yerr=[median - part["ape_q1"].to_numpy(), part["ape_q3"].to_numpy() - median],
                    fmt="o",
                    color=style.shade(method, 0.2),
                    ecolor=style.colour(method),
                    markersize=3.0,
                    capsize=0,
                    label=style.label(method),
                )
                continue
            colour = style.colour(method)
            if many:
                dots = rows.filter(pl.col("method") == method)
                ax.plot(
                    dots[key].to_numpy(),
                    dots["ape_median"].to_numpy(),
                    ".",
                    color=colour,
                    alpha=0.25,
                    markersize=2.0,
                    zorder=1,
                )
            ax.fill_between(
                x,
                part["ape_q1"].to_numpy(),
                part["ape_q3"].to_numpy(),
                color=colour,
                alpha=0.2,
                linewidth=0,
                zorder=2,
            )
            ax.plot(
                x,
                part["ape_median"].to_numpy(),
                "o-",
                color=style.shade(method, 0.2),
                markersize=3.0,
                label=style.label(method),
                zorder=3,
            )
        if not numeric and labels:
            ax.set_xticks(
                np.arange(len(labels)),
                labels,
                rotation=40 if tilted else 0,
                ha="right" if tilted else "center",
                rotation_mode="anchor",
            )
        ax.set_ylim(bottom=0)
        if summary is not None:
            _draw_failures(ax, rows, summary, key, numeric, labels)
        ax.set_xlabel(key)
        ax.set_ylabel("median APE (%)")
        if summary is None:
            ax.set_title("no configuration ran")
        elif failures:
            if not summary["rows"].sum():
                ax.set_title("every configuration failed")
            handles, names = ax.get_legend_handles_labels()
            shown = {style.label(m) for m in methods}  # the methods first, then the failures
            order = sorted(range(len(names)), key=lambda i: names[i] not in shown)
            ax.legend(
                [handles[i] for i in order],
                [names[i] for i in order],
                frameon=False,
                loc="upper left",
                bbox_to_anchor=(1.02, 1.0),
                borderaxespad=0.0,
            )
        else:
            ax.legend(frameon=False, loc="best")
        style.save(fig, Path(png), None, dpi)


def _draw_failures(
    ax: Any,
    rows: pl.DataFrame,
    summary: pl.DataFrame,
    key: str,
    numeric: bool,
    labels: Sequence[str],
) -> None:
    """Mark the failed configurations of ``rows`` (those with a ``reason``): an ``x`` on the
    axis at each one's level (a numeric key: its value), a legend entry per reason, and
    ``ran/all`` above every level where some (not all) failed."""
    if "reason" not in rows.columns or "failed" not in summary.columns:
        return
    failed = rows.filter(pl.col("reason").is_not_null()).unique(
        subset=["config"], maintain_order=True
    )
    if failed.height == 0:
        return
    position = {level: float(i) for i, level in enumerate(labels)}
    for colour, ((reason,), part) in zip(
        itertools.cycle(FAILED_COLOURS), failed.group_by("reason", maintain_order=True)
    ):
        if numeric:
            x = part[key].cast(pl.Float64).to_numpy()
        else:
            x = np.array([position.get(str(v), np.nan) for v in part[key].cast(pl.String)])
        ax.plot(
            x,
            np.zeros(len(x)),
            "x",
            color=colour,
            markersize=5.0,
            markeredgewidth=1.2,
            clip_on=False,
            zorder=5,
            label=f"failed ({reason})",
        )
    levels = (
        summary.group_by("level", maintain_order=True)
        .agg(
            pl.col("level_low").first(),
            pl.col("level_high").first(),
            pl.col("configurations").max(),
            pl.col("failed").max(),
        )
        .filter((pl.col("failed") > 0) & (pl.col("failed") < pl.col("configurations")))
    )
    if levels.height:  # a level where all failed has its x marks and no point to qualify
        first = levels.row(0, named=True)
        ax.plot(
            [],
            [],
            " ",
            label=f"{first['configurations'] - first['failed']}/"
            f"{first['configurations']} above a level:\nconfigurations "
            "that ran",
        )
    for r in levels.iter_rows(named=True):
        at = (
            (r["level_low"] + r["level_high"]) / 2
            if numeric
            else position.get(str(r["level"]), np.nan)
        )
        ax.annotate(
            f"{r['configurations'] - r['failed']}/{r['configurations']}",
            (at, 1.0),
            xycoords=("data", "axes fraction"),
            xytext=(0, 1.5),
            textcoords="offset points",
            ha="center",
            va="bottom",
            fontsize=5.5,
            color=FAILED_COLOURS[0],
        )
