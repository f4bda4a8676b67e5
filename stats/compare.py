"""The two families of Wilcoxon tests of the report, as polars frames (docs/report.md).

* Methods family (``wilcoxon_methods.csv``): within each condition
  (axis x k0 x delay), ols vs naive, nwls vs naive and nwls vs ols.
* Delays family (``wilcoxon_delays.csv``): within each axis x k0 x method, every
  pair of delays ``delay_a < delay_b``.

Each test compares the per-trial APE (%) of two groups; ``u`` is the statistic
of group a, ``effect_size`` the rank-biserial correlation (negative when group a
has the lower APE), ``p_holm`` Holm's adjustment over the whole family (one
family per file, the tests not performed left out). A group with fewer than
:data:`MIN_N` trials with an APE gets no test: its row has null statistics and
a note says why.

The methods family can use the paired signed-rank test instead (``test =
"signed-rank"``): the three estimators see the same trials, so the APEs pair by
``trial_id``; ``u`` is then V and ``n_a = n_b`` the number of pairs with a
non-zero difference. The delays family compares different trials and is always
the rank-sum test.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import polars as pl

from dsest.estimators.methods import METHODS
from dsest.stats import ranktests
from dsest.stats.holm import holm
from dsest.stats.summary import CONDITION

__all__ = [
    "DELAYS_SCHEMA",
    "Family",
    "METHODS_SCHEMA",
    "METHOD_PAIRS",
    "MIN_N",
    "RANK_SUM",
    "SIGNED_RANK",
    "STATS_SCHEMA",
    "TESTS",
    "condition_label",
    "delay_tests",
    "holm_table",
    "method_tests",
]

RANK_SUM, SIGNED_RANK = "rank-sum", "signed-rank"
TESTS: tuple[str, ...] = (RANK_SUM, SIGNED_RANK)

#: Method pairs of the methods family, (method_a, method_b).
METHOD_PAIRS: tuple[tuple[str, str], ...] = (("ols", "naive"), ("nwls", "naive"), ("nwls", "ols"))

#: Fewest trials per group (or pairs) for a test.
MIN_N = 2

#: The statistics columns of a table of tests (after its own key columns): the group sizes,
#: the statistic, p, Holm's p, the effect size and the groups' median APE (%).
STATS_SCHEMA = {
    "n_a": pl.Int64,
    "n_b": pl.Int64,
    "u": pl.Float64,
    "p_value": pl.Float64,
    "p_holm": pl.Float64,
    "effect_size": pl.Float64,
    "median_a": pl.Float64,
    "median_b": pl.Float64,
}
METHODS_SCHEMA = {
    "axis": pl.String,
    "k0_nominal": pl.Float64,
    "delay_s": pl.Float64,
    "method_a": pl.String,
    "method_b": pl.String,
    **STATS_SCHEMA,
}
DELAYS_SCHEMA = {
    "axis": pl.String,
    "k0_nominal": pl.Float64,
    "method": pl.String,
    "delay_a_s": pl.Float64,
    "delay_b_s": pl.Float64,
    **STATS_SCHEMA,
}


@dataclass
class Family:
    """One family of tests: the table (one row per comparison) and the notes about it."""

    table: pl.DataFrame
    test: str
    notes: list[str] = field(default_factory=list)

    @property
    def tested(self) -> int:
        """Number of comparisons with a p-value."""
        return int(self.table["p_value"].is_not_null().sum())


def condition_label(axis: str | None, k0: float | None, delay_s: float | None = None) -> str:
    """Human label of a condition, e.g. ``X axis, K0 = 60 N/m, δ = 80 ms``."""
    parts = [f"{str(axis).upper()} axis"]
    parts.append("K0 n/a" if k0 is None else f"K0 = {k0:g} N/m")
    if delay_s is not None:
        parts.append(f"δ = {delay_s * 1000:g} ms")
    return ", ".join(parts)


def _median(values: np.ndarray) -> float | None:
    return float(np.median(values)) if values.size else None


def _stats_row(a: np.ndarray, b: np.ndarray, test: str) -> dict[str, Any]:
    if test == SIGNED_RANK:
        res = ranktests.signed_rank(a, b)
    else:
        res = ranktests.rank_sum(a, b)
    return {
        "n_a": res.n_a,
        "n_b": res.n_b,
        "u": res.statistic,
        "p_value": res.p_value,
        "effect_size": res.effect_size,
    }


def _empty_stats(n_a: int, n_b: int, a: np.ndarray, b: np.ndarray) -> dict[str, Any]:
    return {
        "n_a": n_a,
        "n_b": n_b,
        "u": None,
        "p_value": None,
        "effect_size": None,
        "median_a": _median(a),
        "median_b": _median(b),
    }


def holm_table(rows: list[dict[str, Any]], schema: Mapping[str, type[pl.DataType]]) -> pl.DataFrame:
    """``rows`` (dicts with a ``p_value``, None for a test not performed) as one family of
    tests: each row gets ``p_holm``, Holm's adjustment over all the rows (in place), and the
    rows become a frame of ``schema`` (an empty one without rows)."""
    adjusted = holm([r["p_value"] for r in rows])
    for row, p in zip(rows, adjusted, strict=True):
        row["p_holm"] = p
    return pl.DataFrame(rows, schema=schema, orient="row") if rows else pl.DataFrame(schema=schema)


def _ape_by_trial(frame: pl.DataFrame) -> dict[str, float]:
    sub = frame.filter(pl.col("ape_pct").is_not_null())
    return dict(zip(sub["trial_id"].to_list(), sub["ape_pct"].to_list(), strict=True))


def _power_note(label: str, what: str, n_a: int, n_b: int, test: str, alpha: float) -> str | None:
    floor = (
        ranktests.min_exact_p_paired(n_a)
        if test == SIGNED_RANK
        else ranktests.min_exact_p(n_a, n_b)
    )
    if floor >= alpha:
        sizes = f"{n_a} pairs" if test == SIGNED_RANK else f"n = {n_a} vs {n_b}"
        return (
            f"{label}: {what}: with {sizes} the smallest possible p is {floor:.3g}, "
            f"so p < {alpha:g} cannot be reached"
        )
    return None


def _conditions(results: pl.DataFrame, keys: Sequence[str]) -> list[tuple[Any, ...]]:
    cond = results.select(list(keys)).unique()
    cond = cond.sort(list(keys), nulls_last=True)
    return list(cond.iter_rows())


def _select(results: pl.DataFrame, keys: Sequence[str], values: Sequence[Any]) -> pl.DataFrame:
    expr = pl.lit(True)
    for k, v in zip(keys, values, strict=True):
        expr = expr & (pl.col(k).is_null() if v is None else pl.col(k) == v)
    return results.filter(expr)


def method_tests(
    results: pl.DataFrame,
    test: str = RANK_SUM,
    pairs: Sequence[tuple[str, str]] = METHOD_PAIRS,
    alpha: float = 0.05,
) -> Family:
    """The methods family: within each condition, every pair of ``pairs`` present.

    ``results`` holds one row per trial x method with the CONDITION columns,
    ``trial_id``, ``method`` and ``ape_pct`` (%). Pairs whose methods are both
    absent from the data are left out; a pair with one method missing or too
    few trials gets a row without statistics and a note.
    """
    if test not in TESTS:
        raise ValueError(f"unknown test {test!r}; expected one of {', '.join(TESTS)}")
    present = set(results["method"].unique().to_list())
    all_pairs = list(pairs)
    pairs = [p for p in pairs if p[0] in present and p[1] in present]
    rows: list[dict[str, Any]] = []
    notes: list[str] = []
    if len(pairs) < len(all_pairs):
        missing = [f"{a} vs {b}" for a, b in all_pairs if (a, b) not in pairs]
        notes.append(
            f"the results hold only {', '.join(m for m in METHODS if m in present)}: "
            f"no {', '.join(missing)} comparison"
        )
    for cond in _conditions(results, CONDITION):
        frame = _select(results, CONDITION, cond)
        label = condition_label(*cond)
        by_method = {m: _ape_by_trial(frame.filter(pl.col("method") == m)) for m in present}
        untested: list[str] = []
        for ma, mb in pairs:
            key = dict(zip(CONDITION, cond, strict=True)) | {"method_a": ma, "method_b": mb}
            ga, gb = by_method[ma], by_method[mb]
            if test == SIGNED_RANK:
                common = sorted(set(ga) & set(gb))
                a = np.array([ga[t] for t in common], dtype=float)
                b = np.array([gb[t] for t in common], dtype=float)
                enough = len(common) >= MIN_N
                if enough and len(common) < max(len(ga), len(gb)):
                    notes.append(
                        f"{label}: {ma} vs {mb}: paired on the {len(common)} trials "
                        f"with an APE for both"
                    )
                if not enough:
                    untested.append(f"{ma} vs {mb}: {len(common)} paired trial(s)")
            else:
                a = np.array(list(ga.values()), dtype=float)
                b = np.array(list(gb.values()), dtype=float)
                enough = a.size >= MIN_N and b.size >= MIN_N
                if not enough:
                    untested.append(f"{ma} vs {mb}: {a.size} vs {b.size} trial(s)")
            if not enough:
                rows.append(key | _empty_stats(a.size, b.size, a, b))
                continue
            stats = _stats_row(a, b, test)
            rows.append(key | stats | {"median_a": _median(a), "median_b": _median(b)})
            note = _power_note(label, f"{ma} vs {mb}", stats["n_a"], stats["n_b"], test, alpha)
            if note:
                notes.append(note)
        if untested:
            notes.append(
                f"{label}: no test where a group has fewer than {MIN_N} trials with an "
                f"APE ({'; '.join(untested)})"
            )
    return Family(holm_table(rows, METHODS_SCHEMA), test, notes)


def delay_tests(results: pl.DataFrame, alpha: float = 0.05) -> Family:
    """The delays family: within each axis x k0 x method, every pair of delays (rank-sum).

    Rows are ordered by axis, k0, method (naive, ols, nwls), delay_a, delay_b.
    A condition with a single delay has no pair and gets a note.
    """
    rows: list[dict[str, Any]] = []
    notes: list[str] = []
    present = [m for m in METHODS if m in set(results["method"].unique().to_list())]
    present += sorted(set(results["method"].unique().to_list()) - set(present))
    for axis, k0 in _conditions(results, ("axis", "k0_nominal")):
        group = _select(results, ("axis", "k0_nominal"), (axis, k0))
        delays = sorted(set(group["delay_s"].to_list()))
        label = condition_label(axis, k0)
        if len(delays) < 2:
            notes.append(f"{label}: only one delay ({delays[0] * 1000:g} ms); no delay test")
            continue
        for method in present:
            sub = group.filter((pl.col("method") == method) & pl.col("ape_pct").is_not_null())
            if group.filter(pl.col("method") == method).height == 0:
                continue
            values = {d: sub.filter(pl.col("delay_s") == d)["ape_pct"].to_numpy() for d in delays}
            short = [d for d in delays if values[d].size < MIN_N]
            if short:
                notes.append(
                    f"{label}, {method}: fewer than {MIN_N} trials with an APE at "
                    f"{', '.join(f'{d * 1000:g} ms' for d in short)}; no delay test there"
                )
            for i, da in enumerate(delays):
                for db in delays[i + 1 :]:
                    a, b = values[da], values[db]
                    key = {
                        "axis": axis,
                        "k0_nominal": k0,
                        "method": method,
                        "delay_a_s": da,
                        "delay_b_s": db,
                    }
                    if a.size < MIN_N or b.size < MIN_N:
                        rows.append(key | _empty_stats(a.size, b.size, a, b))
                        continue
                    stats = _stats_row(a, b, RANK_SUM)
                    rows.append(key | stats | {"median_a": _median(a), "median_b": _median(b)})
                    note = _power_note(
                        f"{label}, {method}",
                        f"{da * 1000:g} vs {db * 1000:g} ms",
                        a.size,
                        b.size,
                        RANK_SUM,
                        alpha,
                    )
                    if note:
                        notes.append(note)
    return Family(holm_table(rows, DELAYS_SCHEMA), RANK_SUM, notes)
