"""APE per trial x method and the per-condition summary (summary.csv)."""

import numpy as np
import polars as pl
import pytest

from dsest.estimators.ape import ape_pct
from dsest.stats.summary import SUMMARY_COLUMNS, condition_summary, with_ape


def results(rows):
    return pl.DataFrame(
        rows,
        schema={
            "trial_id": pl.String,
            "axis": pl.String,
            "k0_nominal": pl.Float64,
            "delay_s": pl.Float64,
            "method": pl.String,
            "k_hat": pl.Float64,
            "k_ref": pl.Float64,
            "ape_pct": pl.Float64,
        },
        orient="row",
    )


def test_with_ape_matches_the_scalar_rule():
    rows = [
        ("a", "x", 60.0, 0.0, "naive", 55.0, 60.0, None),
        ("b", "x", 60.0, 0.0, "naive", 65.0, -60.0, 999.0),
        ("c", "x", 60.0, 0.0, "naive", None, 60.0, None),
        ("d", "x", 60.0, 0.0, "naive", 60.0, 0.0, None),
        ("e", "x", 60.0, 0.0, "naive", 60.0, None, None),
    ]
    out = with_ape(results(rows))["ape_pct"].to_list()
    assert out == [
        pytest.approx(ape_pct(55.0, 60.0)),
        pytest.approx(ape_pct(65.0, -60.0)),
        None,
        None,
        None,
    ]


def test_summary_quartiles_are_type_7_and_sorted():
    rng = np.random.default_rng(0)
    rows = []
    for axis in ("y", "x"):
        for delay in (0.16, 0.0):
            for method in ("nwls", "naive", "ols"):
                for i in range(7):
                    k_ref = 60.0 + i
                    k_hat = k_ref * (1 + rng.normal(0, 0.1))
                    rows.append(
                        (
                            f"{axis}{delay}{i}",
                            axis,
                            60.0,
                            delay,
                            method,
                            k_hat,
                            k_ref,
                            ape_pct(k_hat, k_ref),
                        )
                    )
    frame = results(rows)
    summary = condition_summary(frame)
    assert summary.columns == list(SUMMARY_COLUMNS)
    assert summary.select("axis", "delay_s", "method").rows()[:4] == [
        ("x", 0.0, "naive"),
        ("x", 0.0, "ols"),
        ("x", 0.0, "nwls"),
        ("x", 0.16, "naive"),
    ]
    row = summary.filter(
        (pl.col("axis") == "y") & (pl.col("delay_s") == 0.16) & (pl.col("method") == "ols")
    ).row(0, named=True)
    sub = frame.filter(
        (pl.col("axis") == "y") & (pl.col("delay_s") == 0.16) & (pl.col("method") == "ols")
    )
    ape = sub["ape_pct"].to_numpy()
    assert row["n"] == 7
    assert row["ape_median"] == pytest.approx(np.median(ape))
    assert row["ape_q1"] == pytest.approx(np.percentile(ape, 25))
    assert row["ape_q3"] == pytest.approx(np.percentile(ape, 75))
    assert row["mean_k_hat"] == pytest.approx(sub["k_hat"].mean())
    assert row["mean_k_ref"] == pytest.approx(63.0)


def test_summary_counts_only_trials_with_an_ape_and_keeps_null_k0():
    rows = [
        ("a", "x", None, 0.0, "naive", 50.0, 60.0, 10.0),
        ("b", "x", None, 0.0, "naive", None, 60.0, None),
        ("c", "x", 60.0, 0.0, "naive", 61.0, 60.0, 1.0),
    ]
    summary = condition_summary(results(rows))
    assert summary["k0_nominal"].to_list() == [60.0, None]  # null k0 sorts last
    assert summary["n"].to_list() == [1, 1]
    assert summary["mean_k_hat"].to_list() == [61.0, 50.0]


def test_signed_error_and_the_per_trial_table():
    from dsest.stats.summary import per_trial_table

    rows = [
        ("a", "x", 60.0, 0.0, "naive", 54.0, 60.0, None),
        ("a", "x", 60.0, 0.0, "nwls", 63.0, 60.0, None),
        ("b", "x", 60.0, 0.0, "naive", 57.0, 60.0, None),
        ("b", "x", 60.0, 0.0, "nwls", None, 60.0, None),
    ]
    frame = with_ape(results(rows))
    assert frame["signed_pct"].to_list() == [
        pytest.approx(-10.0),
        pytest.approx(5.0),
        pytest.approx(-5.0),
        None,
    ]
    summary = condition_summary(frame)
    naive = summary.filter(pl.col("method") == "naive").row(0, named=True)
    assert naive["signed_median"] == pytest.approx(-7.5) and naive["ape_median"] == 7.5
    wide = per_trial_table(frame.with_columns(pl.lit("low_excitation").alias("flags")))
    assert wide["trial_id"].to_list() == ["a", "b"]
    assert wide["signed_pct_nwls"].to_list() == [pytest.approx(5.0), None]
    assert wide["flags_naive"].to_list() == ["low_excitation"] * 2
    assert "ci_low_naive" not in wide.columns  # only the columns the results have
