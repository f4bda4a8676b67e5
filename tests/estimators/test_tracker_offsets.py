"""Tracking with --offsets fit: the recursive fits with the rest position and force bias."""

import numpy as np
import pytest

from dsest.estimators.driver import Trial, estimate_trial
from dsest.estimators.tracker import TrialTracker
from tests.estimators.dyad import dyad

KEYS = ("t", "x1", "f1", "x2_hat", "x1_tilde", "x2", "f2")


def _cut_biased(delay, duration=60.0, noise=False):
    s = dyad(
        60.0,
        delay_s=delay,
        duration_s=duration,
        noise_m=1e-5 if noise else 0.0,
        noise_n=0.02 if noise else 0.0,
    )
    s = {k: np.array(s[k][10000:], dtype=float) for k in KEYS}
    for k in ("x1", "x2_hat", "x1_tilde", "x2"):
        s[k] += 0.005
    s["f1"] += 0.3
    s["f2"] += 0.3
    return s


@pytest.mark.parametrize("estimator", ["ew", "window"])
@pytest.mark.parametrize("delay", [0.0, 0.16])
def test_offsets_fit_tracks_the_exact_k_of_a_cut_biased_trial(estimator, delay):
    s = _cut_biased(delay)
    horizon = 5.0 if estimator == "ew" else 10.0
    fit = TrialTracker(
        ("naive", "ols", "nwls"),
        estimator=estimator,
        horizon_s=horizon,
        offsets="fit",
        delay_s=delay,
    ).update(s)
    start = TrialTracker(("naive", "ols", "nwls"), estimator=estimator, horizon_s=horizon).update(s)
    exact = [1, 2] + ([0] if delay == 0 else [])  # rows of k_hat: naive, ols, nwls
    late = fit.t > fit.t[0] + 30
    for i in exact:
        assert np.allclose(fit.k_hat[i, late], 60.0, rtol=1e-6), i
        assert np.all(np.abs(start.k_hat[i, late] / 60.0 - 1) > 0.05), i
    assert np.allclose(fit.k_ref[late], 60.0, rtol=1e-6)


def test_offsets_fit_in_chunks_equals_one_call():
    s = _cut_biased(0.16, noise=True)
    whole = TrialTracker(("ols", "nwls"), horizon_s=5.0, offsets="fit", delay_s=0.16).update(s)
    tracker = TrialTracker(("ols", "nwls"), horizon_s=5.0, offsets="fit", delay_s=0.16)
    edges = [0, 1, 777, 20000, 33333, len(s["t"])]
    parts = [
        tracker.update({k: v[a:b] for k, v in s.items()})
        for a, b in zip(edges[:-1], edges[1:], strict=True)
    ]
    k = np.concatenate([p.k_hat for p in parts], axis=1)
    assert k.shape == whole.k_hat.shape
    assert np.allclose(k, whole.k_hat, rtol=1e-9, equal_nan=True)


def test_with_tau_inf_the_track_ends_at_the_batch_estimate_with_offsets():
    s = {k: v[:49001] for k, v in _cut_biased(0.16, noise=True).items()}  # ends on the grid
    rows = TrialTracker(
        ("naive", "ols", "nwls"),
        horizon_s=np.inf,
        offsets="fit",
        delay_s=0.16,
        min_excitation_m=0.0,
    ).update(s)
    # The first sample has d = 0 and is outside the dead zone; with offsets fitted the
    # origin does not change k, so the batch fit without it is the reference.
    trial = Trial(
        trial_id="t",
        axis="x",
        delay_s=0.16,
        k0_nominal=60.0,
        repeat=0,
        **{k: v[1:] for k, v in s.items()},
    )
    batch = estimate_trial(trial, offsets="fit", ci_level=None)
    for i, r in enumerate(batch):
        assert rows.k_hat[i, -1] == pytest.approx(r["k_hat"], rel=1e-8), r["method"]
