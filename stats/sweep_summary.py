"""A sweep's summary: the APE per method over each swept parameter's levels.

Input: a sweep's results rows (one per configuration x condition x method, with each
configuration's ``ape_median`` and ``signed_median`` in %, and one column per swept key).
For each swept key and each of its levels, the rows at that level (all the other keys'
levels and the conditions pooled) give the median and quartiles of the configurations'
median APE and the median of their median signed error. A numeric key with more than
:data:`MAX_LEVELS` distinct values (a random sample) is cut into :data:`BINS` bins of
equal counts (quantiles of its values). Quantiles are linear (numpy's default).

A configuration that failed (the simulator refused it, its fits had no excitation) has
rows with a ``reason`` and no APE: it counts among the level's ``configurations`` and
``failed``, never in the medians, and the level's ``status`` says so (``ok``, ``failed
(unstable)`` when every configuration at the level failed, ``1 of 2 failed (unstable)``).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import polars as pl

from dsest.stats.summary import method_order

__all__ = [
    "BINS",
    "MARGINAL_COLUMNS",
    "MAX_LEVELS",
    "is_numeric",
    "level_bins",
    "level_status",
    "marginal_summary",
    "markdown_table",
]

#: Distinct values up to which each value of a swept key is its own level.
MAX_LEVELS = 12
#: Bins of a numeric key with more distinct values (equal counts).
BINS = 10
#: Columns of summary.csv: APE and signed error in %.
MARGINAL_COLUMNS = (
    "parameter",
    "level",
    "level_low",
    "level_high",
    "configurations",
    "method",
    "rows",
    "ape_median",
    "ape_q1",
    "ape_q3",
    "signed_median",
    "failed",
    "status",
)


def is_numeric(series: pl.Series) -> bool:
    """Whether a swept key's column holds numbers (not booleans, not text)."""
    return series.dtype.is_numeric()


def level_bins(values: pl.Series) -> tuple[pl.Series, pl.Series, pl.Series]:
    """The level of each value of a swept key: (label, low, high).

    Few distinct values (:data:`MAX_LEVELS` or fewer), or text: the value itself (low =
    high = the value for numbers, null for text). More numeric values: :data:`BINS`
    quantile bins, labelled ``[low, high]`` (``%.4g``), each value in the first bin whose
    upper edge is at or above it.
    """
    distinct = values.drop_nulls().unique()
    if not is_numeric(values):
        text = values.cast(pl.String)
        none = pl.Series([None] * len(values), dtype=pl.Float64)
        return text, none, none
    numbers = values.cast(pl.Float64)
    if distinct.len() <= MAX_LEVELS:
        return numbers.map_elements(lambda v: f"{v:g}", return_dtype=pl.String), numbers, numbers
    edges = np.unique(np.quantile(numbers.to_numpy(), np.linspace(0, 1, BINS + 1)))
    index = np.clip(np.searchsorted(edges, numbers.to_numpy(), side="left") - 1, 0, len(edges) - 2)
    low, high = edges[index], edges[index + 1]
    labels = [f"[{lo:.4g}, {hi:.4g}]" for lo, hi in zip(low, high, strict=True)]
    return (
        pl.Series(labels, dtype=pl.String),
        pl.Series(low, dtype=pl.Float64),
        pl.Series(high, dtype=pl.Float64),
    )


def level_status(configurations: int, failed: int, reasons: Sequence[str]) -> str:
    """A level's ``status``: ``ok``, ``failed (REASONS)`` when all its configurations
    failed, ``FAILED of CONFIGURATIONS failed (REASONS)`` when some did."""
    if not failed:
        return "ok"
    why = f" ({'; '.join(sorted(set(reasons)))})" if reasons else ""
    return (
        f"failed{why}"
        if failed >= configurations
        else (f"{failed} of {configurations} failed{why}")
    )


def marginal_summary(rows: pl.DataFrame, keys: Sequence[str]) -> pl.DataFrame:
    """summary.csv: per swept key x level x method, the configurations and rows at that
    level, the median and quartiles of their ``ape_median`` and the median of their
    ``signed_median`` (%), the configurations that failed and the level's ``status``
    (:func:`level_status`; a failed configuration's rows carry its ``reason``). Levels in
    order of value (numbers) or first appearance (text)."""
    frames = []
    if "reason" not in rows.columns:
        rows = rows.with_columns(pl.lit(None, pl.String).alias("reason"))
    for key in keys:
        label, low, high = (
            level_bins(rows[key])
            if rows.height
            else (
                pl.Series([], dtype=pl.String),
                pl.Series([], dtype=pl.Float64),
                pl.Series([], dtype=pl.Float64),
            )
        )
        frame = rows.select(
            "config", "method", "ape_median", "signed_median", "reason"
        ).with_columns(
            label.alias("level"),
            low.alias("level_low"),
            high.alias("level_high"),
            pl.lit(key).alias("parameter"),
            pl.int_range(pl.len()).alias("_first"),
        )
        ape = pl.col("ape_median").drop_nulls()
        failing = pl.col("reason").is_not_null()
        agg = frame.group_by("parameter", "level", "method").agg(
            pl.col("level_low").first(),
            pl.col("level_high").first(),
            pl.col("config").n_unique().cast(pl.Int64).alias("configurations"),
            ape.len().cast(pl.Int64).alias("rows"),
            ape.median().alias("ape_median"),
            ape.quantile(0.25, interpolation="linear").alias("ape_q1"),
            ape.quantile(0.75, interpolation="linear").alias("ape_q3"),
            pl.col("signed_median").drop_nulls().median().alias("signed_median"),
            pl.col("config").filter(failing).n_unique().cast(pl.Int64).alias("failed"),
            pl.col("reason").drop_nulls().unique().sort().alias("_reasons"),
            pl.col("_first").min(),
        )
        agg = agg.with_columns(
            pl.struct("configurations", "failed", "_reasons")
            .map_elements(
                lambda r: level_status(r["configurations"], r["failed"], r["_reasons"]),
                return_dtype=pl.String,
            )
            .alias("status")
        )
        order = "level_low" if is_numeric(rows[key]) else "_first"
        frames.append(
            agg.sort([order, method_order(pl.col("method"))], nulls_last=True).select(
                MARGINAL_COLUMNS
            )
        )
    if not frames:
        return pl.DataFrame(schema={c: pl.String for c in MARGINAL_COLUMNS})
    return pl.concat(frames, how="vertical_relaxed")


def markdown_table(summary: pl.DataFrame) -> str:
    """summary.md: one Markdown table per swept key, a row per level, a column per method
    (median APE %, with the quartiles), as docs and notes quote it."""
    out: list[str] = []
    for (key,), part in summary.group_by("parameter", maintain_order=True):
        methods = part["method"].unique(maintain_order=True).to_list()
        out.append(f"### {key}\n")
        status = "status" in part.columns
        out.append(
            "| "
            + " | ".join(
                [
                    str(key),
                    "configurations",
                    *[f"{m} median APE % [q1, q3]" for m in methods],
                    *(["status"] if status else []),
                ]
            )
            + " |"
        )
        out.append("|" + "---|" * (2 + len(methods) + status))
        for (level,), rows in part.group_by("level", maintain_order=True):
            cells = [str(level), str(rows["configurations"].max())]
            for m in methods:
                r = rows.filter(pl.col("method") == m)
                if r.height == 0 or r["ape_median"][0] is None:
                    cells.append("–")
                else:
                    cells.append(
                        f"{r['ape_median'][0]:.2f} [{r['ape_q1'][0]:.2f}, {r['ape_q3'][0]:.2f}]"
                    )
            if status:
                cells.append(str(rows["status"][0]))
            out.append("| " + " | ".join(cells) + " |")
        out.append("")
    return "\n".join(out)
