"""The short-trial interval fallback wired into the rows (dsest.estimators.short_fallback)."""

import math

import pytest

from dsest.estimators.driver import Trial, estimate_trial
from dsest.estimators.short_fallback import NOTE
from tests.estimators.dyad import dyad


def _trial(duration: float) -> Trial:
    s = dyad(60.0, delay_s=0.08, duration_s=duration, noise_m=1e-5, noise_n=0.05)
    return Trial("t", "x", 0.08, 60.0, 0, s["t"], s["x1"], s["f1"], s["x2_hat"],
                 s["x1_tilde"], s["x2"], s["f2"])  # fmt: skip


@pytest.mark.parametrize("model", ["k", "kb"])
@pytest.mark.parametrize("offsets", ["start", "fit"])
def test_a_trial_of_one_half_cycle_gets_the_short_interval_centred_on_k_hat(model, offsets):
    rows = estimate_trial(_trial(1.5), model=model, offsets=offsets)
    for r in rows:
        assert r["cycles"] < 2 and NOTE in r["note"]
        assert r["ci_low"] < r["k_hat"] < r["ci_high"] and r["ci_level"] == 0.95
        assert math.isclose((r["ci_low"] + r["ci_high"]) / 2, r["k_hat"], rel_tol=1e-12)
        assert r["se"] > 0
        if model == "kb":
            assert r["b_ci_low"] < r["b_hat"] < r["b_ci_high"]
            assert math.isclose((r["b_ci_low"] + r["b_ci_high"]) / 2, r["b_hat"], abs_tol=1e-12)
    for r in rows:
        if r["method"] in ("ols", "nwls"):
            assert r["ci_low"] < 60.0 < r["ci_high"]


def test_the_estimate_is_that_of_the_fit_without_an_interval():
    trial = _trial(1.5)
    with_ci = estimate_trial(trial)
    without = estimate_trial(trial, ci_level=None)
    for a, b in zip(with_ci, without, strict=True):
        assert a["k_hat"] == b["k_hat"]
        assert b["ci_low"] is None and NOTE not in (b["note"] or "")


def test_a_trial_with_half_swings_keeps_its_batch_means_interval():
    rows = estimate_trial(_trial(60.0))
    assert all(r["ci_low"] is not None and NOTE not in (r["note"] or "") for r in rows)
