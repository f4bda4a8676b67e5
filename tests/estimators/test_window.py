"""Sliding-window batch estimate: equals the batch fit over the window, streams, pauses."""

import math

import numpy as np
import pytest

from dsest.estimators.lsq import slope
from dsest.estimators.methods import METHODS
from dsest.estimators.recursive import DEGREE, ew_track, excited, information_terms
from dsest.estimators.tracker import TrialTracker
from dsest.estimators.window import WindowState, window_track
from tests.estimators.dyad import dyad, step_k0
from tests.estimators.test_recursive import _terms


@pytest.fixture(scope="module")
def noisy():
    return dyad(120.0, delay_s=0.08, duration_s=20.0, noise_m=2e-5, noise_n=0.02, seed=2)


@pytest.mark.parametrize("method", METHODS)
def test_equals_the_batch_fit_over_the_last_window(noisy, method):
    y, phi, w = _terms(noisy, method)
    t = noisy["t"]
    at = np.array([10, 1000, 2999, 3000, 3001, 7777, t.size - 1])
    track, _ = window_track(
        t, y, phi, w, window_s=3.0, degree=DEGREE[method], min_excitation_m=0.0, at=at
    )
    for i, n in enumerate(at):
        # t_n - W < t_i <= t_n, with W shortened by 1e-9 relative so that a sample on the
        # boundary is outside whatever the rounding of t_n - W.
        j = np.searchsorted(t, t[n] - 3.0 * (1 - 1e-9), side="right")
        ww = None if w is None else w[j : n + 1]
        assert track.k_hat[i] == pytest.approx(slope(y[j : n + 1], phi[j : n + 1], ww), rel=1e-9)
        assert track.memory_s[i] == pytest.approx(min(t[n] - t[0], 3.0), abs=2e-3)


def test_dead_zone_samples_are_left_out_and_do_not_count_as_time(noisy):
    y, phi, w = _terms(noisy, "naive")
    t = noisy["t"]
    threshold = 0.01  # m: leaves out the samples near the zero crossings of d
    mask = excited(information_terms(y, phi)[1], 2, threshold)
    assert 0.05 < 1 - mask.mean() < 0.9
    track, _ = window_track(t, y, phi, window_s=2.0, degree=2, min_excitation_m=threshold)
    # The window holds the excited samples of the last 2 s of excited time.
    step = np.where(mask, np.diff(t, prepend=t[0]), 0.0)
    clock = np.cumsum(step)
    for n in (4000, 12000, t.size - 1):
        inside = (clock > clock[n] - 2.0 * (1 - 1e-9)) & mask
        inside[n + 1 :] = False
        assert track.k_hat[n] == pytest.approx(slope(y[inside], phi[inside]), rel=1e-9)


@pytest.mark.parametrize("window", [0.5, 4.0, math.inf])
def test_chunks_give_the_same_track_as_one_call(noisy, window):
    y, phi, w = _terms(noisy, "ols")
    t = noisy["t"]
    whole, _ = window_track(t, y, phi, w, window_s=window, degree=4)
    rng = np.random.default_rng(4)
    cuts = np.concatenate(
        [[0], np.sort(rng.choice(np.arange(1, t.size), 25, replace=False)), [t.size]]
    )
    state, parts = None, []
    for a, b in zip(cuts[:-1], cuts[1:], strict=True):
        part, state = window_track(t[a:b], y[a:b], phi[a:b], window_s=window, degree=4, state=state)
        parts.append(part)
        assert isinstance(state, WindowState)
        # The state keeps one window of samples (and the one before it), not the trial.
        if math.isfinite(window) and state.clock_s > window:
            reach = window * (1 - 1e-9)
            assert state.tail_clock[0] <= state.clock_s - reach < state.tail_clock[1]
    # Cumulative sums differenced over a short window: agree to the rounding of the totals.
    np.testing.assert_allclose(np.concatenate([p.k_hat for p in parts]), whole.k_hat, rtol=1e-9)


def test_an_infinite_window_is_the_running_batch_like_tau_inf(noisy):
    y, phi, w = _terms(noisy, "nwls")
    a, _ = window_track(noisy["t"], y, phi, w, window_s=math.inf, degree=3)
    b, _ = ew_track(noisy["t"], y, phi, w, tau_s=math.inf, degree=3)
    np.testing.assert_allclose(a.k_hat, b.k_hat, rtol=1e-10)


def test_a_step_is_exact_once_the_window_has_passed_it():
    delay, window = 0.16, 6.0
    t = np.arange(60000) / 1000.0
    s = dyad(step_k0(t), delay_s=delay)
    rows = TrialTracker(("naive", "ols", "nwls"), estimator="window", horizon_s=window).update(s)
    # The window spans W seconds of excited motion: a little longer than W of wall time.
    clean = rows.t >= 30.0 + delay + window + 0.5
    before = (rows.t >= window) & (rows.t < 30.0)
    for i in (1, 2):  # OLS and NWLS are exact on the quasi-static dyad
        np.testing.assert_allclose(rows.k_hat[i][clean], 120.0, rtol=1e-9)
        np.testing.assert_allclose(rows.k_hat[i][before], 60.0, rtol=1e-9)
    assert np.mean(rows.k_hat[0][clean]) < 0.98 * 120.0  # naive stays biased


def test_bad_window_is_refused():
    t = np.arange(5.0)
    with pytest.raises(ValueError):
        window_track(t, t, t, window_s=0.0)
    with pytest.raises(ValueError):
        window_track(t, t[:3], t, window_s=1.0)
