"""The centred Savitzky-Golay differentiator: exact on quadratics, no lag, the documented bias."""

import numpy as np
import pytest

from dsest.estimators.derivative import (
    NonUniformSampling,
    sampling_step,
    velocity,
    window_samples,
)


def test_exact_on_a_quadratic_including_the_ends():
    t = np.arange(500) / 1000
    x = 0.3 + 0.2 * t - 1.5 * t**2
    np.testing.assert_allclose(velocity(x, 1e-3), 0.2 - 3.0 * t, atol=1e-10)


@pytest.mark.parametrize("omega", [0.518, 2.0, 2 * np.pi * 2])
def test_sinusoid_matches_the_documented_gain_and_has_no_lag(omega):
    h, window = 1e-3, 0.05
    t = np.arange(20000) * h
    v = velocity(np.sin(omega * t), h, window)
    u = omega * window_samples(window, h) // 2 * h  # omega times the half-window
    gain = 3 * (np.sin(u) - u * np.cos(u)) / u**3  # the discrete window is within 0.1 %
    inner = slice(100, -100)
    expected = gain * omega * np.cos(omega * t)
    np.testing.assert_allclose(v[inner], expected[inner], atol=2e-3 * omega * gain + 1e-9)
    # no lag: the error is not the one of a velocity shifted by even one sample
    lagged = gain * omega * np.cos(omega * (t - h))
    assert np.max(np.abs(v - expected)[inner]) < 0.5 * np.max(np.abs(lagged - expected)[inner])


def test_window_is_odd_and_rounded():
    assert window_samples(0.05, 1e-3) == 51
    assert window_samples(0.05, 2e-3) == 25
    assert window_samples(1e-6, 1e-3) == 3
    with pytest.raises(ValueError, match="positive"):
        window_samples(0.0, 1e-3)


def test_short_signals():
    x = np.array([0.0, 1.0, 4.0, 9.0, 16.0])
    np.testing.assert_allclose(velocity(x, 1.0, window_s=100.0), 2 * np.arange(5), atol=1e-12)
    np.testing.assert_allclose(velocity(np.array([0.0, 2.0]), 0.5), [4.0, 4.0])
    assert velocity(np.array([1.0]), 1.0).tolist() == [0.0]


def test_sampling_step_and_non_uniform_times():
    t = np.arange(100) * 0.002 + 5.0
    assert sampling_step(t) == pytest.approx(0.002)
    jittered = t + np.r_[0, np.full(99, 1e-7)]
    assert sampling_step(jittered) == pytest.approx(0.002)
    t[50:] += 0.001
    with pytest.raises(NonUniformSampling, match="not uniformly spaced"):
        sampling_step(t)
