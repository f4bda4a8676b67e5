"""Each claim's verdict (C1–C6) on hand-made test tables."""

import numpy as np
import polars as pl

from dsest.reports.claims import (
    NOT_SUPPORTED,
    PARTLY,
    SUPPORTED,
    UNTESTABLE,
    Claim,
    evaluate,
    naive_grows_with_delay,
    nwls_beats_naive_with_delay,
    nwls_no_worse_without_delay,
    ols_beats_naive_at_largest_delay,
    ols_worse_at_zero_delay_y60,
    y_higher_than_x,
)
from dsest.stats.compare import DELAYS_SCHEMA, METHODS_SCHEMA


def methods_table(rows):
    """rows: (axis, k0, delay, a, b, p, median_a, median_b)."""
    data = [
        {
            "axis": ax,
            "k0_nominal": k0,
            "delay_s": d,
            "method_a": a,
            "method_b": b,
            "n_a": 10,
            "n_b": 10,
            "u": 0.0,
            "p_value": p,
            "p_holm": None if p is None else min(1.0, 10 * p),
            "effect_size": 0.0,
            "median_a": ma,
            "median_b": mb,
        }
        for ax, k0, d, a, b, p, ma, mb in rows
    ]
    return pl.DataFrame(data, schema=METHODS_SCHEMA)


def delays_table(rows):
    """rows: (axis, k0, method, delay_a, delay_b, p, median_a, median_b)."""
    data = [
        {
            "axis": ax,
            "k0_nominal": k0,
            "method": m,
            "delay_a_s": da,
            "delay_b_s": db,
            "n_a": 10,
            "n_b": 10,
            "u": 0.0,
            "p_value": p,
            "p_holm": None if p is None else min(1.0, 10 * p),
            "effect_size": 0.0,
            "median_a": ma,
            "median_b": mb,
        }
        for ax, k0, m, da, db, p, ma, mb in rows
    ]
    return pl.DataFrame(data, schema=DELAYS_SCHEMA)


def _c1_rows(axis, meds, p=1e-4):
    delays = (0.08, 0.16, 0.32)
    return [
        (axis, 60.0, "naive", a, b, p, meds[i], meds[j])
        for i, a in enumerate(delays)
        for j, b in enumerate(delays)
        if j > i
    ]


def test_c1_needs_a_rise_over_every_delay_and_every_pair_significant():
    ok = delays_table(_c1_rows("x", (5.0, 10.0, 30.0)))
    assert naive_grows_with_delay(ok, 0.05).verdict == SUPPORTED
    assert naive_grows_with_delay(ok, 0.05).holds == "yes"
    # 0 ms rows do not count (the paper's claim is over 80 < 160 < 320)
    zero = delays_table(
        _c1_rows("x", (5.0, 10.0, 30.0)) + [("x", 60.0, "naive", 0.0, 0.08, 0.5, 4.0, 5.0)]
    )
    assert naive_grows_with_delay(zero, 0.05).verdict == SUPPORTED
    flat = delays_table(_c1_rows("x", (5.0, 10.0, 30.0)) + _c1_rows("y", (5.0, 4.0, 30.0)))
    claim = naive_grows_with_delay(flat, 0.05)
    assert claim.verdict == PARTLY and claim.holds == "1/2" and claim.exceptions == ["y/60"]
    weak = delays_table(_c1_rows("x", (5.0, 10.0, 30.0), p=0.2))
    assert naive_grows_with_delay(weak, 0.05).verdict == NOT_SUPPORTED
    assert naive_grows_with_delay(delays_table([]), 0.05).verdict == UNTESTABLE


def test_c2_counts_only_delayed_conditions():
    table = methods_table(
        [
            ("x", 60.0, 0.0, "nwls", "naive", 0.9, 3.0, 3.0),
            ("x", 60.0, 0.08, "nwls", "naive", 1e-4, 7.0, 6.7),  # significant but worse
            ("x", 60.0, 0.16, "nwls", "naive", 1e-4, 10.0, 13.0),
        ]
    )
    claim = nwls_beats_naive_with_delay(table, 0.05)
    assert (claim.agree, claim.tested, claim.verdict) == (1, 2, PARTLY)
    assert "x/60/80 ms" in claim.exceptions[0]


def test_c3_fails_only_when_significantly_worse():
    table = methods_table(
        [
            ("x", 60.0, 0.0, "nwls", "naive", 0.2, 4.0, 3.0),
            ("y", 60.0, 0.0, "nwls", "naive", 0.01, 2.0, 3.0),  # better is fine
        ]
    )
    assert nwls_no_worse_without_delay(table, 0.05).verdict == SUPPORTED
    worse = methods_table([("x", 60.0, 0.0, "nwls", "naive", 0.01, 4.0, 3.0)])
    assert nwls_no_worse_without_delay(worse, 0.05).verdict == NOT_SUPPORTED


def test_c4_uses_the_largest_tested_delay():
    table = methods_table(
        [
            ("x", 60.0, 0.16, "ols", "naive", 0.5, 9.0, 8.0),
            ("x", 60.0, 0.32, "ols", "naive", 1e-4, 9.0, 30.0),
            ("x", 60.0, 0.64, "ols", "naive", None, 9.0, 30.0),  # untested: not the largest
        ]
    )
    claim = ols_beats_naive_at_largest_delay(table, 0.05)
    assert claim.verdict == SUPPORTED and "320 ms" in claim.title


def test_c5_is_y_60_at_zero_delay_with_p_below_001():
    table = methods_table(
        [
            ("y", 60.0, 0.0, "ols", "naive", 0.02, 6.0, 3.0),
            ("x", 60.0, 0.0, "ols", "naive", 1e-5, 6.0, 3.0),
        ]
    )
    assert ols_worse_at_zero_delay_y60(table, 0.05).verdict == NOT_SUPPORTED  # 0.02 > 0.01
    table = methods_table([("y", 60.0, 0.0, "ols", "naive", 0.001, 6.0, 3.0)])
    assert ols_worse_at_zero_delay_y60(table, 0.05).verdict == SUPPORTED
    assert ols_worse_at_zero_delay_y60(methods_table([]), 0.05).verdict == UNTESTABLE


def _results(y_shift):
    rng = np.random.default_rng(0)
    rows = []
    for axis in ("x", "y"):
        for k0 in (60.0, 120.0):
            for d in (0.0, 0.08, 0.16, 0.32):
                for m in ("naive", "ols", "nwls"):
                    for r in range(8):
                        ape = 5.0 + (y_shift if axis == "y" else 0.0) + rng.normal(0, 0.5)
                        rows.append(
                            {
                                "trial_id": f"{axis}{k0}{d}{r}",
                                "axis": axis,
                                "k0_nominal": k0,
                                "delay_s": d,
                                "method": m,
                                "ape_pct": ape,
                            }
                        )
    return pl.DataFrame(rows)


def test_c6_pairs_the_axes_by_condition():
    claim = y_higher_than_x(_results(3.0), 0.05)
    assert claim.verdict == SUPPORTED and "y > x in 24/24" in claim.text
    assert "NWLS y > x in 8/8 (p 0.0078)" in claim.text  # exact signed-rank, 8 pairs
    few = y_higher_than_x(_results(3.0).filter(pl.col("delay_s") > 0.1), 0.05)
    assert few.verdict == NOT_SUPPORTED  # 4 pairs: the smallest exact p is 0.125
    assert y_higher_than_x(_results(-3.0), 0.05).verdict == NOT_SUPPORTED
    one_axis = _results(3.0).filter(pl.col("axis") == "x")
    assert y_higher_than_x(one_axis, 0.05).verdict == UNTESTABLE


def test_evaluate_gives_six_claims_in_order():
    claims = evaluate(_results(3.0), methods_table([]), delays_table([]), 0.05)
    assert [c.key for c in claims] == ["C1", "C2", "C3", "C4", "C5", "C6"]
    assert [c.verdict for c in claims[:5]] == [UNTESTABLE] * 5
    assert all(c.rule for c in claims)


def test_an_untestable_claim_says_why_and_holds_nothing():
    c = Claim.untestable("C9", "A title", "the rule", "No data for it.")
    assert (c.key, c.title, c.rule, c.verdict, c.text) == (
        "C9",
        "A title",
        "the rule",
        UNTESTABLE,
        "No data for it.",
    )
    assert (c.agree, c.tested, c.exceptions, c.holds) == (0, 0, [], "not testable")
