"""The tracking figure and the tracking metrics of a tracks file (output of ``dsest track``).

``tracking_figure``: one panel per condition (rows: axis x k0 schedule or
nominal k0, columns: delay); in each, per method the median k_hat(t) over the
repeats as a line with a band from the smallest to the largest repeat, over
the true k0(t) (black, dashed; the median over repeats) or, for trials without
a true k0, the same tracker on the novice's own sensors (grey, dotted). Tracks of
``dsest track --model kb`` (a ``b_hat`` column) get a second row of panels under each,
b_hat(t) drawn the same way over the true b (``b_true``) or the novice-side ``b_ref``.

``tracking_metrics_table``: one row per trial x method with the metrics of
:mod:`dsest.estimators.tracking_metrics` (settling time after each change of
k0 to within 10 %, steady-state APE and bias, lag), and
``tracking_summary``: their medians per condition x method.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
import polars as pl
import pyarrow as pa

from dsest.estimators.methods import METHODS
from dsest.estimators.tracking_metrics import (
    DEFAULT_BAND,
    default_steady_after,
    reference_metrics,
    track_metrics,
)
from dsest.reports import style

if TYPE_CHECKING:
    from matplotlib.axes import Axes

__all__ = [
    "CONDITION",
    "MAX_POINTS",
    "QUANTITIES",
    "thin",
    "tracking_figure",
    "tracking_metrics_table",
    "tracking_summary",
]

CONDITION = ("axis", "k0_label", "delay_s")
#: Points per drawn line: about one per pixel of a 1.6 in panel at 300 dpi.
MAX_POINTS = 600


def _frame(
    tracks: pl.DataFrame | pa.Table, schedule_labels: Mapping[str, str] | None = None
) -> pl.DataFrame:
    frame = tracks if isinstance(tracks, pl.DataFrame) else pl.from_arrow(tracks)
    assert isinstance(frame, pl.DataFrame)
    if "k0_schedule" not in frame.columns:
        frame = frame.with_columns(pl.lit(None, pl.String).alias("k0_schedule"))
    for name in ("k0_true", "k_ref", *(("b_true", "b_ref") if "b_hat" in frame.columns else ())):
        if name not in frame.columns:
            frame = frame.with_columns(pl.lit(None, pl.Float64).alias(name))
    # Trials are labelled by their k0 schedule, else by the range of their true k0
    # ("60→120 N/m" for a change, "60 N/m" for a constant), else by the nominal k0.
    per_trial = frame.group_by("trial_id", maintain_order=True).agg(
        pl.col("k0_schedule").first(),
        pl.col("k0_nominal").first(),
        pl.col("k0_true").drop_nulls().first().alias("first"),
        pl.col("k0_true").drop_nulls().last().alias("last"),
        pl.col("k0_true").drop_nulls().n_unique().alias("n"),
    )
    names = schedule_labels or {}
    labels = {r["trial_id"]: _k0_label(r, names) for r in per_trial.iter_rows(named=True)}
    return frame.with_columns(
        pl.col("trial_id").replace_strict(labels, return_dtype=pl.String).alias("k0_label")
    )


def _k0_label(r: Mapping[str, Any], schedule_labels: Mapping[str, str]) -> str:
    if r["k0_schedule"] is not None:
        text = str(r["k0_schedule"])
        return schedule_labels.get(text, text)
    if r["n"] and r["n"] > 1:
        return f"{r['first']:g}→{r['last']:g} N/m"
    if r["k0_nominal"] is not None:
        return f"{r['k0_nominal']:g} N/m"
    if r["n"] == 1:
        return f"{r['first']:g} N/m"
    return "k0 n/a"


def _methods(frame: pl.DataFrame) -> list[str]:
    present = set(frame["method"].unique().to_list())
    return [m for m in METHODS if m in present] + sorted(present - set(METHODS))


def tracking_metrics_table(
    tracks: pl.DataFrame | pa.Table,
    band: float = DEFAULT_BAND,
    schedule_labels: Mapping[str, str] | None = None,
) -> pl.DataFrame:
    """One row per trial x method: the tracking metrics of its k_hat(t).

    The truth is ``k0_true`` when the trial has it (simulated trials), else
    ``k_ref`` (the same tracker on the novice's own sensors, from its first
    value on: a measured track, so only the steady-state error and the lag
    relative to it are given, see
    :func:`~dsest.estimators.tracking_metrics.reference_metrics`), else there
    are no metrics (``truth`` null). ``steady_after_s`` (3 tau or one window, plus two
    delays) is when a segment of constant truth counts as steady. Times in s,
    errors in %. ``schedule_labels``: k0 schedule text -> its label for people (the
    ``k0_label`` column; a schedule without one is shown as written).
    """
    frame = _frame(tracks, schedule_labels)
    rows = []
    for part in frame.partition_by(["trial_id", "method"], maintain_order=True):
        part = part.sort("t")
        first = part.row(0, named=True)
        t = part["t"].to_numpy()
        k_hat = part["k_hat"].fill_null(np.nan).to_numpy()
        truth_name, truth = None, None
        if part["k0_true"].null_count() == 0:
            truth_name, truth = "k0_true", part["k0_true"].to_numpy()
        elif part["k_ref"].null_count() < part.height:
            k_ref = part["k_ref"].fill_null(np.nan).to_numpy()
            start = int(np.flatnonzero(np.isfinite(k_ref))[0])
            if np.isfinite(k_ref[start:]).all():
                truth_name, truth = "k_ref", k_ref
                t, k_hat, truth = t[start:], k_hat[start:], k_ref[start:]
        after = default_steady_after(first["estimator"], first["horizon_s"], first["delay_s"])
        row = {
            c: first[c]
            for c in (
                "trial_id",
                "axis",
                "delay_s",
                "k0_nominal",
                "repeat",
                "k0_schedule",
                "k0_label",
                "method",
                "estimator",
                "horizon_s",
            )
        }
        row.update(truth=truth_name, steady_after_s=after)
        if truth_name == "k0_true" and truth is not None:
            row.update(track_metrics(t, k_hat, truth, steady_after_s=after, band=band).__dict__)
        elif truth_name == "k_ref" and truth is not None:
            row.update(reference_metrics(t, k_hat, truth, steady_after_s=after).__dict__)
        rows.append(row)
    schema = {
        "trial_id": pl.String,
        "axis": pl.String,
        "delay_s": pl.Float64,
        "k0_nominal": pl.Float64,
        "repeat": pl.Int64,
        "k0_schedule": pl.String,
        "k0_label": pl.String,
        "method": pl.String,
        "estimator": pl.String,
        "horizon_s": pl.Float64,
        "truth": pl.String,
        "steady_after_s": pl.Float64,
        "n_changes": pl.Int64,
        "change_t_s": pl.Float64,
        "k_before": pl.Float64,
        "k_after": pl.Float64,
        "settling_s": pl.Float64,
        "settled": pl.Boolean,
        "converge_s": pl.Float64,
        "ss_ape_pct": pl.Float64,
        "ss_bias_pct": pl.Float64,
        "lag_s": pl.Float64,
    }
    return pl.DataFrame(rows, schema=schema, orient="row" if not rows else None)


def tracking_summary(metrics: pl.DataFrame) -> pl.DataFrame:
    """Per condition x method: trial count, how many settled, and medians of the metrics.

    ``n_with_change``: trials whose truth changes (the only ones that can settle);
    ``n_settled``: of those, how many settled after every change.
    """
    keys = ["axis", "k0_label", "delay_s", "method"]
    order = {m: i for i, m in enumerate(METHODS)}
    return (
        metrics.group_by(keys, maintain_order=True)
        .agg(
            pl.len().alias("n"),
            pl.col("settled").is_not_null().sum().alias("n_with_change"),
            pl.col("settled").sum().alias("n_settled"),
            pl.col("settling_s").median().alias("settling_s_median"),
            pl.col("settling_s").max().alias("settling_s_max"),
            pl.col("ss_ape_pct").median().alias("ss_ape_pct_median"),
            pl.col("ss_bias_pct").median().alias("ss_bias_pct_median"),
            pl.col("lag_s").median().alias("lag_s_median"),
        )
        .with_columns(
            pl.col("method")
            .replace_strict(order, default=len(order), return_dtype=pl.Int64)
            .alias("_o")
        )
        .sort(["axis", "k0_label", "delay_s", "_o"])
        .drop("_o")
    )


#: The quantities a tracks file can hold: (estimate, truth, reference) columns.
QUANTITIES: dict[str, tuple[str, str, str]] = {
    "k": ("k_hat", "k0_true", "k_ref"),
    "b": ("b_hat", "b_true", "b_ref"),
}


def _bands(frame: pl.DataFrame, quantity: str = "k") -> pl.DataFrame:
    """Per condition x method x t: median, min and max of the estimate over the repeats, and
    the truth and reference (``quantity``: ``k`` for k_hat, ``b`` for b_hat)."""
    estimate, truth, ref = QUANTITIES[quantity]
    return (
        frame.group_by([*CONDITION, "method", "t"])
        .agg(
            pl.col(estimate).median().alias("mid"),
            pl.col(estimate).min().alias("lo"),
            pl.col(estimate).max().alias("hi"),
            pl.col(truth).median().alias("truth"),
            pl.col(ref).median().alias("ref"),
            pl.len().alias("n"),
        )
        .sort([*CONDITION, "method", "t"])
    )


def thin(stats: pl.DataFrame, max_points: int = MAX_POINTS) -> pl.DataFrame:
    """Every ``step``-th row of each condition x method of :func:`_bands` (sorted by t), so
    that no line has more than about ``max_points`` points; the last point is kept.

    A 60 s track at 50 Hz has 3000 points for a panel 480 px wide: drawing them all
    takes 3x the time and 5x the PDF size of drawing 600, for the same picture.
    """
    by = [*CONDITION, "method"]
    n = int(stats.group_by(by).len()["len"].max() or 0)  # type: ignore[arg-type]
    step = max(1, math.ceil(n / max_points))
    if step == 1:
        return stats
    idx = pl.int_range(pl.len()).over(by)
    return stats.filter((idx % step == 0) | (idx == pl.len().over(by) - 1))


def tracking_figure(
    tracks: pl.DataFrame | pa.Table,
    out_base: Path,
    vector: str | None = "pdf",
    dpi: int = 300,
    schedule_labels: Mapping[str, str] | None = None,
) -> list[Path]:
    """Draw the tracking figure to ``out_base``.png (and .pdf/.svg); returns the files written.

    ``tracks``: a tracks file's rows (polars or Arrow; see
    :mod:`dsest.estimators.tracks_schema`). ``vector``: "pdf", "svg" or None.
    Raises ValueError when there is no estimate to draw. Rows run by axis, then
    K0 upwards (as in the other figures). A median line that leaves the vertical
    range is marked at the panel's edge (a triangle pointing where it went).
    """
    # matplotlib loads when a figure is drawn, not when the module is imported.
    from matplotlib.lines import Line2D
    from matplotlib.patches import Patch

    frame = _frame(tracks, schedule_labels)
    if frame.height == 0 or frame["k_hat"].null_count() == frame.height:
        raise ValueError("the tracks have no estimate to draw")
    methods = _methods(frame)
    damping = "b_hat" in frame.columns and frame["b_hat"].null_count() < frame.height
    quantities = ("k", "b") if damping else ("k",)
    stats = {q: thin(_bands(frame, q)) for q in quantities}
    order = frame.group_by("axis", "k0_label").agg(
        pl.col("k0_nominal").first(), pl.col("k0_true").drop_nulls().first()
    )
    rows = [
        (axis, label, q)
        for axis, label in order.sort(
            ["axis", "k0_nominal", "k0_true", "k0_label"], nulls_last=True
        )
        .select("axis", "k0_label")
        .rows()
        for q in quantities
    ]
    delays = sorted(frame["delay_s"].unique().to_list())
    nrows, ncols = len(rows), len(delays)
    panel_w, panel_h = 1.6, 1.1
    left, right, top, bottom, wgap, hgap = 0.62, 0.08, 0.50, 0.36, 0.10, 0.16
    width = left + right + ncols * panel_w + (ncols - 1) * wgap
    if width < 3.2:  # one column: room for the legend and the subtitle on two lines
        panel_w += 3.2 - width
        width, top = 3.2, 0.72
    height = top + bottom + nrows * panel_h + (nrows - 1) * hgap
    horizon = frame["horizon_s"].unique().to_list()
    estimator = frame["estimator"].unique().to_list()
    out_base = Path(out_base)
    if out_base.suffix.lower() in (".png", ".pdf", ".svg"):
        out_base = out_base.with_suffix("")
    png = out_base.with_name(out_base.name + ".png")
    vec = None if vector is None else out_base.with_name(f"{out_base.name}.{vector}")
    with style.rc_context():
        fig = style.grid_figure(
            width,
            height,
            style.Margins(left=left, right=right, bottom=bottom, top=top, wspace=wgap, hspace=hgap),
            nrows,
            ncols,
        )
        grid = fig.subplots(nrows, ncols, squeeze=False, sharex=True, sharey="row")
        has_truth = has_ref = False
        clipped = False
        for i, (axis, k0_label, quantity) in enumerate(rows):
            row_limits = []
            row_panels = []
            for j, delay in enumerate(delays):
                ax = grid[i][j]
                panel = stats[quantity].filter(
                    (pl.col("axis") == axis)
                    & (pl.col("k0_label") == k0_label)
                    & (pl.col("delay_s") == delay)
                )
                if i == 0:
                    ax.set_title(f"δ = {delay * 1000:g} ms", pad=3)
                if j == 0:
                    # The change times are on the truth line: the label keeps the levels.
                    short = k0_label.split(" at ")[0]
                    what_y = "k̂ (N/m)" if quantity == "k" else "b̂ (N·s/m)"
                    ax.set_ylabel(
                        f"{str(axis).upper()} axis, K0 {short}\n{what_y}",
                        labelpad=2,
                        linespacing=1.2,
                    )
                if i == nrows - 1:
                    ax.set_xlabel("t (s)", labelpad=1)
                ax.grid(True, linewidth=0.3, alpha=0.5)
                if panel.height == 0:
                    ax.text(0.5, 0.5, "no trials", ha="center", va="center", transform=ax.transAxes)
                    continue
                t_r, v_r = _truth(panel)
                drew_truth, drew_ref = _draw_panel(ax, panel, methods)
                has_truth |= drew_truth
                has_ref |= drew_ref
                row_limits.append(_limits(panel, t_r, v_r, bounded=quantity == "k"))
                row_panels.append((ax, panel))
            if row_limits:
                lo = min(lo for lo, _ in row_limits)
                hi = max(hi for _, hi in row_limits)
                grid[i][0].set_ylim(lo, hi)
                for ax, panel in row_panels:
                    clipped |= _mark_clipped(ax, panel, methods, lo, hi)
        handles: list[Any] = [
            Patch(
                facecolor=style.colour(m),
                edgecolor=style.colour(m),
                alpha=0.6,
                label=style.label(m),
            )
            for m in methods
        ]
        if has_truth:
            handles.append(
                Line2D(
                    [],
                    [],
                    color="black",
                    linestyle="--",
                    linewidth=0.9,
                    label="true k0(t), b(t)" if damping else "true k0(t)",
                )
            )
        if has_ref:
            handles.append(
                Line2D(
                    [],
                    [],
                    color="0.45",
                    linestyle=":",
                    linewidth=0.9,
                    label="reference (novice sensors)",
                )
            )
        if clipped:
            handles.append(
                Line2D(
                    [],
                    [],
                    linestyle="none",
                    marker="v",
                    markersize=3.5,
                    color="0.3",
                    label="off scale",
                )
            )
        what = ("τ = " if estimator == ["ew"] else "window = ") + ", ".join(
            f"{h:g} s" if math.isfinite(h) else "∞" for h in sorted(horizon)
        )
        style.legend_row(
            fig,
            handles,
            ncol=len(handles) if ncols > 1 or len(handles) <= 4 else 3,
            handlelength=1.4 if ncols > 1 else 1.1,
            columnspacing=0.9 if ncols > 1 else 0.6,
            handletextpad=0.4,
            borderaxespad=0.15,
        )
        name = "k̂(t), b̂(t)" if damping else "k̂(t)"
        subtitle = (
            f"{name}: median over repeats, band from the smallest to the largest; {what}"
            if ncols > 1
            else f"{name}: median over repeats, band: smallest to\nlargest repeat; {what}"
        )
        fig.text(
            0.5,
            1 - (0.20 if ncols > 1 else 0.24) / height,
            subtitle,
            ha="center",
            va="top",
            fontsize=style.RC["legend.fontsize"],
            linespacing=1.15,
        )
        style.save(fig, png, vec, dpi)
    return [png] if vec is None else [png, vec]


def _truth(panel: pl.DataFrame) -> tuple[np.ndarray, np.ndarray]:
    first = panel.filter(pl.col("method") == panel["method"][0])
    truth = first["truth"]
    if truth.null_count() < first.height:
        return first["t"].to_numpy(), truth.fill_null(np.nan).to_numpy()
    return first["t"].to_numpy(), first["ref"].fill_null(np.nan).to_numpy()


def _draw_panel(ax: Axes, panel: pl.DataFrame, methods: list[str]) -> tuple[bool, bool]:
    """k_hat bands and medians per method, then the truth on top; which truth was drawn."""
    for method in methods:
        part = panel.filter(pl.col("method") == method)
        if part.height == 0:
            continue
        t = part["t"].to_numpy()
        lo, hi, mid = (part[c].fill_null(np.nan).to_numpy() for c in ("lo", "hi", "mid"))
        colour = style.colour(method)
        if int(part["n"].max() or 0) > 1:  # type: ignore[arg-type]
            ax.fill_between(t, lo, hi, color=colour, alpha=0.22, linewidth=0)
        ax.plot(t, mid, color=colour, linewidth=0.9)
    first = panel.filter(pl.col("method") == panel["method"][0])
    t = first["t"].to_numpy()
    if first["truth"].null_count() < first.height:
        ax.plot(
            t,
            first["truth"].fill_null(np.nan).to_numpy(),
            color="black",
            linestyle="--",
            linewidth=0.9,
        )
        return True, False
    if first["ref"].null_count() < first.height:
        ax.plot(
            t, first["ref"].fill_null(np.nan).to_numpy(), color="0.45", linestyle=":", linewidth=0.9
        )
        return False, True
    return False, False


def _limits(
    panel: pl.DataFrame, t: np.ndarray, truth: np.ndarray, bounded: bool = True
) -> tuple[float, float]:
    """y limits that show the truth and the median tracks after the start-up transient
    (the first 10 % of the trial): a method that stays far below the truth (naive at long
    delays) stays in view; only the transient may leave. ``bounded`` (stiffness): within
    0 .. twice the truth; a damping row is not bounded (the expert-side b̂ holds the
    robots' damping too, several times the limb's)."""
    t_all = panel["t"].to_numpy()
    start = float(t_all.min()) + 0.1 * (float(t_all.max()) - float(t_all.min()))
    values = panel.filter(pl.col("t") >= start)["mid"].drop_nulls().to_numpy()
    values = values[np.isfinite(values)]
    finite = truth[np.isfinite(truth)]
    lo_hi = []
    if values.size:
        lo_hi += list(np.percentile(values, [1, 99]))
    if finite.size:
        lo_hi += [float(finite.min()), float(finite.max())]
    if not lo_hi:  # nothing to show (an estimate that is null throughout)
        return 0.0, 1.0
    lo, hi = min(lo_hi), max(lo_hi)
    if finite.size and bounded:
        lo = max(lo, 0.0)
        hi = min(hi, 2.0 * float(finite.max()))
    pad = 0.08 * max(hi - lo, 1e-9 + 0.05 * abs(hi))
    return lo - pad, hi + pad


def _mark_clipped(ax: Axes, panel: pl.DataFrame, methods: list[str], lo: float, hi: float) -> bool:
    """A triangle at the panel's edge where a method's median line leaves ``lo``..``hi``
    after the start-up transient; whether any was drawn."""
    t_all = panel["t"].to_numpy()
    start = float(t_all.min()) + 0.1 * (float(t_all.max()) - float(t_all.min()))
    marked = False
    for method in methods:
        part = panel.filter((pl.col("method") == method) & (pl.col("t") >= start))
        mid = part["mid"].fill_null(np.nan).to_numpy()
        t = part["t"].to_numpy()
        for sel, y, marker, va in ((mid < lo, lo, "v", 0.02), (mid > hi, hi, "^", -0.02)):
            if sel.any():
                x = float(t[np.flatnonzero(sel)[0]])
                ax.plot(
                    [x],
                    [y + va * (hi - lo)],
                    marker=marker,
                    markersize=3.5,
                    color=style.shade(method, 0.2),
                    linestyle="none",
                    clip_on=False,
                    zorder=5,
                )
                marked = True
    return marked
