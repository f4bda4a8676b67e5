"""The overlap-normalised cross-correlation shared by the delay search and the track lag."""

import numpy as np
import pytest

from dsest.correlation import lagged_correlation


def _pearson(a, b, lag):
    """corr(a[j], b[j - lag]) over the overlap, the slow way."""
    n = a.size
    j = np.arange(max(lag, 0), n + min(lag, 0))
    return np.corrcoef(a[j], b[j - lag])[0, 1]


def test_matches_the_pearson_correlation_of_each_overlap():
    rng = np.random.default_rng(0)
    a = np.cumsum(rng.normal(size=300)) + 40.0  # an offset: centring keeps the precision
    b = np.roll(a, 7) + rng.normal(0, 0.5, a.size)
    lags = np.arange(-60, 61)
    r = lagged_correlation(b, a, lags)
    assert r.shape == lags.shape
    assert r == pytest.approx([_pearson(b, a, int(L)) for L in lags], abs=1e-9)
    assert lags[int(np.argmax(r))] == 7  # b(t) ~ a(t - 7 samples)


def test_constant_overlaps_have_no_correlation():
    step = np.where(np.arange(100) < 50, 0.0, 1.0)
    ramp = np.linspace(0.0, 1.0, 100)
    r = lagged_correlation(step, ramp, np.array([-60, 0, 60]))
    # at ±60 the step's part of the overlap is all 0 or all 1
    assert r[0] == -np.inf and r[2] == -np.inf and np.isfinite(r[1])
    wobble = step + 1e-9 * np.sin(np.arange(100))
    assert np.isfinite(lagged_correlation(wobble, ramp, np.array([60]))).all()
    # a floor relative to the signals' own variation counts rounding-level wobble as constant
    assert lagged_correlation(wobble, ramp, np.array([60]), floor=1e-12)[0] == -np.inf


def test_needs_two_series_of_one_length():
    with pytest.raises(ValueError, match="one length"):
        lagged_correlation(np.zeros(10), np.zeros(9), np.array([0]))
