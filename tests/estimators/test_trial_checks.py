"""The model checks wired into the results rows (dsest.estimators.trial_checks)."""

import dataclasses

import numpy as np

from dsest.estimators.driver import Trial, estimate_trial
from dsest.estimators.trial_checks import (
    CHECK_SAMPLES,
    gap_possible,
    offset_force,
    reference_interval,
)
from tests.estimators.dyad import dyad

NEW = {"one_sided", "misfit", "ref_gap", "implausible_units"}


def _trial(delay=0.16, duration=60.0):
    s = dyad(60.0, delay_s=delay, duration_s=duration, noise_m=1e-5, noise_n=0.05)
    return Trial("t", "x", delay, 60.0, 0, s["t"], s["x1"], s["f1"], s["x2_hat"],
                 s["x1_tilde"], s["x2"], s["f2"])  # fmt: skip


def _flags(rows):
    return {r["method"]: set(filter(None, r["flags"].split(","))) for r in rows}


def test_a_clean_trial_raises_no_model_check():
    trial = _trial()
    assert trial.t.size > CHECK_SAMPLES  # the checks read a decimated trial
    assert all(not f & NEW for f in _flags(estimate_trial(trial)).values())


def test_a_flipped_novice_sign_flags_negative_on_k_ref():
    trial = _trial()
    rows = estimate_trial(dataclasses.replace(trial, f2=-trial.f2))
    for r in rows:
        assert r["k_ref"] < 0 and "negative" in r["flags"]
        assert "negative: k_ref = " in r["note"] and "f2" in r["note"]


def test_a_missing_millimetre_scale_flags_implausible_units():
    t = _trial()
    mm = dataclasses.replace(
        t, x1=1e3 * t.x1, x2_hat=1e3 * t.x2_hat, x1_tilde=1e3 * t.x1_tilde, x2=1e3 * t.x2
    )
    rows = estimate_trial(mm)
    assert all("implausible_units" in f for f in _flags(rows).values())
    assert "mm" in rows[0]["note"] and "scale" in rows[0]["note"]


def test_a_low_reference_flags_ref_gap_on_ols_and_nwls_only():
    trial = _trial(delay=0.08)
    flags = _flags(estimate_trial(dataclasses.replace(trial, f2=0.6 * trial.f2)))
    assert "ref_gap" in flags["ols"] and "ref_gap" in flags["nwls"]
    assert "ref_gap" not in flags["naive"]


def test_a_one_sided_novice_contact_flags_one_sided():
    trial = _trial()
    e = trial.x2 - trial.x2[0]
    rng = np.random.default_rng(0)
    wall = -60.0 * np.maximum(e, 0) + rng.normal(0, 0.05, e.size)
    rows = estimate_trial(dataclasses.replace(trial, f2=wall))
    assert all("one_sided" in f for f in _flags(rows).values())
    assert "one_sided (novice side)" in rows[0]["note"]


def test_the_reference_interval_covers_k_ref_and_k_ref_is_unchanged():
    trial = _trial()
    ci = reference_interval(trial, "start", 0.95)
    k_ref = estimate_trial(trial, ci_level=None)[0]["k_ref"]
    assert ci is not None and ci[0] < k_ref < ci[1]
    assert estimate_trial(trial)[0]["k_ref"] == k_ref  # bit for bit


def test_offset_force():
    assert offset_force(60.0, 0.005, None, 0.0) == 60.0 * 0.005
    assert offset_force(60.0, 0.0, 0.3, 0.0) == 0.3
    assert offset_force(60.0, None, None, 0.0) == 0.0


def test_gap_possible_only_beyond_the_ratio_on_ols_and_nwls():
    assert gap_possible("ols", 100.0, 60.0) and gap_possible("nwls", 60.0, 100.0)
    assert not gap_possible("naive", 100.0, 60.0)  # naive rows get no ref_gap
    assert not gap_possible("ols", 70.0, 60.0)  # within the factor: no interval needed
    assert not gap_possible("ols", None, 60.0) and not gap_possible("ols", -100.0, 60.0)
