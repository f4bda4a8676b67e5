"""Exponentially weighted RLS: batch equivalence, an independent loop, streams, steps, pauses."""

import math

import numpy as np
import pytest

from dsest.estimators.lsq import slope
from dsest.estimators.methods import METHODS
from dsest.estimators.naive import naive
from dsest.estimators.nwls import nwls
from dsest.estimators.ols import ols
from dsest.estimators.recursive import (
    DEGREE,
    TrackState,
    ew_track,
    excited,
    forgetting_factor,
    information_terms,
    tau_from_forgetting,
)
from dsest.estimators.regressions import regression_terms
from dsest.estimators.tracker import TrialTracker
from dsest.estimators.tracking_metrics import track_metrics
from tests.estimators.dyad import dyad, step_k0


def _terms(s, method, eps=1e-4):
    return regression_terms(
        method,
        f1=s["f1"],
        x1=s["x1"],
        x2_hat=s["x2_hat"],
        x1_tilde=s["x1_tilde"],
        x2_hat_0=s["x2_hat"][0],
        eps_m=eps,
    )


def _batch(s, method, n):
    """The batch estimators of dsest.estimators on the first n samples."""
    f1, x1, xh, xt = (s[c][:n] for c in ("f1", "x1", "x2_hat", "x1_tilde"))
    if method == "naive":
        return naive(f1, xh)
    if method == "ols":
        return ols(f1, x1, xh, xt)
    return nwls(f1, x1, xh, xt)


@pytest.fixture(scope="module")
def noisy():
    """20 s of a delayed dyad with sensor noise: every sample informative, nothing exact."""
    return dyad(60.0, delay_s=0.16, duration_s=20.0, noise_m=2e-5, noise_n=0.02, seed=3)


@pytest.mark.parametrize("method", METHODS)
def test_lambda_one_equals_the_batch_estimate(noisy, method):
    y, phi, w = _terms(noisy, method)
    at = np.array([50, 999, 5000, 12345, noisy["t"].size - 1])
    track, _ = ew_track(
        noisy["t"], y, phi, w, tau_s=math.inf, degree=DEGREE[method], min_excitation_m=0.0, at=at
    )
    for i, n in enumerate(at):
        assert track.k_hat[i] == pytest.approx(_batch(noisy, method, n + 1), rel=1e-9, abs=0)


@pytest.mark.parametrize("method", METHODS)
@pytest.mark.parametrize("tau", [0.03, 0.7])  # 0.03 s: 133 time constants, several blocks
def test_matches_a_plain_rls_loop_with_forgetting(noisy, method, tau):
    """The classic RLS recursion (gain, covariance P, forgetting factor) sample by sample."""
    y, phi, w = _terms(noisy, method)
    n = 4000
    t, y, phi = noisy["t"][:n], y[:n], phi[:n]
    w = np.ones(n) if w is None else w[:n]
    lam = forgetting_factor(tau, t[1] - t[0])
    k, p = 0.0, 1e30  # a flat prior
    expected = np.empty(n)
    for i in range(n):
        # P_i = (lam / P_{i-1} + w phi^2)^-1 in the cancellation-free scalar form.
        p = p / (lam + w[i] * phi[i] * phi[i] * p)
        k += p * w[i] * phi[i] * (y[i] - phi[i] * k)
        expected[i] = k
    track, _ = ew_track(t, y, phi, w, tau_s=tau, degree=DEGREE[method], min_excitation_m=0.0)
    np.testing.assert_allclose(track.k_hat[20:], expected[20:], rtol=1e-8)


def test_irregular_sample_times_forget_by_elapsed_time():
    rng = np.random.default_rng(1)
    n = 3000
    t = np.cumsum(rng.uniform(0.2e-3, 3e-3, n))
    phi = np.sin(2 * t) + 0.3 * rng.normal(size=n)
    y = 50.0 * phi * (1 + 0.1 * np.sin(t)) + rng.normal(size=n)
    tau = 0.4
    num, den = phi * y, phi * phi
    mask = excited(den, 2, 0.05)
    # Only excited samples update the sums, and they forget by the time since the previous
    # sample (the clock stands still over samples that are not excited).
    big_n = big_d = 0.0
    expected = []
    last = None
    for i in range(n):
        if mask[i]:
            step = 0.0 if i == 0 else t[i] - t[i - 1]
            lam = math.exp(-step / tau)
            big_n, big_d = lam * big_n + num[i], lam * big_d + den[i]
            last = i
        expected.append(big_n / big_d if last is not None else np.nan)
    track, _ = ew_track(t, y, phi, tau_s=tau, degree=2, min_excitation_m=0.05)
    np.testing.assert_allclose(track.k_hat, expected, rtol=1e-10)
    assert not mask.all() and mask.any()


@pytest.mark.parametrize("tau", [0.05, 5.0, math.inf])
def test_chunks_give_the_same_track_as_one_call(noisy, tau):
    y, phi, w = _terms(noisy, "nwls")
    t = noisy["t"]
    whole, end = ew_track(t, y, phi, w, tau_s=tau, degree=3)
    rng = np.random.default_rng(7)
    cuts = np.concatenate(
        [[0], np.sort(rng.choice(np.arange(1, t.size), 30, replace=False)), [t.size]]
    )
    state, parts = None, []
    for a, b in zip(cuts[:-1], cuts[1:], strict=True):
        part, state = ew_track(t[a:b], y[a:b], phi[a:b], w[a:b], tau_s=tau, degree=3, state=state)
        parts.append(part)
    for field in ("k_hat", "memory_s", "stale_s"):
        np.testing.assert_allclose(
            np.concatenate([getattr(p, field) for p in parts]),
            getattr(whole, field),
            rtol=1e-11,
            atol=1e-12,
        )
    np.testing.assert_allclose(state.sums, end.sums, rtol=1e-11)


@pytest.mark.parametrize("delay", [0.0, 0.16])
def test_converges_to_the_batch_value_on_a_constant_k0_trial(delay):
    s = dyad(60.0, delay_s=delay, duration_s=40.0)
    tracker = TrialTracker(METHODS, horizon_s=5.0)
    rows = tracker.update(s)
    late = rows.t >= 15.0
    for i, method in enumerate(METHODS):
        batch = _batch(s, method, s["t"].size)
        if method == "naive" and delay > 0:
            # Biased by the delay, and the bias changes over the cycle; averaged over whole
            # cycles the track comes back to the batch value.
            assert abs(batch - 60.0) > 1.0
            period = 2 * np.pi / 0.518
            cycle = rows.t >= rows.t[-1] - 2 * period
            assert np.mean(rows.k_hat[i][cycle]) == pytest.approx(batch, rel=0.05)
            continue
        np.testing.assert_allclose(rows.k_hat[i][late], batch, rtol=1e-9)


def test_noisy_constant_trial_stays_close_to_the_batch_value():
    s = dyad(120.0, delay_s=0.08, duration_s=60.0, noise_m=1e-5, noise_n=0.01, seed=5)
    rows = TrialTracker(("nwls",), horizon_s=5.0).update(s)
    batch = _batch(s, "nwls", s["t"].size)
    late = rows.t >= 15.0
    assert np.max(np.abs(rows.k_hat[0][late] / batch - 1)) < 0.01


@pytest.mark.parametrize("tau", [2.0, 5.0])
def test_step_60_to_120_settles_within_3_tau_plus_the_round_trip(tau):
    delay = 0.16
    t = np.arange(60000) / 1000.0
    s = dyad(step_k0(t), delay_s=delay)
    rows = TrialTracker(METHODS, horizon_s=tau).update(s)
    metrics = {
        m: track_metrics(rows.t, rows.k_hat[i], rows.k0_true, steady_after_s=3 * tau + 2 * delay)
        for i, m in enumerate(METHODS)
    }
    for m in ("ols", "nwls"):
        assert metrics[m].n_changes == 1 and metrics[m].change_t_s == pytest.approx(30.0)
        assert metrics[m].settled
        assert metrics[m].settling_s <= 3 * tau + 2 * delay
        # It lags by about tau ln 2 plus the one-way delay (more when the step falls where
        # the regressor carries little information): never less than the delay.
        assert delay <= metrics[m].lag_s <= 1.5 * tau + 2 * delay
        assert abs(metrics[m].ss_bias_pct) < 1.5
    # The naive estimator keeps the error of the delay.
    assert metrics["naive"].ss_ape_pct > 3 * metrics["nwls"].ss_ape_pct
    assert metrics["naive"].ss_bias_pct < -2.0


def _pause_trial(rest_s=3600.0, rate=1000.0, noise_m=1e-5, noise_n=0.01):
    """60 s of motion (k0 = 60), an hour at rest (sensor noise only), 60 s at k0 = 120."""
    a = dyad(60.0, delay_s=0.08, duration_s=60.0, rate_hz=rate)
    b = dyad(120.0, delay_s=0.08, duration_s=60.0, rate_hz=rate)
    n_rest = int(rest_s * rate)
    rng = np.random.default_rng(11)
    out = {}
    for c in ("x1", "f1", "x2_hat", "x1_tilde", "x2", "f2", "k0_true"):
        rest = np.zeros(n_rest) if c != "k0_true" else np.full(n_rest, 60.0)
        out[c] = np.concatenate([a[c], rest, b[c]])
    n = out["x1"].size
    for c in ("x1", "x2_hat", "x1_tilde", "x2"):
        out[c] = out[c] + rng.normal(scale=noise_m, size=n)
    for c in ("f1", "f2"):
        out[c] = out[c] + rng.normal(scale=noise_n, size=n)
    out["t"] = np.arange(n) / rate
    return out, 60.0, 60.0 + rest_s


def test_an_hour_long_pause_neither_winds_up_nor_forgets():
    s, rest_start, rest_end = _pause_trial()
    at = np.arange(0, s["t"].size, 20)
    tg = s["t"][at]
    y, phi, w = _terms(s, "nwls")
    guarded, _ = ew_track(s["t"], y, phi, w, tau_s=5.0, degree=3, at=at)
    assert np.isfinite(guarded.k_hat[tg > 1.0]).all()
    pause = (tg > rest_start + 1.0) & (tg < rest_end)
    k_before = guarded.k_hat[pause][0]
    assert k_before == pytest.approx(60.0, rel=0.01)
    # Frozen during the hour: the noise neither moves the estimate nor ages it.
    assert np.max(np.abs(guarded.k_hat[pause] - k_before)) < 1e-9 * k_before
    assert np.ptp(guarded.memory_s[pause]) < 1e-9
    assert guarded.memory_s[pause][0] == pytest.approx(5.0, rel=0.01)
    assert guarded.stale_s[pause][-1] == pytest.approx(rest_end - rest_start, abs=0.1)
    # When the motion resumes (now at 120 N/m) the track follows within 3 tau + 2 delay.
    after = tg >= rest_end + 3 * 5.0 + 2 * 0.08
    np.testing.assert_allclose(guarded.k_hat[after], 120.0, rtol=0.1)
    # Without the dead zone the noise at rest takes over: the estimate wanders off.
    unguarded, _ = ew_track(s["t"], y, phi, w, tau_s=5.0, degree=3, min_excitation_m=0.0, at=at)
    assert np.nanmax(np.abs(unguarded.k_hat[pause] / 60.0 - 1)) > 0.5


def test_the_classic_covariance_form_winds_up_over_the_pause():
    """Why the guard exists: P = 1/D grows by 1/lambda per resting sample until it overflows."""
    lam = forgetting_factor(5.0, 1e-3)
    n_rest = 3_600_000
    assert math.log(1.0) - n_rest * math.log(lam) > math.log(np.finfo(float).max)


def test_excitation_threshold_and_degrees():
    den = np.array([0.0, 1e-7, 1e-6, 4e-6])
    np.testing.assert_array_equal(excited(den, 2, 1e-3), [False, False, True, True])
    np.testing.assert_array_equal(excited(den, 2, 0.0), [False, True, True, True])
    assert DEGREE == {"naive": 2, "ols": 4, "nwls": 3, "reference": 2}
    num, den = information_terms(np.array([2.0]), np.array([3.0]), np.array([0.5]))
    assert (num[0], den[0]) == (3.0, 4.5)


def test_reference_regression_on_the_novice_side(noisy):
    y, phi, w = regression_terms("reference", f2=noisy["f2"], x2=noisy["x2"], x2_0=noisy["x2"][0])
    track, _ = ew_track(
        noisy["t"],
        y,
        phi,
        w,
        tau_s=math.inf,
        degree=2,
        min_excitation_m=0.0,
        at=np.array([noisy["t"].size - 1]),
    )
    assert track.k_hat[0] == pytest.approx(
        -slope(noisy["f2"], noisy["x2"] - noisy["x2"][0]), rel=1e-9
    )


def test_no_estimate_before_the_first_excited_sample():
    t = np.arange(10) * 0.01
    phi = np.array([0, 0, 0, 0.01, 0.02, 0, 0, 0, 0, 0], dtype=float)
    track, state = ew_track(t, 5 * phi, phi, tau_s=1.0, degree=2, min_excitation_m=1e-3)
    assert np.isnan(track.k_hat[:3]).all() and np.isnan(track.stale_s[:3]).all()
    np.testing.assert_allclose(track.k_hat[3:], 5.0)
    np.testing.assert_allclose(track.stale_s[4:], t[4:] - t[4])
    assert state.last_excited_t == pytest.approx(0.04)
    assert isinstance(state, TrackState)


def test_forgetting_factor_and_time_constant_are_inverse():
    assert forgetting_factor(5.0, 1e-3) == pytest.approx(math.exp(-2e-4))
    assert tau_from_forgetting(forgetting_factor(5.0, 1e-3), 1e-3) == pytest.approx(5.0)
    assert forgetting_factor(math.inf, 1e-3) == 1.0
    assert tau_from_forgetting(1.0, 1e-3) == math.inf
    with pytest.raises(ValueError):
        forgetting_factor(0.0, 1e-3)
    with pytest.raises(ValueError):
        tau_from_forgetting(1.5, 1e-3)


def test_bad_arguments_are_refused():
    t = np.arange(5.0)
    with pytest.raises(ValueError):
        ew_track(t, t, t, tau_s=-1.0)
    with pytest.raises(ValueError):
        ew_track(t, t[:4], t)
    with pytest.raises(ValueError):
        ew_track(t, t, t, at=np.array([3, 1]))
    with pytest.raises(ValueError):
        regression_terms("magic", f1=t, x2_hat=t, x2_hat_0=0.0)
