"""--offsets fit: rest position and force biases fitted with k, in every method."""

import numpy as np
import pytest

from dsest.estimators.driver import Trial, estimate_trial
from dsest.estimators.lsq import ratio
from dsest.estimators.methods import METHODS
from dsest.estimators.sums import BLOCK, trial_grams
from dsest.ingest.synth.options import config_from_options
from dsest.jobs.estimate import trial_from_table
from dsest.jobs.synth import iter_synth_trials
from tests.estimators.blocked_sums import trial_sums
from tests.estimators.dyad import dyad

SHIFT_M, BIAS_N, CUT_S = 0.005, 0.3, 10.0


def _trial(s, delay, tid="t"):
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


def _cut_and_bias(s, rate_hz=1000.0):
    """Drop the first CUT_S seconds, add BIAS_N to both forces and SHIFT_M to every position."""
    cut = {k: np.array(v[int(CUT_S * rate_hz) :], dtype=float) for k, v in s.items()}
    for k in ("x1", "x2_hat", "x1_tilde", "x2"):
        cut[k] += SHIFT_M
    cut["f1"] += BIAS_N
    cut["f2"] += BIAS_N
    return cut


def _k(rows):
    return {r["method"]: r["k_hat"] for r in rows} | {"reference": rows[0]["k_ref"]}


@pytest.mark.parametrize("delay", [0.0, 0.16, 0.32])
def test_exact_model_recovers_k_rest_and_bias_from_a_cut_biased_trial(delay):
    # The quasi-static dyad is the estimators' own model: with offsets fitted, OLS, NWLS
    # and the reference are exact on the cut, biased trial, and so is naive at 0 ms.
    s = _cut_and_bias(dyad(60.0, delay_s=delay, duration_s=60.0))
    rows = estimate_trial(_trial(s, delay), offsets="fit")
    k = _k(rows)
    exact = ["ols", "nwls", "reference"] + (["naive"] if delay == 0 else [])
    for m in exact:
        assert k[m] == pytest.approx(60.0, rel=1e-6), m
    for r in rows:
        assert r["offsets"] == "fit"
        if r["method"] in ("ols", "nwls") and delay > 0:
            # The novice rests at 0 in its own frame: SHIFT_M in the sensors' frame.
            assert r["rest_m"] == pytest.approx(SHIFT_M, abs=1e-7)
            assert r["f_bias_n"] == pytest.approx(BIAS_N, abs=1e-6)
        else:  # bias and rest are one intercept: the zero-force position, no bias
            assert r["f_bias_n"] is None
            if r["method"] != "naive" or delay == 0:
                assert r["rest_m"] == pytest.approx(SHIFT_M - BIAS_N / 60.0, abs=1e-6)
    start = _k(estimate_trial(_trial(s, delay)))
    for m in exact:
        assert abs(start[m] / 60.0 - 1) > 0.2, m


def test_start_is_bit_for_bit_the_one_parameter_estimate():
    s = dyad(80.0, delay_s=0.16, duration_s=2.5 * BLOCK / 1000, noise_m=1e-4, noise_n=0.05)
    sig = {k: s[k] for k in ("f1", "x1", "x2_hat", "x1_tilde", "f2", "x2")}
    old = trial_sums((*METHODS, "reference"), **sig, eps_m=2e-4)
    rows = estimate_trial(_trial(s, 0.16), eps=2e-4)
    for r in rows:
        assert r["k_hat"] == ratio(*old[r["method"]])  # exactly
        assert r["rest_m"] is None and r["f_bias_n"] is None and r["offsets"] == "start"
    assert rows[0]["k_ref"] == ratio(*old["reference"])
    grams = trial_grams(
        (*METHODS, "reference"), **sig, eps_m=2e-4, clusters=np.array([0, 777, 5000])
    )
    for fit, sums in grams.items():
        assert sums.start == tuple(old[fit])


def test_fit_equals_numpy_lstsq_on_noisy_data():
    s = dyad(60.0, delay_s=0.08, duration_s=30.0, noise_m=1e-4, noise_n=0.05, seed=4)
    s = _cut_and_bias(s)
    rows = {r["method"]: r for r in estimate_trial(_trial(s, 0.08), offsets="fit", eps=3e-4)}
    d = s["x2_hat"] - s["x2_hat"][0]
    local, geom = s["x1"] - s["x2_hat"], s["x1_tilde"] - s["x2_hat"]
    y, phi = s["f1"] * geom, local * d
    w = 1 / (np.sqrt(geom**2 + local**2) + 3e-4)
    x = np.column_stack([phi, local, geom])
    for method, weights in (("ols", np.ones_like(w)), ("nwls", w)):
        sw = np.sqrt(weights)
        beta = np.linalg.lstsq(x * sw[:, None], y * sw, rcond=None)[0]
        assert rows[method]["k_hat"] == pytest.approx(beta[0], rel=1e-9)
        assert rows[method]["f_bias_n"] == pytest.approx(beta[2], rel=1e-7)
        assert rows[method]["rest_m"] == pytest.approx(s["x2_hat"][0] - beta[1] / beta[0], rel=1e-7)
    beta = np.linalg.lstsq(np.column_stack([d, np.ones_like(d)]), s["f1"], rcond=None)[0]
    assert rows["naive"]["k_hat"] == pytest.approx(beta[0], rel=1e-9)
    e = s["x2"] - s["x2"][0]
    ref = np.linalg.lstsq(np.column_stack([e, np.ones_like(e)]), -s["f2"], rcond=None)[0]
    assert rows["naive"]["k_ref"] == pytest.approx(ref[0], rel=1e-9)


def _sim(delays, duration):
    config = config_from_options(
        axes="x,y", k0="60", delays=",".join(map(str, delays)), repeats=1, duration=duration
    )
    return [trial_from_table(t, "<synth>") for t in iter_synth_trials(config)]


def test_simulated_cut_biased_trial_matches_the_uncut_one_with_offsets_fitted():
    # The H-MAN preset (damping, friction, noise). The cut window moves the estimates by
    # what the model misfit does over a different set of movement phases: about 1 % on
    # 60 s trials, half of it on 120 s (docs/estimators.md), so 120 s here.
    for trial in _sim([0.0, 0.08, 0.16, 0.32], 120.0):
        s = {k: getattr(trial, k) for k in ("t", "x1", "f1", "x2_hat", "x1_tilde", "x2", "f2")}
        base = _k(estimate_trial(trial))
        cut = _trial(_cut_and_bias(s), trial.delay_s)
        fit = _k(estimate_trial(cut, offsets="fit"))
        start = _k(estimate_trial(cut))
        close = ["ols", "nwls", "reference"] + (["naive"] if trial.delay_s == 0 else [])
        for m in close:
            assert fit[m] == pytest.approx(base[m], rel=0.01), (trial.trial_id, m)
        for m in (*METHODS, "reference"):
            assert abs(start[m] / base[m] - 1) > 0.2, (trial.trial_id, m)
