"""The paper's six claims (C1–C6), checked on the report's test tables: one source for
``index.html``, ``summary.md`` and ``bench/claims.py`` (the README's claims table).

Each claim is checked with the paper's rule: two-sided Wilcoxon rank-sum test
(or the methods table's test), unadjusted p < alpha; each claim also says how
many of its decisive tests survive Holm's adjustment over their table.

C1. Naive APE grows with delay: in each axis x K0, the naive median APE rises
    strictly over the delays > 0 and every pair of those delays differs, p < alpha.
C2. NWLS beats naive at every delay > 0: lower median APE and p < alpha, per condition.
C3. NWLS is not significantly worse than naive at 0 ms, per condition (absence
    of a significant difference, not a proof of equivalence).
C4. OLS beats naive at the largest delay (> 0): lower median APE and p < alpha.
C5. OLS is worse than naive at 0 ms on the Y axis at K0 = 60 N/m, p < 0.01.
C6. The Y axis shows higher APE than X: for each method, Y's median APE is
    above X's in the same K0 x delay, by the Wilcoxon signed-rank test over the
    conditions (paired by condition, each condition once), p < alpha.

Verdicts: "supported" (every condition tested agrees), "partly supported" (some
do), "not supported" (none do), "not testable" (the data has no test for it).
``Claim.holds`` is the README's column: yes / no / agree/tested / not testable.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import polars as pl

from dsest.stats import ranktests
from dsest.stats.compare import condition_label

__all__ = [
    "C5_ALPHA",
    "METHOD_NAMES",
    "NOT_SUPPORTED",
    "PARTLY",
    "SUPPORTED",
    "UNTESTABLE",
    "Claim",
    "evaluate",
    "fmt_p",
    "label_of",
    "naive_grows_with_delay",
    "nwls_beats_naive_with_delay",
    "nwls_no_worse_without_delay",
    "ols_beats_naive_at_largest_delay",
    "ols_worse_at_zero_delay_y60",
    "verdict",
    "y_higher_than_x",
]

SUPPORTED, PARTLY, NOT_SUPPORTED, UNTESTABLE = (
    "supported",
    "partly supported",
    "not supported",
    "not testable",
)
#: C5's level, the paper's.
C5_ALPHA = 0.01
METHOD_NAMES = {"naive": "naive", "ols": "OLS", "nwls": "NWLS"}


@dataclass(frozen=True)
class Claim:
    """A claim: key (C1…), statement, the rule used, verdict, and the numbers behind it."""

    key: str
    title: str
    rule: str
    verdict: str
    text: str
    agree: int = 0
    tested: int = 0
    exceptions: list[str] = field(default_factory=list)

    @classmethod
    def untestable(cls, key: str, title: str, rule: str, text: str) -> Claim:
        """The claim ``key`` when the data cannot test it: ``text`` says why."""
        return cls(key, title, rule, UNTESTABLE, text)

    @property
    def holds(self) -> str:
        """yes / no / agree/tested / not testable."""
        if self.verdict == UNTESTABLE:
            return "not testable"
        if self.verdict == SUPPORTED:
            return "yes"
        return "no" if self.agree == 0 else f"{self.agree}/{self.tested}"


def fmt_p(p: float) -> str:
    """p for the claims' text: two significant digits."""
    return f"{p:.2g}"


def verdict(agree: int, tested: int) -> str:
    """The verdict of a claim that holds in ``agree`` of the ``tested`` conditions."""
    if tested == 0:
        return UNTESTABLE
    if agree == tested:
        return SUPPORTED
    return PARTLY if agree else NOT_SUPPORTED


def _tested(frame: pl.DataFrame) -> pl.DataFrame:
    return frame.filter(pl.col("p_value").is_not_null())


def _is(col: str, value: object) -> pl.Expr:
    return pl.col(col).is_null() if value is None else pl.col(col) == pl.lit(value)


def _short(axis: str, k0: float | None, delay: float | None = None) -> str:
    text = f"{axis}/{'n/a' if k0 is None else f'{k0:g}'}"
    return text if delay is None else f"{text}/{delay * 1000:g} ms"


def _holm_text(n_holm: int, n: int, alpha: float) -> str:
    return f" Holm: {n_holm} of these {n} decisive tests stay below {alpha:g}." if n else ""


def naive_grows_with_delay(delays: pl.DataFrame, alpha: float) -> Claim:
    """C1 from the delays table (method naive, delays > 0)."""
    title = "Naive APE grows with delay"
    rule = (
        f"in each axis × K0, the naive median APE rises over the delays > 0 and every pair "
        f"of them differs, p < {alpha:g}"
    )
    naive = delays.filter((pl.col("method") == "naive") & (pl.col("delay_a_s") > 0))
    agree = tested = n_holm = n_dec = 0
    parts, exceptions = [], []
    for axis, k0 in naive.select("axis", "k0_nominal").unique(maintain_order=True).rows():
        g = naive.filter(_is("axis", axis) & _is("k0_nominal", k0))
        if g.height == 0 or g["p_value"].null_count():
            continue
        tested += 1
        meds: dict[float, float] = {}
        for r in g.iter_rows(named=True):
            meds[r["delay_a_s"]] = r["median_a"]
            meds[r["delay_b_s"]] = r["median_b"]
        ordered = [meds[d] for d in sorted(meds)]
        rises = all(a < b for a, b in zip(ordered, ordered[1:], strict=False))
        worst = float(g["p_value"].cast(pl.Float64).max() or 0.0)  # type: ignore[arg-type]
        ok = rises and worst < alpha
        agree += ok
        n_dec += g.height if ok else 0
        n_holm += int((g["p_holm"] < alpha).sum()) if ok else 0
        label = _short(axis, k0)
        parts.append(
            f"{label}: "
            + " < ".join(f"{m:.1f}" for m in ordered)
            + f" (max p {fmt_p(worst)})"
            + ("" if ok else " — does not hold")
        )
        if not ok:
            exceptions.append(label)
    if tested == 0:
        return Claim.untestable(
            "C1",
            title,
            rule,
            "No axis × K0 has naive trials at two or more delays > 0 with at least 2 trials each.",
        )
    return Claim(
        "C1",
        title,
        rule,
        verdict(agree, tested),
        f"{agree} of {tested} axis × K0 groups (median APE %, by delay): "
        + "; ".join(parts)
        + "."
        + _holm_text(n_holm, n_dec, alpha),
        agree,
        tested,
        exceptions,
    )


def _pair(
    methods: pl.DataFrame,
    alpha: float,
    key: str,
    title: str,
    rule: str,
    method_a: str,
    where: pl.Expr,
    want: str,
    level: float | None = None,
) -> Claim:
    """A claim on ``method_a`` vs naive in the conditions ``where``: ``want`` is "better"
    (lower median and p < level), "not worse" (not: higher median and p < level) or
    "worse" (higher median and p < level)."""
    level = alpha if level is None else level
    rows = _tested(
        methods.filter((pl.col("method_a") == method_a) & (pl.col("method_b") == "naive") & where)
    )
    agree = n_holm = 0
    ok_items, exceptions = [], []
    name = METHOD_NAMES.get(method_a, method_a)
    for r in rows.iter_rows(named=True):
        lower = r["median_a"] < r["median_b"]
        higher = r["median_a"] > r["median_b"]
        sig = r["p_value"] < level
        ok = {"better": lower and sig, "not worse": not (higher and sig), "worse": higher and sig}[
            want
        ]
        item = (
            f"{_short(r['axis'], r['k0_nominal'], r['delay_s'])}: {name} "
            f"{r['median_a']:.1f} vs naive {r['median_b']:.1f} (p {fmt_p(r['p_value'])})"
        )
        if ok:
            agree += 1
            n_holm += int(want != "not worse" and r["p_holm"] < level)
            ok_items.append(item)
        else:
            exceptions.append(item)
    tested = rows.height
    if tested == 0:
        return Claim.untestable(
            key, title, rule, f"The data has no tested {name} vs naive comparison for it."
        )
    if want == "not worse":
        text = (
            f"{name} is not significantly worse in {agree} of {tested} conditions: "
            + "; ".join(ok_items + [f"{e} — worse" for e in exceptions])
            + ". Not finding a "
            "difference is not proof of equivalence."
        )
    else:
        text = (
            f"{agree} of {tested} conditions"
            + (": " + "; ".join(ok_items) if ok_items and len(ok_items) <= 4 else "")
            + ("; does not hold in: " + "; ".join(exceptions) if exceptions else "")
            + "."
            + _holm_text(n_holm, agree, level)
        )
    return Claim(key, title, rule, verdict(agree, tested), text, agree, tested, exceptions)


def nwls_beats_naive_with_delay(methods: pl.DataFrame, alpha: float) -> Claim:
    """C2 from the methods table."""
    return _pair(
        methods,
        alpha,
        "C2",
        "NWLS beats naive at every delay > 0",
        f"in every condition with δ > 0, NWLS has the lower median APE, p < {alpha:g}",
        "nwls",
        pl.col("delay_s") > 0,
        "better",
    )


def nwls_no_worse_without_delay(methods: pl.DataFrame, alpha: float) -> Claim:
    """C3 from the methods table."""
    return _pair(
        methods,
        alpha,
        "C3",
        "NWLS is not significantly worse than naive at 0 ms",
        f"in no δ = 0 condition is NWLS's median APE higher with p < {alpha:g}",
        "nwls",
        pl.col("delay_s") == 0,
        "not worse",
    )


def ols_beats_naive_at_largest_delay(methods: pl.DataFrame, alpha: float) -> Claim:
    """C4 from the methods table."""
    title = "OLS beats naive at the largest delay"
    tested = _tested(
        methods.filter((pl.col("method_a") == "ols") & (pl.col("method_b") == "naive"))
    )
    largest = tested["delay_s"].max() if tested.height else None
    if largest is None or not isinstance(largest, float) or largest <= 0:
        return Claim.untestable(
            "C4",
            title,
            f"at the largest delay > 0, OLS has the lower median APE, p < {alpha:g}",
            "The data has no tested OLS vs naive comparison at a delay > 0.",
        )
    return _pair(
        methods,
        alpha,
        "C4",
        f"OLS beats naive at the largest delay ({largest * 1000:g} ms)",
        f"at δ = {largest * 1000:g} ms (the largest), OLS "
        f"has the lower median APE, p < {alpha:g}, in every condition",
        "ols",
        pl.col("delay_s") == largest,
        "better",
    )


def ols_worse_at_zero_delay_y60(methods: pl.DataFrame, alpha: float) -> Claim:
    """C5 from the methods table: the one condition Y, 60 N/m, 0 ms, at p < 0.01."""
    return _pair(
        methods,
        alpha,
        "C5",
        "OLS is worse than naive at 0 ms, Y axis, 60 N/m",
        f"at Y, K0 = 60 N/m, δ = 0, OLS has the higher median APE, p < {C5_ALPHA:g}",
        "ols",
        (pl.col("axis") == "y") & (pl.col("k0_nominal") == 60.0) & (pl.col("delay_s") == 0),
        "worse",
        level=C5_ALPHA,
    )


def y_higher_than_x(results: pl.DataFrame, alpha: float) -> Claim:
    """C6 from the per-trial APE: per method, the median APE of Y against X in the same
    K0 x delay, signed-rank over the conditions (paired by condition, each once)."""
    title = "The Y axis shows higher APE than X"
    rule = (
        f"per method, Y's median APE is above X's in the same K0 × delay: Wilcoxon "
        f"signed-rank test over the conditions, paired by condition, p < {alpha:g}"
    )
    data = results.filter(pl.col("ape_pct").is_not_null())
    axes = set(data["axis"].unique().to_list())
    if not {"x", "y"} <= axes:
        return Claim.untestable("C6", title, rule, "The data does not have both axes.")
    med = data.group_by("axis", "k0_nominal", "delay_s", "method").agg(
        pl.col("ape_pct").median().alias("m")
    )
    wide = med.filter(pl.col("axis") == "y").join(
        med.filter(pl.col("axis") == "x"),
        on=["k0_nominal", "delay_s", "method"],
        suffix="_x",
        nulls_equal=True,
    )
    n = wide.height
    higher = int((wide["m"] > wide["m_x"]).sum())
    parts, exceptions = [], []
    agree = tested = 0
    for m in ("naive", "ols", "nwls"):
        pairs = wide.filter(pl.col("method") == m)
        if pairs.height < 2:
            continue
        y, x = pairs["m"].to_numpy(), pairs["m_x"].to_numpy()
        if not np.any(y != x):
            continue
        tested += 1
        p = ranktests.signed_rank(y, x).p_value
        up = int((y > x).sum())
        ok = up > pairs.height / 2 and p < alpha
        agree += ok
        parts.append(f"{METHOD_NAMES[m]} y > x in {up}/{pairs.height} (p {fmt_p(p)})")
        if not ok:
            exceptions.append(METHOD_NAMES[m])
    if tested == 0:
        return Claim.untestable(
            "C6", title, rule, "No K0 × delay condition has both axes for two or more conditions."
        )
    return Claim(
        "C6",
        title,
        rule,
        verdict(agree, tested),
        f"y > x in {higher}/{n} condition × method medians; per method: " + "; ".join(parts) + ".",
        agree,
        tested,
        exceptions,
    )


def evaluate(
    results: pl.DataFrame, methods: pl.DataFrame, delays: pl.DataFrame, alpha: float = 0.05
) -> list[Claim]:
    """C1–C6 from the per-trial results (with ``ape_pct``, %), the methods table
    (wilcoxon_methods.csv) and the delays table (wilcoxon_delays.csv)."""
    return [
        naive_grows_with_delay(delays, alpha),
        nwls_beats_naive_with_delay(methods, alpha),
        nwls_no_worse_without_delay(methods, alpha),
        ols_beats_naive_at_largest_delay(methods, alpha),
        ols_worse_at_zero_delay_y60(methods, alpha),
        y_higher_than_x(results, alpha),
    ]


def label_of(axis: str, k0: float | None, delay: float | None = None) -> str:
    """The human label of a condition (as in the tables)."""
    return condition_label(axis, k0, delay)
