"""The two test families on subsets and tiny inputs: shapes, pairing, notes."""

import numpy as np
import polars as pl
import pytest

from dsest.stats.compare import (
    DELAYS_SCHEMA,
    METHODS_SCHEMA,
    STATS_SCHEMA,
    condition_label,
    delay_tests,
    holm_table,
    method_tests,
)
from dsest.stats.ranktests import rank_sum, signed_rank


def make(conditions, methods=("naive", "ols", "nwls"), seed=0):
    """conditions: {(axis, k0, delay): repeats}; APE grows with delay for naive."""
    rng = np.random.default_rng(seed)
    rows = []
    for (axis, k0, delay), repeats in conditions.items():
        for r in range(repeats):
            for m in methods:
                base = {"naive": 4 + 100 * delay, "ols": 5.0, "nwls": 3.0}[m]
                rows.append(
                    {
                        "trial_id": f"{axis}-{k0}-{delay}-{r}",
                        "axis": axis,
                        "k0_nominal": k0,
                        "delay_s": delay,
                        "method": m,
                        "ape_pct": float(base * np.exp(rng.normal(0, 0.3))),
                    }
                )
    return pl.DataFrame(
        rows,
        schema={
            "trial_id": pl.String,
            "axis": pl.String,
            "k0_nominal": pl.Float64,
            "delay_s": pl.Float64,
            "method": pl.String,
            "ape_pct": pl.Float64,
        },
    )


def test_columns_are_exactly_design():
    fam = method_tests(make({("x", 60.0, 0.0): 5}))
    assert fam.table.columns == [
        "axis",
        "k0_nominal",
        "delay_s",
        "method_a",
        "method_b",
        "n_a",
        "n_b",
        "u",
        "p_value",
        "p_holm",
        "effect_size",
        "median_a",
        "median_b",
    ]
    assert dict(fam.table.schema) == METHODS_SCHEMA
    fam = delay_tests(make({("x", 60.0, 0.0): 5, ("x", 60.0, 0.1): 5}))
    assert fam.table.columns == [
        "axis",
        "k0_nominal",
        "method",
        "delay_a_s",
        "delay_b_s",
        "n_a",
        "n_b",
        "u",
        "p_value",
        "p_holm",
        "effect_size",
        "median_a",
        "median_b",
    ]
    assert dict(fam.table.schema) == DELAYS_SCHEMA


def test_method_rows_and_values():
    data = make({("x", 60.0, 0.32): 10, ("y", 120.0, 0.0): 6})
    fam = method_tests(data)
    assert fam.table.height == 6
    row = fam.table.row(0, named=True)
    assert (row["axis"], row["method_a"], row["method_b"]) == ("x", "ols", "naive")
    sub = data.filter(pl.col("axis") == "x")
    a = sub.filter(pl.col("method") == "ols")["ape_pct"].to_numpy()
    b = sub.filter(pl.col("method") == "naive")["ape_pct"].to_numpy()
    ref = rank_sum(a, b)
    assert row["u"] == ref.statistic and row["p_value"] == ref.p_value
    assert row["effect_size"] == ref.effect_size < 0  # OLS beats naive at 320 ms
    assert row["median_a"] == pytest.approx(np.median(a))
    assert row["p_holm"] >= row["p_value"]


def test_holm_is_over_the_whole_family():
    fam = method_tests(make({("x", 60.0, 0.32): 10, ("y", 120.0, 0.0): 6}))
    p = np.array(fam.table["p_value"].to_list())
    smallest = int(np.argmin(p))
    assert fam.table["p_holm"][smallest] == pytest.approx(min(1.0, 6 * p[smallest]))


def test_one_trial_per_condition_gives_notes_not_errors():
    data = make({("x", 60.0, 0.0): 1, ("x", 60.0, 0.16): 1})
    methods, delays = method_tests(data), delay_tests(data)
    assert methods.tested == 0 and delays.tested == 0
    assert methods.table.height == 6 and delays.table.height == 3
    assert methods.table["p_holm"].is_null().all()
    assert len(methods.notes) == 2 and "fewer than 2" in methods.notes[0]
    assert len(delays.notes) == 3


def test_single_condition_single_delay():
    data = make({("y", 60.0, 0.08): 4})
    assert method_tests(data).tested == 3
    delays = delay_tests(data)
    assert delays.table.height == 0 and delays.tested == 0
    assert delays.notes == ["Y axis, K0 = 60 N/m: only one delay (80 ms); no delay test"]


def test_unequal_repeats_and_power_note():
    data = make({("x", 60.0, 0.0): 10, ("x", 60.0, 0.32): 3})
    delays = delay_tests(data)
    row = delays.table.filter(pl.col("method") == "naive").row(0, named=True)
    assert (row["n_a"], row["n_b"]) == (10, 3)
    methods = method_tests(data)
    notes = " ".join(methods.notes)
    assert "n = 3 vs 3" in notes and "cannot be reached" in notes


def test_missing_method_drops_its_pairs():
    fam = method_tests(make({("x", 60.0, 0.0): 5}, methods=("naive", "nwls")))
    assert fam.table.select("method_a", "method_b").rows() == [("nwls", "naive")]
    assert fam.notes == [
        "the results hold only naive, nwls: no ols vs naive, nwls vs ols comparison"
    ]
    assert method_tests(make({("x", 60.0, 0.0): 5}, methods=("nwls",))).table.height == 0


def test_signed_rank_pairs_by_trial_id_not_row_order():
    data = make({("x", 60.0, 0.16): 9})
    shuffled = data.sample(fraction=1.0, shuffle=True, seed=1)
    fam = method_tests(shuffled, test="signed-rank")
    row = fam.table.row(0, named=True)
    ols = data.filter(pl.col("method") == "ols").sort("trial_id")["ape_pct"].to_numpy()
    naive = data.filter(pl.col("method") == "naive").sort("trial_id")["ape_pct"].to_numpy()
    ref = signed_rank(ols, naive)
    assert row["u"] == ref.statistic and row["p_value"] == ref.p_value
    assert row["n_a"] == row["n_b"] == 9


def test_signed_rank_uses_only_complete_pairs():
    data = make({("x", 60.0, 0.16): 6})
    data = data.with_columns(
        pl.when((pl.col("method") == "ols") & (pl.col("trial_id").str.ends_with("-0")))
        .then(None)
        .otherwise(pl.col("ape_pct"))
        .alias("ape_pct")
    )
    fam = method_tests(data, test="signed-rank")
    row = fam.table.filter(pl.col("method_a") == "ols").row(0, named=True)
    assert row["n_a"] == 5
    assert any("paired on the 5 trials" in n for n in fam.notes)


def test_null_k0_is_its_own_condition():
    data = make({("x", None, 0.0): 4, ("x", 60.0, 0.0): 4})
    fam = method_tests(data)
    assert fam.table["k0_nominal"].to_list() == [60.0] * 3 + [None] * 3
    assert condition_label("x", None, 0.0) == "X axis, K0 n/a, δ = 0 ms"


def test_unknown_test_name():
    with pytest.raises(ValueError):
        method_tests(make({("x", 60.0, 0.0): 3}), test="t-test")


def test_holm_table_adjusts_over_all_rows_and_keeps_the_schema():
    schema = {"name": pl.String, **STATS_SCHEMA}
    rows = [
        {"name": "a", "n_a": 5, "n_b": 5, "u": 1.0, "p_value": 0.01, "effect_size": -0.9},
        {"name": "b", "n_a": 1, "n_b": 5, "u": None, "p_value": None, "effect_size": None},
        {"name": "c", "n_a": 5, "n_b": 5, "u": 9.0, "p_value": 0.04, "effect_size": 0.3},
    ]
    table = holm_table(rows, schema)
    assert dict(table.schema) == schema
    # Holm over the two tests performed: 2 x 0.01, then max(0.02, 1 x 0.04)
    assert table["p_holm"].to_list() == [0.02, None, 0.04]
    assert [r["p_holm"] for r in rows] == [0.02, None, 0.04]
    assert table["median_a"].null_count() == 3
    empty = holm_table([], schema)
    assert empty.height == 0 and dict(empty.schema) == schema
