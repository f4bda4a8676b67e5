"""A sweep's results table and summary.md, from its parts (docs/sweeps.md, Outputs).

The results table has one row per configuration x condition x method, the configuration's
index and swept values in front (:func:`results_frame`); a configuration that failed has
one row with status ``failed`` and the simulator's message. summary.md
(:func:`summary_markdown`) says how many failed and names each with its reason
(:func:`failure_reason`).
"""

from __future__ import annotations

import json
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import polars as pl

from dsest.jobs.sweep_parts import PART_SCHEMA, Configuration, existing_parts
from dsest.jobs.sweep_spec import SweepSpec
from dsest.reports.tables import md_table
from dsest.stats.sweep_summary import markdown_table

RESULTS = "results.parquet"
SUMMARY_CSV, SUMMARY_MD = "summary.csv", "summary.md"
#: Failed configurations summary.md lists one by one (the others: results.parquet).
MAX_LISTED_FAILURES = 100


def results_frame(
    spec: SweepSpec, configs: Sequence[Configuration], parts_dir: Path
) -> pl.DataFrame:
    """The rows of this sweep's configurations, from the parts, with the configuration
    index and its swept values in front (one row per configuration x condition x method;
    one row with status ``failed`` for a configuration that failed)."""
    parts = existing_parts(parts_dir)
    wanted = {c.digest: c for c in configs}
    frames = []
    for path, digests in parts.items():
        if wanted.keys() & set(digests):
            frames.append(pl.read_parquet(path))
    empty = pl.from_arrow(PART_SCHEMA.empty_table())
    assert isinstance(empty, pl.DataFrame)  # a table gives a frame, not a series
    rows = (
        pl.concat(frames, how="vertical_relaxed") if frames else pl.DataFrame(schema=empty.schema)
    )
    rows = rows.filter(pl.col("config_hash").is_in(list(wanted)))
    keys = key_frame(spec, configs)
    joined = keys.join(rows, on="config_hash", how="inner", maintain_order="left")
    return joined.unique(
        subset=["config", "axis", "k0_nominal", "delay_s", "method"],
        keep="first",
        maintain_order=True,
    )


def key_frame(spec: SweepSpec, configs: Sequence[Configuration]) -> pl.DataFrame:
    """One row per configuration: ``config`` (index), each swept key as a column (numbers
    as float64, integers as int64, booleans, text; a list level as its JSON text), a named
    linked group's label, and ``config_hash``."""
    data: dict[str, Any] = {"config": [c.index for c in configs]}
    for i, key in enumerate(spec.keys):
        data[key] = _column([c.values[i] for c in configs])
    for f in spec.factors:
        if f.name:
            data[f.name] = pl.Series(
                [spec.labels(c.index)[f.name] for c in configs], dtype=pl.String
            )
    data["config_hash"] = [c.digest for c in configs]
    return pl.DataFrame(data, strict=False)


def _column(values: list[Any]) -> pl.Series:
    if all(isinstance(v, bool) for v in values):
        return pl.Series(values, dtype=pl.Boolean)
    if all(isinstance(v, int) and not isinstance(v, bool) for v in values):
        return pl.Series(values, dtype=pl.Int64)
    if all(isinstance(v, int | float) and not isinstance(v, bool) for v in values):
        return pl.Series([float(v) for v in values], dtype=pl.Float64)
    return pl.Series([v if isinstance(v, str) else json.dumps(v) for v in values], dtype=pl.String)


def failure_reason(message: str | None) -> str:
    """A failed configuration's reason in a word or two, from its message: ``unstable``
    (the dyad diverges), ``too stiff to simulate``, ``no excitation``, ``fit not finite``,
    else the message's first clause."""
    text = (message or "").strip()
    lower = text.lower()
    if "diverge" in lower or "unstable" in lower or "non-finite" in lower:
        return "unstable"
    if "too stiff" in lower:
        return "too stiff to simulate"
    if "excitation" in lower or "collinear" in lower:
        return "no excitation"
    if "not finite" in lower or "overflow" in lower:
        return "fit not finite"
    first = text.split(":")[0].split(";")[0].split(" (")[0].strip()
    return (first[:40] + "…" if len(first) > 40 else first) or "failed"


def summary_rows(results: pl.DataFrame, methods: Sequence[str]) -> pl.DataFrame:
    """The rows the summary and the figures are made of: every ``ok`` row, and for each
    failed configuration one row per method with its ``reason`` (:func:`failure_reason`)
    and no APE, so that it counts at its levels (``failed``, ``status``) and is drawn."""
    ok = results.filter(pl.col("status") == "ok").with_columns(
        pl.lit(None, pl.String).alias("reason")
    )
    failed = results.filter(pl.col("status") == "failed")
    if failed.height == 0:
        return ok
    reasons = failed.with_columns(
        pl.col("error").map_elements(failure_reason, return_dtype=pl.String).alias("reason")
    ).drop("method")
    expanded = reasons.join(
        pl.DataFrame({"method": list(methods)}, schema={"method": pl.String}), how="cross"
    )
    return pl.concat([ok, expanded.select(ok.columns)], how="vertical_relaxed")


def _cell(value: Any) -> str:
    """A swept value or a message in one table cell (``|`` is escaped by the table)."""
    if isinstance(value, float):
        return f"{value:g}"
    return "" if value is None else str(value).replace("\n", " ")


def summary_markdown(spec: SweepSpec, table: pl.DataFrame, failed: pl.DataFrame, total: int) -> str:
    """summary.md: a line saying how many configurations failed (when any did), the
    tables of :func:`dsest.stats.sweep_summary.markdown_table` (with each level's
    ``status``) and a section naming every failed configuration (its swept values, the
    reason and the message; the first :data:`MAX_LISTED_FAILURES`)."""
    if failed.height == 0:
        return markdown_table(table)
    rows = [
        [
            str(r["config"]),
            *(_cell(r[k]) for k in spec.summary_keys),
            failure_reason(r["error"]),
            _cell(r["error"]),
        ]
        for r in failed.head(MAX_LISTED_FAILURES).iter_rows(named=True)
    ]
    lines = [
        f"**{failed.height} of {total} configurations failed** and are not in the "
        'medians below: the status column says at which levels, "Failed '
        'configurations" at the end names them.',
        "",
        markdown_table(table),
        "### Failed configurations",
        "",
        md_table(["config", *spec.summary_keys, "reason", "message"], rows),
    ]
    if failed.height > MAX_LISTED_FAILURES:
        lines += [
            "",
            f"… and {failed.height - MAX_LISTED_FAILURES} more: status 'failed' in {RESULTS}.",
        ]
    return "\n".join(lines) + "\n"


__all__ = [
    "MAX_LISTED_FAILURES",
    "RESULTS",
    "SUMMARY_CSV",
    "SUMMARY_MD",
    "failure_reason",
    "key_frame",
    "results_frame",
    "summary_markdown",
    "summary_rows",
]
