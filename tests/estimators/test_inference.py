"""The intervals: batch means over movement half-swings, checked on small simulations."""

import numpy as np
import pytest
from scipy import stats

from dsest.estimators.diagnostics import movement_cycles
from dsest.estimators.driver import Trial, estimate_trial
from dsest.estimators.inference import t_quantile
from tests.estimators.dyad import dyad


def _rows(duration=60.0, noise_n=0.05, seed=0, delay=0.16, offsets="start", level=0.95):
    s = dyad(60.0, delay_s=delay, duration_s=duration, noise_m=1e-5, noise_n=noise_n, seed=seed)
    trial = Trial(
        trial_id="t",
        axis="x",
        delay_s=delay,
        k0_nominal=60.0,
        repeat=0,
        t=s["t"],
        x1=s["x1"],
        f1=s["f1"],
        x2_hat=s["x2_hat"],
        x1_tilde=s["x1_tilde"],
        x2=s["x2"],
        f2=s["f2"],
    )
    return {r["method"]: r for r in estimate_trial(trial, offsets=offsets, ci_level=level)}


def _width(r):
    return r["ci_high"] - r["ci_low"]


@pytest.mark.parametrize("df", [1, 2, 3, 6, 17, 120])
def test_t_quantile_matches_scipy(df):
    for p in (0.8, 0.95, 0.975, 0.995):
        assert t_quantile(p, df) == pytest.approx(stats.t.ppf(p, df), rel=1e-10)


@pytest.mark.parametrize("offsets", ["start", "fit"])
def test_intervals_contain_the_estimate_and_the_exact_model_k(offsets):
    inside = 0
    for seed in range(10):
        for method in ("ols", "nwls"):
            r = _rows(seed=seed, offsets=offsets)[method]
            assert r["ci_low"] < r["k_hat"] < r["ci_high"]
            assert r["se"] > 0 and r["ci_level"] == 0.95
            inside += r["ci_low"] <= 60.0 <= r["ci_high"]
    assert inside >= 16  # of 20; the exact model's k is 60 N/m


def test_four_times_the_force_noise_widens_the_interval_at_least_twice():
    quiet, loud = _rows(noise_n=0.05), _rows(noise_n=0.2)
    for m in ("naive", "ols", "nwls"):
        assert _width(loud[m]) >= 2 * _width(quiet[m]), m


def test_four_times_the_duration_narrows_the_interval():
    short, long = _rows(duration=60.0), _rows(duration=240.0)
    for m in ("naive", "ols", "nwls"):
        assert _width(long[m]) < 0.7 * _width(short[m]), m


def test_se_is_the_batch_means_variance_of_independent_residuals():
    # Written from the formula with numpy.linalg.lstsq residuals, sample by sample.
    s = dyad(60.0, delay_s=0.16, duration_s=60.0, noise_m=1e-5, noise_n=0.05, seed=3)
    r = _rows(seed=3, offsets="fit")["ols"]
    d = s["x2_hat"] - s["x2_hat"][0]
    local, geom = s["x1"] - s["x2_hat"], s["x1_tilde"] - s["x2_hat"]
    x = np.column_stack([local * d, local, geom])
    y = s["f1"] * geom
    beta = np.linalg.lstsq(x, y, rcond=None)[0]
    influence = (np.linalg.inv(x.T @ x) @ (x * (y - x @ beta)[:, None]).T)[0]
    edges = np.append(movement_cycles(s["x2_hat"]).batches, len(y))
    u = np.array([influence[a:b].sum() for a, b in zip(edges[:-1], edges[1:], strict=True)])
    whole = u[1:-1]
    dev = np.concatenate([whole[0::2] - whole[0::2].mean(), whole[1::2] - whole[1::2].mean()])
    lengths = np.diff(edges)
    var = len(y) / lengths[1:-1].mean() * (dev @ dev) / (whole.size - 2)
    assert r["se"] == pytest.approx(np.sqrt(var), rel=1e-6)
    half = stats.t.ppf(0.975, whole.size - 2) * np.sqrt(var)
    assert r["ci_high"] - r["k_hat"] == pytest.approx(half, rel=1e-6)


def test_ci_level_and_none():
    r90, r99 = _rows(level=0.90)["nwls"], _rows(level=0.99)["nwls"]
    assert _width(r90) < _width(r99) and r90["se"] == pytest.approx(r99["se"])
    off = _rows(level=None)["nwls"]
    assert off["se"] is None and off["ci_low"] is None and off["ci_level"] is None
    assert off["k_hat"] == r90["k_hat"]


def test_too_few_cycles_give_no_batch_means_interval_but_the_short_trial_one():
    r = _rows(duration=8.0)["ols"]  # two thirds of a cycle
    assert r["k_hat"] is not None and r["se"] is not None
    assert "the short-trial interval" in r["note"]  # not batch means (fewer than 3)
    assert r["ci_low"] + r["ci_high"] == pytest.approx(2 * r["k_hat"], rel=1e-12)
