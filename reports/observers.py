"""Observers of the same simulated trials: which there are, and how they compare (paired).

The network protocol writes every simulated trial once per observer (``echo``:
the novice's echo of the expert sample it used; ``shift``: a fixed shift by the
base round trip), so two rows of the results are two views of one trial. They
are never pooled: each observer gets its own report, and the observers are
compared with the Wilcoxon signed-rank test paired by simulated trial (through
:func:`dsest.stats.compare.method_tests`, whose paired test pairs by
``trial_id``; here the pair key is the simulated trial).
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import polars as pl

from dsest.dataset import LOCAL_ID
from dsest.estimators.methods import METHODS
from dsest.reports import style
from dsest.reports.tables import fmt_k0, fmt_num, fmt_p, fmt_s, p_cell
from dsest.stats.compare import SIGNED_RANK, STATS_SCHEMA, Family, holm_table, method_tests
from dsest.stats.summary import CONDITION

__all__ = [
    "DESCRIPTION",
    "PAIR_KEYS",
    "claims_by_observer",
    "observer_rows",
    "observer_tests",
    "observers_in",
    "pair_ids",
]

#: Columns that, with the condition, identify the simulated trial behind an observer's row.
PAIR_KEYS: tuple[str, ...] = ("repeat", "jitter_sd_s", "loss_rate")

DESCRIPTION = (
    "For each condition and method, the APE with the shift observer against the "
    "echo observer on the same simulated trials (Wilcoxon signed-rank test, two-"
    "sided, paired by trial; V: sum of the ranks of the positive differences shift − "
    "echo; n: pairs with a non-zero difference). Bold: p < {alpha:g}. Negative r: "
    "shift has the lower APE."
)

_SCHEMA = {
    "axis": pl.String,
    "k0_nominal": pl.Float64,
    "delay_s": pl.Float64,
    "method": pl.String,
    "observer_a": pl.String,
    "observer_b": pl.String,
    **STATS_SCHEMA,
}


def observers_in(results: pl.DataFrame) -> list[str]:
    """The observers of the results (sorted, ``echo`` first), [] without an observer column."""
    if "observer" not in results.columns:
        return []
    values = {v for v in results["observer"].unique().to_list() if v is not None}
    return sorted(values, key=lambda v: (v != "echo", v))


def pair_ids(results: pl.DataFrame) -> pl.Expr:
    """An expression naming each row's simulated trial: its trial id without the observer
    suffix (``…-echo`` → ``…``) when it has one, else its condition and pair keys (and,
    read from a dataset, its partition)."""
    suffix = pl.lit("-") + pl.col("observer")
    stripped = (
        pl.when(pl.col("trial_id").str.ends_with(suffix))
        .then(pl.col("trial_id").str.strip_suffix(suffix))
        .otherwise(None)
    )
    keys = [c for c in (*CONDITION, *PAIR_KEYS) if c in results.columns]
    parts = [pl.col(c).cast(pl.String).fill_null("∅") for c in keys]
    if LOCAL_ID in results.columns:  # a dataset: the trial's partition is part of it
        parts.insert(
            0,
            pl.col("trial_id").str.slice(
                0, pl.col("trial_id").str.len_chars() - pl.col(LOCAL_ID).str.len_chars()
            ),
        )
    fallback = pl.concat_str(parts, separator="|")
    return pl.coalesce(stripped, fallback)


def observer_tests(results: pl.DataFrame, alpha: float = 0.05) -> Family:
    """Per condition x method, each other observer against the first, paired by trial.

    ``results``: one row per trial x method with ``observer`` and ``ape_pct`` (%).
    Returns a Family whose table has the columns of :data:`_SCHEMA`; Holm is over
    all the rows. A simulated trial that appears twice for one observer is refused
    (ValueError): it would be counted twice.
    """
    observers = observers_in(results)
    frame = results.filter(pl.col("observer").is_not_null()).with_columns(
        pair_ids(results).alias("_pair")
    )
    dup = frame.group_by("_pair", "observer", "method").len().filter(pl.col("len") > 1)
    if dup.height:
        raise ValueError(
            f"simulated trial {dup['_pair'][0]!r} appears {dup['len'][0]} times "
            f"for observer {dup['observer'][0]!r}"
        )
    rows: list[dict[str, Any]] = []
    notes: list[str] = []
    if len(observers) < 2:
        return Family(pl.DataFrame(schema=_SCHEMA), SIGNED_RANK, notes)
    first = observers[0]
    methods = [m for m in METHODS if m in set(frame["method"].to_list())]
    for other in observers[1:]:
        for m in methods:
            sub = frame.filter((pl.col("method") == m) & pl.col("observer").is_in([first, other]))
            as_methods = sub.with_columns(
                pl.col("_pair").alias("trial_id"), pl.col("observer").alias("method")
            )
            fam = method_tests(as_methods, SIGNED_RANK, pairs=((other, first),), alpha=alpha)
            notes += [
                f"{style.label(m)}, {other} vs {first}: {n}"
                for n in fam.notes
                if "results hold only" not in n
            ]
            for r in fam.table.iter_rows(named=True):
                rows.append(
                    {
                        **{c: r[c] for c in CONDITION},
                        "method": m,
                        "observer_a": other,
                        "observer_b": first,
                        **{c: r[c] for c in STATS_SCHEMA if c != "p_holm"},
                    }
                )
    return Family(holm_table(rows, _SCHEMA), SIGNED_RANK, notes)


def observer_rows(table: pl.DataFrame, alpha: float) -> tuple[list[str], list[list[str]]]:
    """The observer comparisons for people."""
    header = [
        "Axis",
        "K0 (N/m)",
        "δ (s)",
        "Method",
        "a vs b",
        "pairs",
        "V",
        "p",
        "p (Holm)",
        "effect r",
        "median APE % (a / b)",
    ]
    rows = []
    for r in table.iter_rows(named=True):
        rows.append(
            [
                str(r["axis"]).upper(),
                fmt_k0(r["k0_nominal"]),
                fmt_s(r["delay_s"]),
                style.label(r["method"]),
                f"{r['observer_a']} vs {r['observer_b']}",
                str(r["n_a"]),
                fmt_num(r["u"], 4),
                p_cell(r["p_value"], alpha),
                fmt_p(r["p_holm"]),
                fmt_num(r["effect_size"], 2),
                f"{_pct(r['median_a'])} / {_pct(r['median_b'])}",
            ]
        )
    return header, rows


def _pct(x: float | None) -> str:
    return "–" if x is None else f"{x:.1f}"


def claims_by_observer(reports: Sequence[Any]) -> tuple[list[str], list[list[str]]]:
    """A table: one row per claim, one column per observer report (its verdict)."""
    header = ["Claim", *[f"{r.observer}" for r in reports]]
    rows: list[list[str]] = []
    if not reports:
        return header, rows
    for i, c in enumerate(reports[0].claims):
        rows.append(
            [
                f"{c.key}: {c.title}",
                *[f"{r.claims[i].verdict} ({r.claims[i].holds})" for r in reports],
            ]
        )
    return header, rows
