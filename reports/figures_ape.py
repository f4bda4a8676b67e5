"""The per-trial error figures: APE (the paper's Fig. "boxPlot") and signed error.

One panel per axis x K0 (rows: axis, columns: K0), delay on the x-axis, one box
per method at each delay (naive blue, OLS red, NWLS yellow). Boxes span the
quartiles with the median as a black line, whiskers reach the furthest trial
within 1.5 IQR, outliers are omitted (as in the paper). In the APE figure a
mark under an OLS or NWLS box says how it compares with naive in the same
condition, by the sign of the difference of the medians where the
methods-family test gives p < alpha: ▼ lower APE (better), ▲ higher (worse);
``p_adjust`` says whether that p is unadjusted (the paper's rule) or Holm's.
The vertical axis is shared along each row unless ``share_y`` is false. A panel whose
trials' stiffness changes within them (the results flag ``k0_varies``) is titled with
their k0 schedule (:class:`~dsest.reports.k0_labels.K0Labels`), and the figure says that
their error is against the whole-trial reference.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
import polars as pl

from dsest.estimators.methods import METHODS
from dsest.reports import style
from dsest.reports.k0_labels import K0Labels

if TYPE_CHECKING:
    from matplotlib.artist import Artist
    from matplotlib.axes import Axes
    from matplotlib.figure import Figure

__all__ = [
    "BETTER_MARK",
    "BOX_WIDTH",
    "MARK_COLOUR",
    "MARK_SIZE",
    "TEST_WORDS",
    "VARIES_NOTE",
    "WORSE_MARK",
    "BoxStats",
    "BoxplotInfo",
    "Mark",
    "MarkKey",
    "PanelKey",
    "ape_boxplot",
    "box_stats",
    "marks_from_tests",
    "signed_error_boxplot",
]

BOX_WIDTH = 0.22
#: The figure's line on panels whose trials' stiffness varies within them.
VARIES_NOTE = "→: k0 varies in the trial; error vs the whole-trial k_ref"
#: Marks: matplotlib markers, the same in the panels and the legend.
BETTER_MARK, WORSE_MARK, MARK_SIZE = "v", "^", 3.2
MARK_COLOUR = {"better": "#1b7837", "worse": "#b2182b"}
TEST_WORDS = {"rank-sum": "rank-sum", "signed-rank": "signed-rank"}
#: A box's condition and method: (axis, k0_nominal in N/m, delay_s in s, method).
MarkKey = tuple[str, float | None, float, str]
#: A drawn mark: its box's :data:`MarkKey` and its direction ("better" or "worse").
Mark = tuple[str, float | None, float, str, str]
#: A panel: (axis, k0_nominal in N/m).
PanelKey = tuple[str, float | None]


@dataclass(frozen=True)
class BoxplotInfo:
    """What was drawn: the panel grid, each mark as (axis, k0, delay_s, method, direction),
    the figure size (in), the y limits and the title per panel (axis, k0)."""

    nrows: int
    ncols: int
    stars: list[Mark]
    size_in: tuple[float, float]
    ylims: dict[PanelKey, tuple[float, float]]
    titles: dict[PanelKey, str] = field(default_factory=dict)


@dataclass(frozen=True)
class BoxStats:
    """Box of one method at one delay: quartiles, whisker ends, trial count."""

    q1: float
    median: float
    q3: float
    low: float
    high: float
    n: int


def box_stats(values: np.ndarray, whis: float = 1.5) -> BoxStats:
    """Tukey box of ``values`` (shape (n,), n >= 1): linear quartiles, whiskers at the
    furthest values within ``whis`` IQR of the box, as matplotlib draws it
    (:func:`matplotlib.cbook.boxplot_stats`)."""
    # matplotlib loads when a figure is drawn, not when the module is imported.
    from matplotlib.cbook import boxplot_stats

    box = boxplot_stats(values, whis=whis)[0]
    return BoxStats(
        float(box["q1"]),
        float(box["med"]),
        float(box["q3"]),
        float(box["whislo"]),
        float(box["whishi"]),
        int(values.size),
    )


def _keys(frame: pl.DataFrame, column: str) -> list[Any]:
    values = frame[column].unique().to_list()
    return sorted([v for v in values if v is not None]) + ([None] if None in values else [])


def marks_from_tests(
    method_tests: pl.DataFrame, alpha: float = 0.05, p_adjust: str = "none"
) -> dict[MarkKey, str]:
    """(axis, k0, delay_s, method) -> "better" / "worse" for every ``method vs naive`` row of
    the methods table (wilcoxon_methods.csv) with p < ``alpha``; p is ``p_value``
    (``p_adjust`` "none") or ``p_holm`` ("holm"); the direction is the sign of
    ``median_a - median_b`` (no mark for equal medians)."""
    col = "p_holm" if p_adjust == "holm" else "p_value"
    out: dict[MarkKey, str] = {}
    for r in method_tests.iter_rows(named=True):
        p = r[col]
        if r["method_b"] != "naive" or p is None or not p < alpha:
            continue
        if r["median_a"] < r["median_b"]:
            out[(r["axis"], r["k0_nominal"], r["delay_s"], r["method_a"])] = "better"
        elif r["median_a"] > r["median_b"]:
            out[(r["axis"], r["k0_nominal"], r["delay_s"], r["method_a"])] = "worse"
    return out


def ape_boxplot(
    results: pl.DataFrame,
    method_tests: pl.DataFrame,
    png: Path,
    vector: Path | None,
    alpha: float = 0.05,
    dpi: int = 300,
    test_name: str = "rank-sum",
    p_adjust: str = "none",
    share_y: bool = True,
    k0_labels: K0Labels | None = None,
) -> BoxplotInfo:
    """Draw the APE boxplot figure to ``png`` (and ``vector``); returns what was drawn.

    ``results``: one row per trial x method with axis, k0_nominal, delay_s, method,
    ape_pct (%; nulls are left out). ``method_tests``: the methods-family table;
    its ``X vs naive`` rows give the marks (:func:`marks_from_tests`). ``k0_labels``: the
    names of conditions whose trials' stiffness varies (their panel titles). Raises
    ValueError when no APE is available.
    """
    # matplotlib loads when a figure is drawn, not when the module is imported.
    from matplotlib.lines import Line2D

    marks = marks_from_tests(method_tests, alpha, p_adjust)
    p_text = "Holm-adjusted p" if p_adjust == "holm" else "unadjusted p"
    test = TEST_WORDS.get(test_name, test_name)
    legend_marks = [
        Line2D(
            [],
            [],
            linestyle="none",
            marker=marker,
            markersize=MARK_SIZE + 0.6,
            color=MARK_COLOUR[direction],
            label=label,
        )
        for marker, direction, label in (
            (BETTER_MARK, "better", "better,"),
            (WORSE_MARK, "worse", "worse than naive"),
        )
    ]
    note = f"marks: Wilcoxon {test}, {p_text} < {alpha:g}, two-sided"
    return _boxplot(
        results,
        "ape_pct",
        "APE (%)",
        png,
        vector,
        dpi,
        marks,
        legend_marks,
        note,
        share_y,
        zero_floor=True,
        k0_labels=k0_labels,
    )


def signed_error_boxplot(
    results: pl.DataFrame,
    png: Path,
    vector: Path | None,
    dpi: int = 300,
    share_y: bool = True,
    k0_labels: K0Labels | None = None,
) -> BoxplotInfo:
    """Draw the signed-error figure (``signed_pct``, %: below 0 an underestimate) like the
    APE boxplot, with a line at zero and no marks."""
    return _boxplot(
        results,
        "signed_pct",
        "Signed error (%)",
        png,
        vector,
        dpi,
        {},
        [],
        "below 0: k̂ too low; above 0: too high",
        share_y,
        zero_floor=False,
        k0_labels=k0_labels,
    )


def _boxplot(
    results: pl.DataFrame,
    value: str,
    ylabel: str,
    png: Path,
    vector: Path | None,
    dpi: int,
    marks: Mapping[MarkKey, str],
    legend_marks: Sequence[Artist],
    note: str,
    share_y: bool,
    zero_floor: bool,
    k0_labels: K0Labels | None = None,
) -> BoxplotInfo:
    # matplotlib loads when a figure is drawn, not when the module is imported.
    from matplotlib.patches import Patch

    data = results.filter(pl.col(value).is_not_null())
    if data.height == 0:
        raise ValueError("no trial has an APE (no reference stiffness)")
    labels = k0_labels or K0Labels()
    axes_keys = _keys(data, "axis")
    k0_keys = _keys(data, "k0_nominal")
    methods = [m for m in METHODS if m in set(data["method"].to_list())]
    n_methods = len(methods)
    offsets = (np.arange(n_methods) - (n_methods - 1) / 2) * (BOX_WIDTH + 0.04)
    varies = any(labels.varies(a, k) for a in axes_keys for k in k0_keys)
    if varies:
        note = f"{note}\n{VARIES_NOTE}"
    # A K0 that pools a constant stiffness with a schedule is titled on two lines.
    titles = {(a, k): labels.title(a, k).replace(" + ", "\n+ ") for a in axes_keys for k in k0_keys}
    wrapped = any("\n" in t for t in titles.values())

    nrows, ncols = len(axes_keys), len(k0_keys)
    width = 3.4 if ncols <= 2 else min(7.0, 1.7 * ncols)
    handles = [
        Patch(
            facecolor=style.colour(m), edgecolor=style.shade(m), linewidth=0.6, label=style.label(m)
        )
        for m in methods
    ] + list(legend_marks)
    # one legend row when it fits the width, else two
    if ncols == 1:
        width = 3.0
    legend_rows = 1 if width >= 3.4 or len(handles) <= 3 else 2
    top = 0.22 + 0.13 * legend_rows + 0.14 + 0.12 * varies + 0.13 * wrapped
    bottom, row_h, gap = 0.34, 1.22, 0.36 + 0.13 * wrapped
    with style.rc_context():
        fig = style.grid_figure(
            width,
            top + bottom + nrows * row_h + (nrows - 1) * gap,
            style.Margins(left=0.42, right=0.06, bottom=bottom, top=top, wspace=0.30, hspace=gap),
            nrows,
            ncols,
        )
        grid = fig.subplots(nrows, ncols, squeeze=False)
        drawn: list[Mark] = []
        ylims: dict[PanelKey, tuple[float, float]] = {}
        for i, axis in enumerate(axes_keys):
            row_axes = []
            for j, k0 in enumerate(k0_keys):
                ax = grid[i][j]
                panel = data.filter(
                    (pl.col("axis") == axis)
                    & (pl.col("k0_nominal").is_null() if k0 is None else pl.col("k0_nominal") == k0)
                )
                if panel.height == 0:
                    ax.set_axis_off()
                    ax.text(
                        0.5,
                        0.5,
                        f"{titles[(axis, k0)]}:\nno trials",
                        ha="center",
                        va="center",
                        transform=ax.transAxes,
                    )
                    continue
                lo, hi, boxes = _panel_boxes(panel, value, methods, offsets, axis, k0)
                row_axes.append((ax, lo, hi, boxes, k0))
                ax.set_title(titles[(axis, k0)], pad=2, y=1.0)
                if j == 0:
                    ax.set_ylabel(ylabel, labelpad=2)
            if not row_axes:
                continue
            if share_y:
                lo_all = min(r[1] for r in row_axes)
                hi_all = max(r[2] for r in row_axes)
                limits = [(lo_all, hi_all)] * len(row_axes)
            else:
                limits = [(r[1], r[2]) for r in row_axes]
            for (ax, _, _, boxes, k0), (lo, hi) in zip(row_axes, limits, strict=True):
                drawn += _draw(ax, boxes, marks, lo, hi, zero_floor)
                ylims[(axis, k0)] = ax.get_ylim()
        fig.supxlabel("Delay δ (ms)", y=0.0, va="bottom", fontsize=style.RC["axes.labelsize"])
        if legend_rows == 1:
            _legend_row(fig, handles)
        else:  # the methods on one line, the marks on the next
            y2 = 1 - 0.15 / fig.get_figheight()
            _legend_row(fig, handles[: len(methods)], len(methods))
            _legend_row(fig, handles[len(methods) :], max(1, len(handles) - len(methods)), y2)
        fig.text(
            0.5,
            1 - (0.10 + 0.13 * legend_rows + 0.06) / fig.get_figheight(),
            note,
            ha="center",
            va="top",
            fontsize=style.RC["legend.fontsize"] - 0.5,
            color="0.25",
        )
        style.save(fig, png, vector, dpi)
        size = (fig.get_figwidth(), fig.get_figheight())
    return BoxplotInfo(nrows, ncols, sorted(drawn, key=str), size, ylims, titles)


#: One box of a panel: (x position, method, its box, its condition, the panel's delay count).
_Box = tuple[float, str, BoxStats, MarkKey, int]


def _legend_row(
    fig: Figure, handles: Sequence[Artist], ncol: int | None = None, y: float = 1.0
) -> None:
    """A row of the legend over the panels (:func:`~dsest.reports.style.legend_row`), tightly
    spaced."""
    style.legend_row(
        fig,
        handles,
        ncol=ncol,
        y=y,
        handlelength=1.1,
        columnspacing=0.8,
        handletextpad=0.3,
        borderaxespad=0.15,
    )


def _panel_boxes(
    panel: pl.DataFrame,
    value: str,
    methods: list[str],
    offsets: np.ndarray,
    axis: str,
    k0: float | None,
) -> tuple[float, float, list[tuple[_Box, list[float]]]]:
    """The boxes of one panel and the range their whiskers span."""
    delays = sorted(set(panel["delay_s"].to_list()))
    boxes: list[_Box] = []
    for i, delay in enumerate(delays):
        for method, off in zip(methods, offsets, strict=True):
            values = panel.filter((pl.col("delay_s") == delay) & (pl.col("method") == method))[
                value
            ].to_numpy()
            if values.size:
                boxes.append(
                    (i + off, method, box_stats(values), (axis, k0, delay, method), len(delays))
                )
    lo = min((b.low for _, _, b, _, _ in boxes), default=0.0)
    hi = max((b.high for _, _, b, _, _ in boxes), default=1.0)
    return lo, hi, [(b, delays) for b in boxes]


def _draw(
    ax: Axes,
    boxes: list[tuple[_Box, list[float]]],
    marks: Mapping[MarkKey, str],
    lo: float,
    hi: float,
    zero_floor: bool,
) -> list[Mark]:
    """Draw one panel's boxes and marks within the limits ``lo``..``hi``; returns the marks.

    Box outlines and whiskers are a dark shade of the method's colour, so that a
    box whose quartiles nearly coincide still reads as its method; such a box
    (IQR under 2 % of the panel height) gets its median drawn in the method's
    colour instead of black. Marks sit under their box, inside the panel.
    """
    if zero_floor:
        lo = 0.0
    span = hi - lo if hi > lo else 1.0
    has_marks = any(key in marks for (_, _, _, key, _), _ in boxes)
    bottom = lo - (0.12 * span if has_marks else (0.0 if zero_floor else 0.06 * span))
    top = hi + 0.06 * span
    drawn: list[Mark] = []
    delays: list[float] = []
    # One bxp call per method and median style (its boxes share their properties): a call
    # per box cost more than drawing it.
    groups: dict[tuple[str, bool], list[tuple[float, BoxStats]]] = {}
    for (pos, method, box, key, _), ds in boxes:
        delays = ds
        thin = bool((box.q3 - box.q1) < 0.02 * span)
        groups.setdefault((method, thin), []).append((pos, box))
        direction = marks.get(key)
        if direction is not None:
            y = bottom + 0.055 * span if has_marks else box.low
            ax.plot(
                [pos],
                [y],
                linestyle="none",
                marker=BETTER_MARK if direction == "better" else WORSE_MARK,
                markersize=MARK_SIZE,
                color=MARK_COLOUR[direction],
                markeredgewidth=0,
            )
            drawn.append((*key, direction))
    for (method, thin), members in groups.items():
        dark = style.shade(method)
        ax.bxp(
            [
                {
                    "med": box.median,
                    "q1": box.q1,
                    "q3": box.q3,
                    "whislo": box.low,
                    "whishi": box.high,
                    "fliers": [],
                }
                for _, box in members
            ],
            positions=[pos for pos, _ in members],
            widths=BOX_WIDTH,
            showfliers=False,
            patch_artist=True,
            boxprops={"facecolor": style.colour(method), "edgecolor": dark, "linewidth": 0.6},
            medianprops={
                "color": style.colour(method) if thin else "black",
                "linewidth": 1.6 if thin else 0.9,
                "solid_capstyle": "butt",
            },
            whiskerprops={"linewidth": 0.6, "color": dark},
            capprops={"linewidth": 0.6, "color": dark},
            manage_ticks=False,
        )
    if not zero_floor:
        ax.axhline(0, color="0.45", linewidth=0.6, zorder=0.5)
    ax.set_ylim(bottom, top)
    if zero_floor:  # no negative ticks under the marks' strip
        ax.set_yticks([t for t in ax.get_yticks() if 0 <= t <= top])
        ax.set_ylim(bottom, top)
    ax.set_xticks(range(len(delays)))
    ax.set_xticklabels([f"{d * 1000:g}" for d in delays])
    ax.set_xlim(-0.6, len(delays) - 0.4)
    ax.grid(axis="y", linewidth=0.3, color="0.85")
    ax.set_axisbelow(True)
    return drawn
