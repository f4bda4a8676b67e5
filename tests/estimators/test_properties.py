"""Hypothesis properties of the estimators (docs/estimators.md)."""

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from dsest.estimators.naive import naive
from dsest.estimators.nwls import nwls
from dsest.estimators.ols import ols
from tests.builders import spring_signals

k0s = st.floats(min_value=5.0, max_value=500.0)
lags = st.floats(min_value=0.05, max_value=1.0)
amplitudes = st.floats(min_value=0.005, max_value=0.1)
scales = st.floats(min_value=1e-3, max_value=1e3)
delays = st.sampled_from([0.0, 0.08, 0.16, 0.32])


def _all(s, eps=1e-4):
    return (
        naive(s["f1"], s["x2_hat"]),
        ols(s["f1"], s["x1"], s["x2_hat"], s["x1_tilde"]),
        nwls(s["f1"], s["x1"], s["x2_hat"], s["x1_tilde"], eps),
    )


def _noisy(s, seed):
    rng = np.random.default_rng(seed)
    return {
        k: v + rng.normal(scale=1e-3 * (np.abs(v).max() + 1e-9), size=v.size) if k != "t" else v
        for k, v in s.items()
    }


@settings(max_examples=40, deadline=None)
@given(k0=k0s, lag=lags, amplitude=amplitudes)
def test_exact_spring_without_delay_recovered_by_all(k0, lag, amplitude):
    s = spring_signals(k0=k0, delay_s=0.0, n=800, lag_s=lag, amplitude_m=amplitude)
    for k in _all(s):
        assert abs(k - k0) <= 1e-9 * k0


offsets = st.floats(min_value=-1.0, max_value=1.0)


@settings(max_examples=40, deadline=None)
@given(offset=offsets, delay=delays, seed=st.integers(0, 2**16))
def test_shifting_all_positions_leaves_estimates_unchanged(offset, delay, seed):
    # Every estimator uses only position differences: a common offset (another origin) cancels.
    s = _noisy(spring_signals(k0=90.0, delay_s=delay, n=800), seed)
    shifted = dict(s)
    for name in ("x1", "x2_hat", "x1_tilde"):
        shifted[name] = s[name] + offset
    np.testing.assert_allclose(_all(shifted), _all(s), rtol=1e-7)


@settings(max_examples=40, deadline=None)
@given(c=scales, delay=delays, seed=st.integers(0, 2**16))
def test_scaling_positions_scales_estimates_inversely(c, delay, seed):
    # A change of length unit (c = 1000: m -> mm) divides a stiffness by c; with eps in the
    # same unit the estimates are otherwise unchanged (no hidden length scale).
    s = _noisy(spring_signals(k0=90.0, delay_s=delay, n=800), seed)
    scaled = dict(s)
    for name in ("x1", "x2_hat", "x1_tilde"):
        scaled[name] = c * s[name]
    base = np.array(_all(s, eps=1e-4))
    after = np.array(_all(scaled, eps=c * 1e-4))
    np.testing.assert_allclose(c * after, base, rtol=1e-9)


@settings(max_examples=40, deadline=None)
@given(c=scales, delay=delays, seed=st.integers(0, 2**16))
def test_scaling_forces_scales_estimates(c, delay, seed):
    s = _noisy(spring_signals(k0=90.0, delay_s=delay, n=800), seed)
    scaled = dict(s, f1=c * s["f1"])
    np.testing.assert_allclose(_all(scaled), c * np.array(_all(s)), rtol=1e-9)


@settings(max_examples=40, deadline=None)
@given(delay=delays, seed=st.integers(0, 2**16))
def test_nwls_with_huge_eps_equals_ols(delay, seed):
    s = _noisy(spring_signals(k0=90.0, delay_s=delay, n=800), seed)
    k_ols = ols(s["f1"], s["x1"], s["x2_hat"], s["x1_tilde"])
    k_nwls = nwls(s["f1"], s["x1"], s["x2_hat"], s["x1_tilde"], eps=1e12)
    assert abs(k_nwls - k_ols) <= 1e-9 * abs(k_ols)
