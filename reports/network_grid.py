"""The network grid report: APE of naive, OLS and NWLS across delay × jitter × loss.

For trials simulated through the packet network (``dsest ingest synth`` with
``network.*``, ``dsest run --protocol network``), each trial carries its cell
(``jitter_sd_s``, ``loss_rate``) and the observer behind its ``x1_tilde``
(``observer``: ``echo``, the novice's echo of the expert sample it used, or
``shift``, a fixed shift by the base round trip). The standard report groups
by axis × k0 × delay and so pools those conditions; this report keeps them
apart, with the echo and fixed-shift observers side by side:

* ``network_grid.csv``: per axis × k0 × delay × jitter × loss × observer ×
  method: n, median, q1, q3 of APE (%), the median signed error
  ``100 (k_hat - k_ref) / k_ref`` (%), and the ratio of the median APE to the
  same method and observer at zero jitter and loss (the constant-delay cell);
* ``network_grid.md``: the headline check (NWLS with the echo observer at the
  largest jitter on the 160 ms delay against its constant-delay median, and
  the fixed-shift observer next to it) and one table per axis × k0;
* ``network_grid.png`` (+ a vector copy): median APE against delay, one panel
  per method × jitter, a line per loss rate, echo solid and shift dashed.

:func:`grid_rows`, :func:`markdown` and :func:`headline_table` are pure (rows in,
rows/text out); :func:`figure` draws; the job (:mod:`dsest.jobs.report`) reads the
files and writes these outputs.
"""

from __future__ import annotations

import math
from collections import defaultdict
from collections.abc import Iterable, Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np
import polars as pl

from dsest.estimators.methods import METHODS
from dsest.reports import style
from dsest.reports.tables import md_table

__all__ = [
    "COLUMNS",
    "COLUMN_TYPES",
    "HEADLINE_DELAY_S",
    "HEADLINE_INTRO",
    "HEADLINE_RATIO",
    "HEADLINE_TITLE",
    "INTRO",
    "OBSERVERS",
    "Key",
    "figure",
    "grid_rows",
    "headline",
    "headline_table",
    "markdown",
    "style_rc",
]

OBSERVERS = ("echo", "shift")
#: Columns of network_grid.csv.
COLUMNS = (
    "axis",
    "k0_nominal",
    "delay_s",
    "jitter_sd_s",
    "loss_rate",
    "observer",
    "method",
    "n",
    "median_ape_pct",
    "q1_ape_pct",
    "q3_ape_pct",
    "median_signed_pct",
    "ratio_to_constant",
)
#: The CSV's column types.
COLUMN_TYPES = {
    "axis": pl.String,
    "k0_nominal": pl.Float64,
    "delay_s": pl.Float64,
    "jitter_sd_s": pl.Float64,
    "loss_rate": pl.Float64,
    "observer": pl.String,
    "method": pl.String,
    "n": pl.Int64,
    "median_ape_pct": pl.Float64,
    "q1_ape_pct": pl.Float64,
    "q3_ape_pct": pl.Float64,
    "median_signed_pct": pl.Float64,
    "ratio_to_constant": pl.Float64,
}
INTRO = (
    "Median APE (%) against the reference fit on the novice's sensors, per base one-way "
    "delay, jitter (sd) and packet loss, with each observer: echo (x1_tilde from the "
    "novice's echo of the expert sample it used) and shift (x1 shifted by the base round "
    "trip, the fallback without an echo). Signed: median of 100 (k_hat − k_ref) / k_ref."
)
HEADLINE_TITLE = "Headline: NWLS at {delay:g} ms, largest jitter, no loss"
HEADLINE_INTRO = (
    "Median APE (%) at constant delay → with jitter (ratio) and the median signed "
    "error; moved: how far the jitter moved the estimate (points of signed "
    "error). A fixed shift that lowers the APE does so by cancelling the "
    "estimator's own bias with a misaligned x1_tilde, not by measuring better."
)
#: The headline condition: the 160 ms delay (of the paper's grid) at the largest jitter.
HEADLINE_DELAY_S = 0.16
#: The bound of the headline check: NWLS (echo) median APE within 1.5x of constant delay.
HEADLINE_RATIO = 1.5

Key = tuple[str, float, float, float, float, str, str]


def grid_rows(
    results: Iterable[Mapping[str, Any]], conditions: Mapping[str, Mapping[str, Any]]
) -> list[dict[str, Any]]:
    """Summarise results rows per grid cell, observer and method.

    ``results``: rows with ``trial_id, axis, k0_nominal, delay_s, method, k_hat,
    k_ref, ape_pct`` (the results file). ``conditions``: per trial id its
    ``jitter_sd_s`` (s), ``loss_rate`` and ``observer``. Rows of trials without
    a condition, or with a null APE, are skipped. Returns dicts keyed by
    :data:`COLUMNS`, sorted by axis, k0, delay, jitter, loss, observer, method.
    """
    ape: dict[Key, list[float]] = defaultdict(list)
    signed: dict[Key, list[float]] = defaultdict(list)
    for row in results:
        cond = conditions.get(row["trial_id"])
        if cond is None or row.get("ape_pct") is None or not math.isfinite(row["ape_pct"]):
            continue
        k0 = row["k0_nominal"]
        key = (
            row["axis"],
            float("nan") if k0 is None else float(k0),
            float(row["delay_s"]),
            float(cond["jitter_sd_s"]),
            float(cond["loss_rate"]),
            str(cond["observer"]),
            str(row["method"]),
        )
        ape[key].append(float(row["ape_pct"]))
        # Not dsest.estimators.ape's signed error, (k_hat - k_ref) / |k_ref| * 100: measured
        # (#23), its other order of operations changes the last bits of 820 of the 2592
        # rows of the network protocol, so network_grid.csv would change.
        signed[key].append(100.0 * (row["k_hat"] - row["k_ref"]) / row["k_ref"])
    out: list[dict[str, Any]] = []
    for key in sorted(
        ape,
        key=lambda k: (
            k[0],
            k[1],
            k[2],
            k[3],
            k[4],
            _order(OBSERVERS, k[5]),
            _order(METHODS, k[6]),
        ),
    ):
        values = np.asarray(ape[key])
        q1, med, q3 = np.percentile(values, [25, 50, 75])
        out.append(
            dict(
                zip(COLUMNS[:7], key, strict=True),
                n=int(values.size),
                median_ape_pct=float(med),
                q1_ape_pct=float(q1),
                q3_ape_pct=float(q3),
                median_signed_pct=float(np.median(signed[key])),
                ratio_to_constant=None,
            )
        )
    base: dict[tuple[str, float | None, float, str, str], float] = {
        (r["axis"], r["k0_nominal"], r["delay_s"], r["observer"], r["method"]): r["median_ape_pct"]
        for r in out
        if r["jitter_sd_s"] == 0 and r["loss_rate"] == 0
    }
    for r in out:
        ref = base.get((r["axis"], r["k0_nominal"], r["delay_s"], r["observer"], r["method"]))
        if ref is not None and ref > 0:
            r["ratio_to_constant"] = r["median_ape_pct"] / ref
    return out


def _order(values: Sequence[str], value: str) -> tuple[int, str]:
    return (values.index(value) if value in values else len(values), value)


def headline(
    rows: Sequence[Mapping[str, Any]], delay_s: float = HEADLINE_DELAY_S
) -> list[dict[str, Any]]:
    """Per axis × k0 at ``delay_s`` and the largest jitter (loss 0): NWLS echo and shift
    against their constant-delay medians. Empty if the grid lacks the cells."""
    cells = [
        r
        for r in rows
        if abs(r["delay_s"] - delay_s) < 1e-9 and r["method"] == "nwls" and r["loss_rate"] == 0
    ]
    if not cells:
        return []
    jitter = max(r["jitter_sd_s"] for r in cells)
    if jitter == 0:
        return []
    index = {(r["axis"], r["k0_nominal"], r["jitter_sd_s"], r["observer"]): r for r in cells}
    out = []
    for axis, k0 in sorted({(r["axis"], r["k0_nominal"]) for r in cells}):
        item: dict[str, Any] = {
            "axis": axis,
            "k0_nominal": k0,
            "delay_s": delay_s,
            "jitter_sd_s": jitter,
        }
        for obs in OBSERVERS:
            const = index.get((axis, k0, 0.0, obs))
            jit = index.get((axis, k0, jitter, obs))
            if const is None or jit is None:
                continue
            item[f"{obs}_constant"] = const["median_ape_pct"]
            item[f"{obs}_jitter"] = jit["median_ape_pct"]
            item[f"{obs}_signed_constant"] = const["median_signed_pct"]
            item[f"{obs}_signed_jitter"] = jit["median_signed_pct"]
            item[f"{obs}_ratio"] = jit["ratio_to_constant"]
            item[f"{obs}_moved"] = abs(jit["median_signed_pct"] - const["median_signed_pct"])
        out.append(item)
    return out


def _f(value: Any, digits: int = 1) -> str:
    if value is None or (isinstance(value, float) and not math.isfinite(value)):
        return "–"
    return f"{value:.{digits}f}"


def markdown(rows: Sequence[Mapping[str, Any]]) -> str:
    """The grid as markdown: the headline check, then one table per axis × k0.

    Each table row is one delay × jitter × loss cell; its columns are the median
    APE (%) of each method with the echo and the fixed-shift observer, and the
    median signed error of NWLS with each.
    """
    lines = ["# Stiffness estimation over a packet network", ""]
    lines += [
        "Median APE (%) against the reference fit on the novice's sensors, per "
        "delay (base one-way, ms), jitter (sd, ms) and packet loss (%). `echo`: "
        "x1_tilde from the novice's echo of the expert sample it used; `shift`: "
        "x1 shifted by the base round trip (the fallback without an echo). "
        "Signed: median of 100 (k_hat - k_ref) / k_ref.",
        "",
    ]
    head = headline(rows)
    if head:
        lines += [
            f"## Headline: NWLS at {HEADLINE_DELAY_S * 1e3:g} ms, jitter "
            f"{head[0]['jitter_sd_s'] * 1e3:g} ms, no loss",
            "",
        ]
        lines += [
            "Median APE (%) at constant delay → with jitter (ratio), and the "
            "median signed error (%) at constant delay → with jitter; *moved* is how "
            "far the jitter moved the estimate (points of signed error): the "
            "observer's degradation, whichever way it goes. A fixed shift that "
            "lowers the APE does so by cancelling the estimator's own bias with a "
            "misaligned x1_tilde, not by measuring better.",
            "",
        ]
        header = [
            "axis",
            "k0 N/m",
            "echo APE",
            f"within {HEADLINE_RATIO:g}×",
            "shift APE",
            "signed echo",
            "moved echo",
            "signed shift",
            "moved shift",
        ]
        cells = []
        for h in head:
            ok = h.get("echo_ratio") is not None and h["echo_ratio"] <= HEADLINE_RATIO
            cells.append(
                [
                    h["axis"],
                    f"{h['k0_nominal']:g}",
                    f"{_f(h.get('echo_constant'), 2)} → {_f(h.get('echo_jitter'), 2)} "
                    f"({_f(h.get('echo_ratio'), 2)})",
                    "yes" if ok else "no",
                    f"{_f(h.get('shift_constant'), 2)} → {_f(h.get('shift_jitter'), 2)} "
                    f"({_f(h.get('shift_ratio'), 2)})",
                    f"{_f(h.get('echo_signed_constant'), 1)} → "
                    f"{_f(h.get('echo_signed_jitter'), 1)}",
                    _f(h.get("echo_moved"), 1),
                    f"{_f(h.get('shift_signed_constant'), 1)} → "
                    f"{_f(h.get('shift_signed_jitter'), 1)}",
                    _f(h.get("shift_moved"), 1),
                ]
            )
        lines += [md_table(header, cells), ""]
    index = {
        (
            r["axis"],
            r["k0_nominal"],
            r["delay_s"],
            r["jitter_sd_s"],
            r["loss_rate"],
            r["observer"],
            r["method"],
        ): r
        for r in rows
    }
    groups = sorted({(r["axis"], r["k0_nominal"]) for r in rows})
    methods = [m for m in METHODS if any(r["method"] == m for r in rows)]
    observers = [o for o in OBSERVERS if any(r["observer"] == o for r in rows)]
    for axis, k0 in groups:
        lines += [f"## Axis {axis}, k0 = {k0:g} N/m", ""]
        cols = [f"{m} {o}" for m in methods for o in observers]
        signed_cols = [f"signed nwls {o}" for o in observers] if "nwls" in methods else []
        table = []
        for d, j, loss in sorted(
            {
                (r["delay_s"], r["jitter_sd_s"], r["loss_rate"])
                for r in rows
                if r["axis"] == axis and r["k0_nominal"] == k0
            }
        ):
            values = [
                _f(index.get((axis, k0, d, j, loss, o, m), {}).get("median_ape_pct"))
                for m in methods
                for o in observers
            ]
            values += [
                _f(index.get((axis, k0, d, j, loss, o, "nwls"), {}).get("median_signed_pct"))
                for o in (observers if signed_cols else [])
            ]
            table.append([f"{d * 1e3:g}", f"{j * 1e3:g}", f"{loss * 100:g}", *values])
        lines += [md_table(["delay ms", "jitter ms", "loss %", *cols, *signed_cols], table), ""]
    return "\n".join(lines)


def headline_table(rows: Sequence[Mapping[str, Any]]) -> tuple[list[str], list[list[str]]]:
    """The headline check (:func:`headline`) as a table for people."""
    header = [
        "Axis",
        "K0 (N/m)",
        "echo APE % (ratio)",
        f"within {HEADLINE_RATIO:g}×",
        "shift APE % (ratio)",
        "signed echo %",
        "moved echo",
        "signed shift %",
        "moved shift",
    ]
    out = []
    for h in headline(rows):
        ok = h.get("echo_ratio") is not None and h["echo_ratio"] <= HEADLINE_RATIO
        out.append(
            [
                str(h["axis"]).upper(),
                f"{h['k0_nominal']:g}",
                f"{_f(h.get('echo_constant'))} → {_f(h.get('echo_jitter'))} "
                f"({_f(h.get('echo_ratio'), 2)})",
                "yes" if ok else "no",
                f"{_f(h.get('shift_constant'))} → {_f(h.get('shift_jitter'))} "
                f"({_f(h.get('shift_ratio'), 2)})",
                f"{_f(h.get('echo_signed_constant'))} → {_f(h.get('echo_signed_jitter'))}",
                _f(h.get("echo_moved")),
                f"{_f(h.get('shift_signed_constant'))} → {_f(h.get('shift_signed_jitter'))}",
                _f(h.get("shift_moved")),
            ]
        )
    return header, out


def _shades(method: str, n: int) -> list[str]:
    """``n`` shades of the method's colour, full for the first (no loss), lighter after."""
    base = style.colour(method)
    rgb = [int(base[i : i + 2], 16) for i in (1, 3, 5)]
    out = []
    for i in range(n):
        f = 0.0 if n == 1 else 0.62 * i / (n - 1)
        out.append("#" + "".join(f"{round(c + (255 - c) * f):02x}" for c in rgb))
    return out


def figure(
    rows: Sequence[Mapping[str, Any]],
    png: Path,
    vector: Path | None = None,
    dpi: int = 300,
    share_y: bool = True,
) -> None:
    """Median APE (pooled over axes and k0: the median of the cell medians) against delay.

    One panel per method (rows) × jitter (columns); a line per loss rate (the
    method's colour, lighter with more loss, no loss drawn on top) and observer
    (echo solid with dots, shift dashed with crosses, offset a little in delay so
    both show); vertical bars: the median of the cells' quartiles. Each row has a
    legend of its own colours; the vertical axis is shared along a row.
    """
    # matplotlib loads when a figure is drawn, not when the module is imported.
    from matplotlib.lines import Line2D

    methods = [m for m in METHODS if any(r["method"] == m for r in rows)]
    jitters = sorted({r["jitter_sd_s"] for r in rows})
    losses = sorted({r["loss_rate"] for r in rows})
    observers = [o for o in OBSERVERS if any(r["observer"] == o for r in rows)]
    # (method, jitter, loss, observer, delay) -> (median, q1, q3) of each cell
    pooled: dict[tuple[str, float, float, str, float], list[tuple[float, float, float]]] = (
        defaultdict(list)
    )
    for r in rows:
        pooled[(r["method"], r["jitter_sd_s"], r["loss_rate"], r["observer"], r["delay_s"])].append(
            (r["median_ape_pct"], r["q1_ape_pct"], r["q3_ape_pct"])
        )
    delays = sorted({r["delay_s"] for r in rows})
    step = (max(delays) - min(delays)) * 1e3 / 60 if len(delays) > 1 else 1.0
    styles = {"echo": ("-", "o", -step), "shift": ("--", "x", step)}
    legend_w = 1.25
    with style_rc():
        fig = style.grid_figure(
            2.0 * len(jitters) + 0.6 + legend_w,
            1.75 * len(methods) + 0.6,
            style.Margins(
                left=0.5, right=0.1 + legend_w, bottom=0.42, top=0.3, wspace=0.3, hspace=0.42
            ),
            len(methods),
            len(jitters),
        )
        for i, method in enumerate(methods):
            shades = _shades(method, len(losses))
            row_axes: list[Any] = []
            for j, jitter in enumerate(jitters):
                ax = fig.add_subplot(
                    len(methods),
                    len(jitters),
                    i * len(jitters) + j + 1,
                    sharey=row_axes[0] if (row_axes and share_y) else None,
                )
                row_axes.append(ax)
                for li in reversed(range(len(losses))):  # no loss drawn last, on top
                    loss = losses[li]
                    for obs in observers:
                        ls, marker, dx = styles.get(obs, ("-.", "s", 0.0))
                        pts = sorted(
                            (d, v)
                            for (m, jj, ll, o, d), v in pooled.items()
                            if m == method and jj == jitter and ll == loss and o == obs
                        )
                        if not pts:
                            continue
                        xs = np.array([d * 1e3 + dx for d, _ in pts])
                        mid = np.array([np.median([c[0] for c in v]) for _, v in pts])
                        q1 = np.array([np.median([c[1] for c in v]) for _, v in pts])
                        q3 = np.array([np.median([c[2] for c in v]) for _, v in pts])
                        colour = shades[li]
                        ax.vlines(
                            xs,
                            q1,
                            q3,
                            color=colour,
                            linewidth=0.6,
                            alpha=0.8,
                            zorder=2 + (len(losses) - li),
                        )
                        ax.plot(
                            xs,
                            mid,
                            ls=ls,
                            marker=marker,
                            ms=2.6,
                            lw=0.9 if li else 1.2,
                            color=colour,
                            zorder=3 + (len(losses) - li),
                        )
                ax.set_title(f"{style.label(method)}, jitter {jitter * 1e3:g} ms", pad=3)
                ax.grid(True, linewidth=0.3, alpha=0.5)
                ax.set_xticks([d * 1e3 for d in delays])
                if i == len(methods) - 1:
                    ax.set_xlabel("base one-way delay (ms)")
                if j == 0:
                    ax.set_ylabel("median APE (%)")
                elif share_y:
                    ax.tick_params(labelleft=False)
            handles = [
                Line2D([], [], color=shades[li], lw=1.2, label=f"loss {loss * 100:g} %")
                for li, loss in enumerate(losses)
            ]
            handles += [
                Line2D(
                    [],
                    [],
                    color="0.3",
                    ls=styles.get(o, ("-.", "s", 0))[0],
                    marker=styles.get(o, ("-.", "s", 0))[1],
                    ms=2.6,
                    label=o,
                )
                for o in observers
            ]
            handles.append(Line2D([], [], color="0.3", lw=0.6, label="quartiles"))
            row_axes[-1].legend(
                handles=handles,
                frameon=False,
                fontsize=5.5,
                loc="center left",
                bbox_to_anchor=(1.04, 0.5),
                handlelength=1.8,
                borderaxespad=0.0,
            )
        style.save(fig, png, vector, dpi)


def style_rc() -> Any:
    """The report's matplotlib rc settings as a context manager."""
    return style.rc_context()
