"""The H-MAN preset reproduces the paper's headline results through ``dsest estimate``.

C1 naive APE grows with delay (80 < 160 < 320 ms, every pair p < 0.05), C2 NWLS
beats naive at 160 and 320 ms, C4 OLS beats naive at 320 ms, in every axis x k0
cell, with scipy's exact two-sided Mann–Whitney U on the 10 repeats. The
estimates are also scored against the realised ``k0_true``.
"""

from __future__ import annotations

import numpy as np
import pyarrow.parquet as pq
import pytest
from scipy.stats import mannwhitneyu

from dsest.ingest.synth.preset import hman
from dsest.jobs.context import JobContext
from dsest.jobs.estimate import EstimateConfig, estimate_file
from dsest.jobs.synth import synth_file


@pytest.fixture(scope="module")
def results(tmp_path_factory) -> dict:
    folder = tmp_path_factory.mktemp("paper")
    trials, res = folder / "trials.parquet", folder / "results.parquet"
    synth_file(hman(), trials, JobContext("dsest ingest synth"))
    estimate_file(trials, res, EstimateConfig(), JobContext("dsest estimate"))
    rows = pq.read_table(res).to_pylist()
    groups: dict = {}
    for r in rows:
        groups.setdefault((r["axis"], r["k0_nominal"], r["delay_s"], r["method"]), []).append(r)
    return groups


def ape(groups, axis, k0, delay, method) -> np.ndarray:
    return np.array([r["ape_pct"] for r in groups[(axis, k0, delay, method)]])


def p_value(a, b) -> float:
    return float(mannwhitneyu(a, b, alternative="two-sided", method="exact").pvalue)


CELLS = [(a, k0) for a in ("x", "y") for k0 in (60.0, 120.0)]


def test_every_trial_has_ten_repeats_and_a_reference(results):
    assert len(results) == 16 * 3
    for rows in results.values():
        assert len(rows) == 10
        assert all(r["k_hat"] is not None and r["k_ref"] is not None for r in rows)
        # the reference fit on the novice's own sensors recovers the realised stiffness
        assert all(abs(r["k_ref"] - r["k0_true"]) / r["k0_true"] < 0.005 for r in rows)


@pytest.mark.parametrize("axis,k0", CELLS)
def test_c1_naive_error_grows_with_delay(results, axis, k0):
    a80, a160, a320 = (ape(results, axis, k0, d, "naive") for d in (0.08, 0.16, 0.32))
    assert np.median(a80) < np.median(a160) < np.median(a320)
    for lo, hi in ((a80, a160), (a160, a320), (a80, a320)):
        assert p_value(lo, hi) < 0.05


@pytest.mark.parametrize("axis,k0", CELLS)
@pytest.mark.parametrize("delay", [0.16, 0.32])
def test_c2_nwls_beats_naive_under_large_delay(results, axis, k0, delay):
    nwls, naive = ape(results, axis, k0, delay, "nwls"), ape(results, axis, k0, delay, "naive")
    assert np.median(nwls) < np.median(naive)
    assert p_value(nwls, naive) < 0.05


@pytest.mark.parametrize("axis,k0", CELLS)
def test_c4_ols_beats_naive_at_320_ms(results, axis, k0):
    ols, naive = ape(results, axis, k0, 0.32, "ols"), ape(results, axis, k0, 0.32, "naive")
    assert np.median(ols) < np.median(naive)
    assert p_value(ols, naive) < 0.05


def test_naive_underestimates_and_compensation_recovers_truth_at_320_ms(results):
    for axis, k0 in CELLS:
        naive = results[(axis, k0, 0.32, "naive")]
        nwls = results[(axis, k0, 0.32, "nwls")]
        # the paper's "increasing underestimation": naive is below the truth
        assert all(r["k_hat"] < r["k0_true"] for r in naive)
        err_naive = np.median([abs(r["k_hat"] / r["k0_true"] - 1) for r in naive])
        err_nwls = np.median([abs(r["k_hat"] / r["k0_true"] - 1) for r in nwls])
        assert err_nwls < 0.6 * err_naive
