"""Diagnostics and flags: every flag has a case that raises it and one that does not."""

import warnings

import numpy as np
import pytest

from dsest.estimators.diagnostics import (
    describe,
    k0_range,
    k0_varies_note,
    length_text,
    movement_cycles,
    null_warning,
    outlier_flags,
    trial_flags,
)
from dsest.estimators.driver import Trial, estimate_trial
from dsest.estimators.methods import FLAGS, METHODS
from tests.estimators.dyad import dyad


def _trial(s, delay=0.16, tid="t"):
    return Trial(
        trial_id=tid,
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


def _flags(rows):
    return {r["method"]: set(filter(None, r["flags"].split(","))) for r in rows}


def test_a_clean_trial_has_no_flags_and_sane_diagnostics():
    s = dyad(60.0, delay_s=0.16, duration_s=60.0, noise_m=1e-5, noise_n=0.05)
    rows = estimate_trial(_trial(s))
    assert all(not f for f in _flags(rows).values())
    period = 2 * np.pi / 0.518
    for r in rows:
        assert r["cycles"] == pytest.approx(60 / period, abs=0.5)
        assert r["disp_range_m"] == pytest.approx(np.ptp(s["x2_hat"]))
    assert {r["method"]: r["r2"] for r in rows}["ols"] > 0.99


def test_movement_cycles_of_a_sine():
    t = np.arange(0, 50, 0.001)
    c = movement_cycles(0.02 * np.sin(2 * np.pi * t / 10) + 0.003)
    assert c.count == 5.0 and c.range_m == pytest.approx(0.04, rel=1e-6)
    assert np.allclose(np.diff(c.batches[1:]), 5000, atol=2)  # one batch per half-swing
    assert movement_cycles(np.zeros(10)).count == 0


def test_negative():
    s = dyad(60.0, delay_s=0.16, duration_s=60.0)
    s["f1"] = -s["f1"]
    assert all("negative" in f for f in _flags(estimate_trial(_trial(s))).values())


def test_delay_vs_duration_for_a_20_s_delay():
    # 20 s typed for 20 ms: the round trip covers two thirds of the trial.
    s = dyad(60.0, delay_s=20.0, duration_s=60.0)
    flags = _flags(estimate_trial(_trial(s, delay=20.0)))
    assert all("delay_vs_duration" in f for f in flags.values())
    assert trial_flags(60.0, cycles=5, range_m=0.05, delay_s=0.32, duration_s=60) == []


def test_low_excitation():
    s = dyad(60.0, delay_s=0.16, duration_s=60.0)
    tiny = {k: v if k in ("t", "f1", "f2") else v * 0.005 for k, v in s.items()}
    flags = _flags(estimate_trial(_trial(tiny)))  # 0.25 mm of motion
    assert all("low_excitation" in f for f in flags.values())
    short = {k: v[:9000] for k, v in s.items()}  # under one cycle
    assert all("low_excitation" in f for f in _flags(estimate_trial(_trial(short))).values())


def test_offset_suspect():
    s = dyad(60.0, delay_s=0.16, duration_s=60.0, noise_m=1e-5, noise_n=0.05)
    biased = {k: v[10000:] + (0.3 if k in ("f1", "f2") else 0) for k, v in s.items()}
    for offsets in ("start", "fit"):
        flags = _flags(estimate_trial(_trial(biased), offsets=offsets))
        assert {"ols", "nwls"} <= {m for m, f in flags.items() if "offset_suspect" in f}
    # The rule: the offsets' constant force above 5 % of the force level.
    motion = {"cycles": 5, "range_m": 0.05, "delay_s": 0, "duration_s": 60}
    assert trial_flags(60.0, **motion, offset_force=0.09, force_level=2.0) == []
    assert trial_flags(60.0, **motion, offset_force=0.11, force_level=2.0) == ["offset_suspect"]
    assert trial_flags(60.0, **motion, offset_force=None, force_level=2.0) == []


def test_offset_suspect_not_on_clean_short_trials_in_either_mode():
    # Two cycles (no interval): naive's phase lag moves start and fit apart by several %,
    # which raised offset_suspect on every naive row before; its offsets stay below 5 %.
    s = dyad(60.0, delay_s=0.16, duration_s=12.0, noise_m=1e-5, noise_n=0.05)
    for offsets in ("start", "fit"):
        flags = _flags(estimate_trial(_trial(s), offsets=offsets))
        assert not any("offset_suspect" in f for f in flags.values()), (offsets, flags)


def test_offset_suspect_on_a_rest_offset():
    s = dyad(60.0, delay_s=0.16, duration_s=60.0, noise_m=1e-5, noise_n=0.05)
    first = int(np.argmax(np.abs(s["x2"] - s["x2"][0]) >= 0.005))  # 5 mm from rest
    cut = {k: v[first:] for k, v in s.items()}
    for offsets in ("start", "fit"):
        flags = _flags(estimate_trial(_trial(cut), offsets=offsets))
        assert {"ols", "nwls"} <= {m for m, f in flags.items() if "offset_suspect" in f}


def test_low_excitation_never_on_a_null_estimate():
    assert trial_flags(None, cycles=0.5, range_m=0.0, delay_s=0, duration_s=1) == ["low_excitation"]
    assert (
        trial_flags(None, cycles=0.5, range_m=0.0, delay_s=0, duration_s=1, null_estimate=True)
        == []
    )
    s = dyad(60.0, delay_s=0.16, duration_s=20.0)
    still = {k: v if k in ("t", "f1", "f2") else np.zeros_like(v) for k, v in s.items()}
    rows = estimate_trial(_trial(still))
    assert all(r["k_hat"] is None and "low_excitation" not in r["flags"] for r in rows)


def test_low_excitation_message_in_units_that_fit():
    row = {"cycles": 1.5, "disp_range_m": 0.00025}
    text = describe("low_excitation", row)
    assert "1.5 movement cycles (fewer than 2)" in text and "0.25 mm (under 1 mm)" in text
    rotary = describe("low_excitation", {"cycles": 3, "disp_range_m": 5e-4, "units": "rotary"})
    assert "0.5 mrad (under 1 mrad)" in rotary and "mm" not in rotary
    big = describe("low_excitation", {"cycles": 1.0, "disp_range_m": 1.4})  # cycles only
    assert "displacement range" not in big and "e+" not in big
    assert length_text(1.4) == "1.4 m" and length_text(2.5e-4) == "0.25 mm"
    assert length_text(1.4, "rotary") == "1.4 rad"


def test_outlier_is_robust_and_per_condition():
    keys = ["a"] * 6 + ["b"] * 4
    k = [60.0, 60.5, 59.5, 60.2, 59.8, 75.0, 60.0, 61.0, 59.0, 90.0]
    flagged = outlier_flags(keys, k)
    assert flagged == [False] * 5 + [True] + [False] * 4  # b has too few repeats
    assert outlier_flags(["a"] * 6, [60.0] * 5 + [None]) == [False] * 6
    assert outlier_flags(["a"] * 5, [60.0] * 4 + [61.0]) == [False] * 5  # MAD 0


def test_every_flag_is_known():
    assert set(FLAGS) == {
        "negative",
        "low_excitation",
        "delay_vs_duration",
        "offset_suspect",
        "k0_varies",
        "outlier",
        "one_sided",
        "misfit",
        "ref_gap",
        "implausible_units",
    }


def test_overflow_is_a_null_estimate_with_a_note_and_no_warning():
    s = dyad(60.0, delay_s=0.16, duration_s=20.0)
    huge = {k: v if k in ("t", "f1", "f2") else v * 1e200 for k, v in s.items()}
    messages = []
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        for offsets in ("start", "fit"):
            rows = estimate_trial(_trial(huge), offsets=offsets, warn=messages.append)
            for r in rows:
                assert r["k_hat"] is None, (offsets, r["method"])
                assert "overflow" in r["note"] and "no excitation" not in r["note"]
    assert len(messages) >= 2 * len(METHODS)


def test_k0_range_is_the_span_of_a_truth_that_changes_within_the_trial():
    t = np.arange(1000) / 100.0
    assert k0_range(np.where(t < 5, 60.0, 120.0)) == (60.0, 120.0)
    assert k0_range(np.clip(60 + 10 * (t - 2), 60, 120)) == (60.0, 120.0)  # a ramp
    assert k0_range(np.full(1000, 59.864)) is None  # a constant (realised) stiffness
    assert k0_range(np.full(3, 60.0) + [0, 1e-13, 0]) is None  # rounding is not a change
    assert k0_range(None) is None and k0_range(np.zeros(0)) is None


def test_the_k0_varies_note_and_warning_say_what_the_ape_is_scored_against():
    note = k0_varies_note(60.0, 120.0)
    assert note.startswith("k0_varies: k0_true goes from 60 to 120 N/m within the trial")
    assert "whole-trial reference fit k_ref" in note and "dsest track" in note
    why = describe("k0_varies", {"k0_true": 90.0, "k_ref": 80.81})
    assert "mean k0_true 90 N/m" in why and "k_ref = 80.81 N/m" in why
    assert "k0_varies" in FLAGS and FLAGS.index("k0_varies") < FLAGS.index("outlier")


def test_a_null_estimate_is_worded_once_for_estimate_and_track():
    assert null_warning("a", "ols", "why") == "trial 'a': ols estimate is null: why"
    flat = dyad(60.0, delay_s=0.16, duration_s=20.0)
    still = {**flat, "x2_hat": np.zeros_like(flat["x2_hat"])}
    messages: list[str] = []
    estimate_trial(_trial(still), warn=messages.append)
    assert [m for m in messages if m.startswith("trial 't': naive estimate is null: ")]
