"""The force–displacement regression figure (the paper's Fig. "rawPlot").

One panel per condition (rows: axis x K0, columns: delay). Grey: the samples of
every repeat of the condition, drawn as a 2-D histogram (darker = more samples;
at paper scale a panel holds 600 000 samples, far too many for a scatter in a
PDF). Coloured: per method a band from the smallest to the largest estimated
slope over the repeats (or, when the results have intervals, from the
lowest lower to the highest upper bound) and a line at the mean; OLS's line is
dashed so that it stays visible where it lies on NWLS's. The displacement axis
comes from the data (:func:`display_limit`: a round number above the largest
displacement drawn, the same in every panel; ticks in mm, or mrad for a rotary joint);
the force axis is shared along a row (same axis and K0). A panel with samples outside
what it shows is marked "clipped" in red, with their count.

What is plotted: the novice's own sensors,
``-f2`` against ``e = x2 - x2(0)``. ``f2`` is the force the novice exerts on
its robot, ``-k0 e`` for a spring, so ``-f2`` is the spring's restoring force
and a correct estimate's line ``k_hat e`` lies on the data, whose slope is the
reference ``k_ref``. A trials file without x2/f2 falls back to what the
expert sees, ``f1`` against ``x2_hat - x2_hat(0)`` (the naive fit's data),
and the axis labels say so.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from dsest.estimators.methods import METHODS
from dsest.reports import style
from dsest.reports.k0_labels import K0Labels
from dsest.stats.compare import condition_label

if TYPE_CHECKING:
    from matplotlib.axes import Axes

__all__ = [
    "AXIS_LABELS",
    "BAND_ALPHA",
    "DENSITY_BLOCK",
    "DENSITY_COLOURS",
    "EXPERT",
    "LINE_ORDER",
    "LINE_STYLES",
    "NOVICE",
    "X_LIMIT_M",
    "DensityGrid",
    "clipped_count",
    "display_limit",
    "nice_limit",
    "Panel",
    "RegressionInfo",
    "force_limit",
    "regression_figure",
    "trial_xy",
]

#: The smallest displacement window (m) a trials file's density is gathered over (the paper's
#: ±20 mm); the figure shows the part of it that holds samples.
X_LIMIT_M = 0.02
#: The round numbers a displacement axis ends at (times a power of ten).
NICE_STEPS = (1.0, 1.5, 2.0, 2.5, 3.0, 4.0, 5.0, 6.0, 8.0, 10.0)
CLIP_COLOUR = "#C00000"

NOVICE, EXPERT = "novice", "expert"
DENSITY_COLOURS = ("#e3e3e3", "#9a9a9a", "#5a5a5a")  # one sample -> densest bin
BAND_ALPHA = 0.4
AXIS_LABELS = {
    NOVICE: ("Novice displacement $x_2 - x_2(0)$ (mm)", "Novice force $-f_2$ (N)"),
    EXPERT: (r"Received displacement $\hat{x}_2 - \hat{x}_2(0)$ (mm)", "Expert force $f_1$ (N)"),
}
#: The same labels for a rotary joint (angles in mrad, torques in N·m).
ROTARY_LABELS = {
    mode: (
        x.replace("displacement", "angle").replace("(mm)", "(mrad)"),
        y.replace("force", "torque").replace("(N)", "(N·m)"),
    )
    for mode, (x, y) in AXIS_LABELS.items()
}
#: Line style of each method's mean line: OLS dashed, so it shows where it lies on NWLS.
LINE_STYLES: dict[str, Any] = {"naive": "-", "ols": (0, (3.0, 1.6)), "nwls": "-"}
LINE_ORDER = {"naive": 3, "nwls": 3, "ols": 4}


#: Samples per step of :meth:`DensityGrid.add` (64 kB per float64 temporary).
DENSITY_BLOCK = 8192


@dataclass
class DensityGrid:
    """Counts of samples on a regular grid over ``xlim`` x ``ylim`` (m, N); shape (ny, nx).

    Samples outside the window are counted in ``outside``.
    """

    xlim: tuple[float, float]
    ylim: tuple[float, float]
    nx: int = 240
    ny: int = 200
    counts: np.ndarray = field(init=False)
    total: int = field(init=False, default=0)
    outside: int = field(init=False, default=0)

    def __post_init__(self) -> None:
        if not (self.xlim[1] > self.xlim[0] and self.ylim[1] > self.ylim[0]):
            raise ValueError(f"empty window {self.xlim} x {self.ylim}")
        self.counts = np.zeros((self.ny, self.nx), dtype=np.int64)

    def add(self, x: np.ndarray, y: np.ndarray, x_origin: float = 0.0, y_sign: float = 1.0) -> None:
        """Count the samples ``(x[i] - x_origin, y_sign * y[i])``; shapes (n,) and (n,).

        ``x_origin`` and ``y_sign`` (1 or -1) give a trial's displacement and restoring force
        (:func:`trial_xy`) without making them as whole arrays: the same values, counted
        in the same cells.
        """
        x = np.asarray(x, dtype=float)
        y = np.asarray(y, dtype=float)
        nx, ny = self.nx, self.ny
        (x0, x1), (y0, y1) = self.xlim, self.ylim
        cells = np.empty(x.size, dtype=np.int64)
        kept = 0
        # Block by block: a whole trial's temporaries (480 kB each at 60 000 samples) are
        # above glibc's mmap threshold, so each is mapped and faulted in afresh, which made
        # this four times slower; a block's stay in the heap (and in the cache).
        for b in range(0, x.size, DENSITY_BLOCK):
            fx = np.subtract(x[b : b + DENSITY_BLOCK], x_origin)
            fx -= x0
            fx /= x1 - x0
            fx *= nx
            fy = np.multiply(y[b : b + DENSITY_BLOCK], y_sign)
            fy -= y0
            fy /= y1 - y0
            fy *= ny
            if not (fx.min() >= 0 and fx.max() < nx and fy.min() >= 0 and fy.max() < ny):
                inside = fx >= 0
                inside &= fx < nx
                inside &= fy >= 0
                inside &= fy < ny
                fx, fy = fx[inside], fy[inside]
            cell = cells[kept : kept + fx.size]
            cell[:] = fy  # truncates: the row of a sample inside the window
            cell *= nx
            cell += fx.astype(np.int64)
            kept += fx.size
        self.counts += np.bincount(cells[:kept], minlength=nx * ny).reshape(ny, nx)
        self.total += int(x.size)
        self.outside += int(x.size) - kept


def trial_xy(x2: np.ndarray, f2: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Displacement ``x2 - x2(0)`` (m) and restoring force ``-f2`` (N) of one trial, shapes (n,)."""
    return x2 - x2[0], -f2


@dataclass
class Panel:
    """One condition: its samples' density and the per-trial estimates (N/m) by method."""

    axis: str
    k0_nominal: float | None
    delay_s: float
    grid: DensityGrid
    estimates: dict[str, np.ndarray]
    n_trials: int = 0
    #: per method the (ci_low, ci_high) of each trial, shape (n, 2), N/m; empty without intervals
    intervals: dict[str, np.ndarray] = field(default_factory=dict)


def nice_limit(x: float) -> float:
    """The smallest round number (:data:`NICE_STEPS` times a power of ten) >= ``x`` > 0."""
    if not (x > 0 and np.isfinite(x)):
        return X_LIMIT_M
    power = 10.0 ** np.floor(np.log10(x))
    for step in NICE_STEPS:
        if step * power >= x * (1 - 1e-9):
            return float(step * power)
    return float(10 * power)


def display_limit(panels: list[Panel]) -> float:
    """The half-width (m) of the displacement axis of every panel: a round number
    (:func:`nice_limit`) above the largest |displacement| of a cell with samples, never
    beyond the grids' window (±X_LIMIT_M without samples)."""
    widest, extent = 0.0, 0.0
    for p in panels:
        g = p.grid
        widest = max(widest, abs(g.xlim[0]), abs(g.xlim[1]))
        cols = np.flatnonzero(g.counts.any(axis=0))
        if cols.size:
            edges = np.linspace(g.xlim[0], g.xlim[1], g.nx + 1)
            extent = max(extent, abs(edges[cols[0]]), abs(edges[cols[-1] + 1]))
    if extent == 0.0:
        return min(X_LIMIT_M, widest) if widest else X_LIMIT_M
    return min(nice_limit(extent), widest)


def clipped_count(grid: DensityGrid, xlim: float, ylim: float) -> int:
    """The samples a panel showing ±``xlim`` x ±``ylim`` does not show: those outside the
    grid and those in cells whose centre is outside the shown window."""
    xc = np.linspace(grid.xlim[0], grid.xlim[1], grid.nx + 1)
    yc = np.linspace(grid.ylim[0], grid.ylim[1], grid.ny + 1)
    xin = np.abs((xc[:-1] + xc[1:]) / 2) <= xlim
    yin = np.abs((yc[:-1] + yc[1:]) / 2) <= ylim
    shown = int(grid.counts[np.ix_(yin, xin)].sum())
    return grid.outside + int(grid.counts.sum()) - shown


def force_limit(estimates: list[float], x_limit: float = X_LIMIT_M, margin: float = 1.25) -> float:
    """Half-height (N) of a row's force axis: the steepest slope (N/m) over the window, + margin."""
    finite = [abs(k) for k in estimates if k is not None and np.isfinite(k)]
    steepest = max(finite) if finite else 1.0 / x_limit
    return margin * steepest * x_limit if steepest > 0 else 1.0


@dataclass(frozen=True)
class RegressionInfo:
    """What was drawn: grid shape, per panel (axis, k0, delay) its x and y limits, figure size."""

    nrows: int
    ncols: int
    limits: dict[tuple[str, float | None, float], tuple[tuple[float, float], tuple[float, float]]]
    size_in: tuple[float, float]
    #: per panel the samples it does not show (0: nothing clipped)
    clipped: dict[tuple[str, float | None, float], int] = field(default_factory=dict)


def _title(axis: str, k0: float | None, delay: float, k0_labels: K0Labels | None) -> str:
    """A panel's title: ``X, K0 = 60 N/m, δ = 80 ms``; a K0 whose trials' stiffness varies
    goes on lines of its own (``X, δ = 80 ms`` / ``K0 = 60→120 N/m at 30 s``)."""
    if k0_labels is None or not k0_labels.varies(axis, k0):
        return condition_label(axis, k0, delay).replace(" axis", "")
    label = k0_labels.k0(axis, k0).replace(" + ", "\n+ ")
    return f"{str(axis).upper()}, δ = {delay * 1000:g} ms\nK0 = {label}"


def regression_figure(
    panels: list[Panel],
    png: Path,
    vector: Path | None,
    dpi: int = 300,
    mode: str = NOVICE,
    ci_text: str = "95 %",
    k0_labels: K0Labels | None = None,
    units: str = "linear",
) -> RegressionInfo:
    """Draw the regression figure; returns what was drawn.

    ``units``: the trials' unit system (``rotary``: angles in mrad, torques in N·m).

    ``ci_text`` names the intervals' confidence level in the legend (:func:`style.ci_label`);
    ``k0_labels``: the names of the conditions whose trials' stiffness varies (their
    panel titles).

    Rows are the axis x K0 combinations, columns the delays, both sorted (null K0
    last); a combination without trials is left blank.
    """
    # matplotlib loads when a figure is drawn, not when the module is imported.
    from matplotlib.legend_handler import HandlerTuple
    from matplotlib.lines import Line2D
    from matplotlib.patches import Patch

    if not panels:
        raise ValueError("no panels")
    rows = sorted(
        {(p.axis, p.k0_nominal) for p in panels}, key=lambda r: (r[0], r[1] is None, r[1] or 0.0)
    )
    cols = sorted({p.delay_s for p in panels})
    by_key = {(p.axis, p.k0_nominal, p.delay_s): p for p in panels}
    methods = [m for m in METHODS if any(m in p.estimates for p in panels)]
    xlabel, ylabel = (ROTARY_LABELS if units == "rotary" else AXIS_LABELS)[mode]
    x_limit = display_limit(panels)
    clipped: dict[tuple[str, float | None, float], int] = {}
    ncols, nrows = len(cols), len(rows)
    width = {1: 3.0, 2: 3.6}.get(ncols, 7.0)
    top, bottom, row_h, gap = 0.50, 0.36, 1.12, 0.20
    titles = {
        (axis, k0, delay): _title(axis, k0, delay, k0_labels) for axis, k0 in rows for delay in cols
    }
    extra = max(t.count("\n") for t in titles.values())  # lines beyond one per title
    top, gap = top + 0.13 * extra, gap + 0.13 * extra
    with style.rc_context():
        fig = style.grid_figure(
            width,
            top + bottom + nrows * row_h + (nrows - 1) * gap,
            style.Margins(left=0.48, right=0.06, bottom=bottom, top=top, wspace=0.10, hspace=gap),
            nrows,
            ncols,
        )
        grid = fig.subplots(nrows, ncols, squeeze=False, sharex=True, sharey="row")
        for i, (axis, k0) in enumerate(rows):
            for j, delay in enumerate(cols):
                ax = grid[i][j]
                panel = by_key.get((axis, k0, delay))
                if panel is None:
                    ax.set_axis_off()
                    continue
                clipped[(axis, k0, delay)] = _draw_panel(ax, panel, methods, x_limit)
                ax.set_title(titles[(axis, k0, delay)], pad=2, y=1.0)
                ax.tick_params(
                    labelleft=j == 0 or (axis, k0, cols[j - 1]) not in by_key,
                    labelbottom=i == nrows - 1 or (*rows[i + 1], delay) not in by_key,
                )
        fig.supxlabel(xlabel, y=0.0, va="bottom", fontsize=style.RC["axes.labelsize"])
        fig.supylabel(ylabel, x=0.0, ha="left", fontsize=style.RC["axes.labelsize"])
        # Any: (band, line) tuples are legend handles too (HandlerTuple), not in the stubs.
        handles: list[Any] = [Patch(facecolor=DENSITY_COLOURS[1], edgecolor="none")]
        for m in methods:
            handles.append(
                (
                    Patch(facecolor=style.colour(m), alpha=BAND_ALPHA, edgecolor="none"),
                    Line2D(
                        [],
                        [],
                        color=style.colour(m),
                        linewidth=1.2,
                        linestyle=LINE_STYLES.get(m, "-"),
                    ),
                )
            )
        with_ci = any(p.intervals for p in panels)
        labels = ["samples (all repeats)", *[style.label(m) for m in methods]]
        band = (
            f"band: lowest to highest {ci_text} bound over the repeats; line: mean"
            if with_ci
            else "band: min–max of the repeats' estimates; line: mean"
        )
        fig.legend(
            handles,
            labels,
            loc="upper center",
            ncol=len(handles),
            frameon=False,
            bbox_to_anchor=(0.5, 1.0),
            handler_map={tuple: HandlerTuple(ndivide=1)},
            handlelength=1.6,
            columnspacing=1.0 if ncols > 1 else 0.6,
            handletextpad=0.4,
            borderaxespad=0.15,
            fontsize=style.RC["legend.fontsize"] - (0.8 if ncols == 1 else 0),
        )
        fig.text(
            0.5,
            1 - 0.27 / fig.get_figheight(),
            band,
            ha="center",
            va="top",
            fontsize=style.RC["legend.fontsize"] - 0.5,
            color="0.25",
        )
        limits = {
            key: (grid[i][j].get_xlim(), grid[i][j].get_ylim())
            for i, (axis, k0) in enumerate(rows)
            for j, delay in enumerate(cols)
            if (key := (axis, k0, delay)) in by_key
        }
        style.save(fig, png, vector, dpi)
        size = (fig.get_figwidth(), fig.get_figheight())
    return RegressionInfo(nrows, ncols, limits, size, clipped)


def _draw_panel(ax: Axes, panel: Panel, methods: list[str], x_limit: float) -> int:
    """Draw one panel showing ±``x_limit`` (the force window scaled with it); the number of
    its samples not shown (marked "clipped" on the panel when any)."""
    # matplotlib loads when a figure is drawn, not when the module is imported.
    import matplotlib.colors as mcolors

    grid = panel.grid
    # the force window was set for the grid's displacement window: scale it to the shown one
    y_limit = grid.ylim[1] * x_limit / max(abs(grid.xlim[0]), abs(grid.xlim[1]))
    # only the cells that overlap the shown window are drawn (the PDF embeds what shows)
    xe = np.linspace(grid.xlim[0], grid.xlim[1], grid.nx + 1)
    ye = np.linspace(grid.ylim[0], grid.ylim[1], grid.ny + 1)
    cols = np.flatnonzero((xe[1:] > -x_limit) & (xe[:-1] < x_limit))
    rows = np.flatnonzero((ye[1:] > -y_limit) & (ye[:-1] < y_limit))
    counts = grid.counts[rows[0] : rows[-1] + 1, cols[0] : cols[-1] + 1]
    if counts.any():
        shade = np.ma.masked_equal(np.log1p(counts.astype(float)), 0.0)
        # light grey for one sample, mid grey for the densest bin: the bands stay visible on top
        cmap = mcolors.LinearSegmentedColormap.from_list("density", DENSITY_COLOURS)
        norm = mcolors.Normalize(vmin=float(shade.min()), vmax=max(float(shade.max()), 1.0))
        ax.imshow(
            shade,
            extent=(xe[cols[0]], xe[cols[-1] + 1], ye[rows[0]], ye[rows[-1] + 1]),
            origin="lower",
            aspect="auto",
            cmap=cmap,
            norm=norm,
            interpolation="none",
            zorder=1,
        )
    x = np.array([-x_limit, x_limit])
    for m in methods:
        k = panel.estimates.get(m)
        if k is None or k.size == 0:
            continue
        c = style.colour(m)
        ci = panel.intervals.get(m)
        lo, hi = (
            (float(ci[:, 0].min()), float(ci[:, 1].max()))
            if ci is not None and ci.size
            else (float(k.min()), float(k.max()))
        )
        ax.fill_between(x, lo * x, hi * x, color=c, alpha=BAND_ALPHA, linewidth=0, zorder=2)
        ax.plot(
            x,
            k.mean() * x,
            color=c,
            linewidth=1.0,
            zorder=LINE_ORDER.get(m, 3),
            linestyle=LINE_STYLES.get(m, "-"),
        )
    ax.set_xlim(-x_limit, x_limit)
    ax.set_ylim(-y_limit, y_limit)
    # ticks inside the window so neighbouring panels' labels cannot collide; the window
    # itself is ±x_limit (the panel edges); labels in mm (mrad)
    half = x_limit / 2
    ax.set_xticks([-x_limit, -half, 0.0, half, x_limit])
    ax.set_xticklabels(["", f"−{half * 1e3:g}", "0", f"{half * 1e3:g}", ""])
    ax.axhline(0, color="0.8", linewidth=0.4, zorder=0)
    ax.axvline(0, color="0.8", linewidth=0.4, zorder=0)
    hidden = clipped_count(grid, x_limit, y_limit)
    if hidden:
        ax.text(
            0.97,
            0.04,
            f"clipped: {hidden:,} samples",
            transform=ax.transAxes,
            ha="right",
            va="bottom",
            color=CLIP_COLOUR,
            fontsize=4.5,
            zorder=6,
        )
        for spine in ax.spines.values():
            spine.set_edgecolor(CLIP_COLOUR)
    return hidden
