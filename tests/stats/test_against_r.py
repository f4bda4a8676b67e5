"""Both Wilcoxon tables against R's wilcox.test / p.adjust (fixtures in data/, made by
data/wilcox_reference.R with R 4.2.2): U = W, p-values and Holm to 1e-12 relative.

Two inputs: ape_fixture.csv (hand-made: ties, unequal groups, a single-trial cell, a
null APE) and synth_ape.csv (the APE of the simulator's paper protocol through
dsest estimate)."""

from pathlib import Path

import numpy as np
import polars as pl
import pytest

from dsest.stats.compare import delay_tests, method_tests
from dsest.stats.ranktests import rank_sum

DATA = Path(__file__).parent / "data"
REL = 1e-12


FIXTURES = [("ape_fixture.csv", "r_"), ("synth_ape.csv", "r_synth_")]


def fixture_results(name: str = "ape_fixture.csv") -> pl.DataFrame:
    return pl.read_csv(
        DATA / name,
        null_values="NA",
        schema_overrides={"k0_nominal": pl.Float64, "delay_s": pl.Float64, "ape_pct": pl.Float64},
    )


def r_table(name: str) -> pl.DataFrame:
    frame = pl.read_csv(DATA / name, infer_schema=False)
    casts = {
        c: pl.Float64
        for c in frame.columns
        if c in ("k0_nominal", "delay_s", "delay_a_s", "delay_b_s", "w", "v", "p_value", "p_holm")
    }
    casts |= {c: pl.Int64 for c in frame.columns if c in ("n_a", "n_b", "n_pairs", "case")}
    return frame.with_columns([pl.col(c).cast(t) for c, t in casts.items()])


def assert_rel(ours: np.ndarray, theirs: np.ndarray) -> None:
    np.testing.assert_allclose(ours, theirs, rtol=REL, atol=0)


def assert_rank_sum_family(fam, r: pl.DataFrame, keys: list[str]) -> None:
    """Our family table equals R's: same tests, n, U = W, p and Holm p to 1e-12."""
    both = r.join(fam.table, on=keys, how="left", suffix="_py")
    assert both.height == r.height == fam.tested
    assert (both["n_a"] == both["n_a_py"]).all() and (both["n_b"] == both["n_b_py"]).all()
    assert_rel(both["u"].to_numpy(), both["w"].to_numpy())
    assert_rel(both["p_value_py"].to_numpy(), both["p_value"].to_numpy())
    assert_rel(both["p_holm_py"].to_numpy(), both["p_holm"].to_numpy())


@pytest.mark.parametrize("data,prefix", FIXTURES)
def test_methods_family_matches_r(data, prefix):
    fam = method_tests(fixture_results(data))
    r = r_table(f"{prefix}methods.csv")
    assert_rank_sum_family(fam, r, ["axis", "k0_nominal", "delay_s", "method_a", "method_b"])
    if data == "ape_fixture.csv":  # both kinds: exact (no ties), normal approximation (ties)
        kinds = set(r["method"].to_list())
        assert any("exact" in k for k in kinds) and any("correction" in k for k in kinds)


def test_methods_family_untested_rows_are_what_r_skipped():
    fam = method_tests(fixture_results())
    untested = fam.table.filter(pl.col("p_value").is_null())
    assert untested.height == 3  # the single-trial condition, three pairs
    assert set(untested["axis"].to_list()) == {"y"}
    assert set(untested["delay_s"].to_list()) == {0.32}
    assert untested["p_holm"].is_null().all()
    assert any("Y axis, K0 = 60 N/m, δ = 320 ms" in n for n in fam.notes)


@pytest.mark.parametrize("data,prefix", FIXTURES)
def test_signed_rank_family_matches_r(data, prefix):
    fam = method_tests(fixture_results(data), test="signed-rank")
    keys = ["axis", "k0_nominal", "delay_s", "method_a", "method_b"]
    r = r_table(f"{prefix}signed.csv")
    both = r.join(fam.table, on=keys, how="left")
    assert both.height == r.height == fam.tested
    assert_rel(both["u"].to_numpy(), both["v"].to_numpy())
    assert_rel(both["p_value_right"].to_numpy(), both["p_value"].to_numpy())
    assert_rel(both["p_holm_right"].to_numpy(), both["p_holm"].to_numpy())


@pytest.mark.parametrize("data,prefix", FIXTURES)
def test_delays_family_matches_r(data, prefix):
    fam = delay_tests(fixture_results(data))
    r = r_table(f"{prefix}delays.csv")
    assert_rank_sum_family(fam, r, ["axis", "k0_nominal", "method", "delay_a_s", "delay_b_s"])


@pytest.mark.parametrize(
    "row", list(r_table("r_pairs.csv").iter_rows(named=True)), ids=lambda row: f"case{row['case']}"
)
def test_generic_pairs_match_r(row):
    a = np.array([float(v) for v in row["a"].split()])
    b = np.array([float(v) for v in row["b"].split()])
    res = rank_sum(a, b)
    assert res.statistic == row["w"]
    assert res.p_value == pytest.approx(row["p_value"], rel=REL, abs=0)
    assert res.exact == ("exact" in row["test"])
