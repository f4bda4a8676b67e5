"""The figure of a report split by partition keys (``--by``): each group's median APE
per condition and method, side by side (``groups.png`` + vector copy).

Panels: rows axis x K0 (named on the left), columns method (x observer, when the trials
have several); in each, the median APE (%) of every group against the delay, one line
per group (the same colour for a group in every panel). It draws
:func:`dsest.reports.groups.comparison` (``groups.csv``); the tests between groups are
in the table, not here.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np
import polars as pl

from dsest.estimators.methods import METHODS
from dsest.reports import style
from dsest.reports.tables import fmt_k0

__all__ = ["MAX_LEGEND", "group_caption", "group_figure"]

#: Above this many groups the legend is left out (the caption says so).
MAX_LEGEND = 10


def _cols(table: pl.DataFrame) -> list[tuple[str, Any]]:
    have = set(table["method"].to_list())
    methods = [m for m in METHODS if m in have]
    if "observer" not in table.columns:
        return [(m, None) for m in methods]
    observers = sorted(set(table["observer"].drop_nulls().to_list()))
    return [(m, o) for m in methods for o in observers]


def group_figure(
    table: pl.DataFrame, labels: Sequence[str], png: Path, vector: Path | None, dpi: int = 300
) -> None:
    """Draw the median APE (%) of each group (``labels``, in the table's order) per
    condition x method from the comparison table ``table`` (``groups.csv``: ``axis``,
    ``k0_nominal`` in N/m, ``delay_s`` in s, ``method``, ``ape_median[LABEL]``); writes
    ``png`` at ``dpi`` and the vector copy ``vector``."""
    rows = (
        table.select("axis", "k0_nominal")
        .unique()
        .sort("axis", "k0_nominal", nulls_last=True)
        .rows()
    )
    cols = _cols(table)
    delays = sorted(set(table["delay_s"].to_list()))
    x = {d: i for i, d in enumerate(delays)}
    # matplotlib loads when a figure is drawn, not when the module is imported.
    import matplotlib

    cmap = matplotlib.colormaps["viridis"]
    colours = [cmap(v) for v in np.linspace(0.0, 0.9, max(len(labels), 1))]
    nrows, ncols = len(rows), len(cols)
    legend = len(labels) <= MAX_LEGEND
    top = 0.24 + (0.14 * ((len(labels) + 3) // 4) if legend else 0.0)
    bottom, row_h, gap, col_w = 0.42, 1.15, 0.30, 1.35
    width = min(7.0, max(3.4, 0.5 + ncols * col_w))
    with style.rc_context():
        fig = style.grid_figure(
            width,
            top + bottom + nrows * row_h + (nrows - 1) * gap,
            style.Margins(left=0.72, right=0.06, bottom=bottom, top=top, wspace=0.12, hspace=gap),
            nrows,
            ncols,
        )
        grid = fig.subplots(nrows, ncols, squeeze=False, sharey="row")
        handles = []
        for i, (axis, k0) in enumerate(rows):
            highest = 0.0  # the row's largest median, for its shared scale
            for j, (method, observer) in enumerate(cols):
                ax = grid[i][j]
                sel = table.filter(
                    (pl.col("axis") == axis)
                    & (pl.col("method") == method)
                    & (pl.col("k0_nominal").is_null() if k0 is None else pl.col("k0_nominal") == k0)
                )
                if observer is not None:
                    sel = sel.filter(pl.col("observer") == observer)
                sel = sel.sort("delay_s")
                for g, (lab, c) in enumerate(zip(labels, colours, strict=False)):
                    ys = sel[f"ape_median[{lab}]"].to_numpy().astype(float)
                    if np.isfinite(ys).any():
                        highest = max(highest, float(np.nanmax(ys)))
                    xs = np.array([x[d] for d in sel["delay_s"].to_list()], dtype=float)
                    xs = xs + (g - (len(labels) - 1) / 2) * min(0.04, 0.4 / len(labels))
                    (line,) = ax.plot(
                        xs, ys, marker="o", markersize=2.5, linewidth=0.8, color=c, label=lab
                    )
                    if i == 0 and j == 0:
                        handles.append(line)
                ax.set_xticks(range(len(delays)))
                ax.set_xticklabels([f"{d * 1e3:g}" for d in delays])
                ax.set_xlim(-0.5, len(delays) - 0.5)
                ax.grid(axis="y", linewidth=0.3, alpha=0.5)
                if i == 0:
                    ax.set_title(style.label(method) + (f", {observer}" if observer else ""))
                if j == 0:
                    ax.set_ylabel(f"{str(axis).upper()} axis, K0 {fmt_k0(k0)} N/m\nmedian APE (%)")
            # Once per row, after every panel's points: limits set while drawing the row
            # would freeze the shared scale at the first panels' values and hide the rest.
            grid[i][0].set_ylim(0, highest * 1.08 if highest > 0 else 1.0)
        fig.supxlabel("Delay δ (ms)", y=0.01, fontsize=7)
        if legend and handles:
            style.legend_row(fig, handles, ncol=min(4, len(handles)))
        style.save(fig, png, vector, dpi)


def group_caption(labels: Sequence[str], by: Sequence[str]) -> str:
    """Caption of the group figure."""
    shown = (
        "Legend: the groups in order."
        if len(labels) <= MAX_LEGEND
        else f"{len(labels)} groups: no legend (colours in the order of the table, dark to "
        "light); see groups.csv."
    )
    return (
        f"Median APE of each group by {', '.join(by)} (one line per group, the same "
        "colour in every panel) against the delay, per axis × K0 (rows) and method "
        "(columns); points set a little apart along the delay axis. The rank tests "
        f"between the groups are in the table. {shown}"
    )
