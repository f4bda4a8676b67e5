"""Alignment: the uniform grid, interpolation, shifts with zero history, gaps, delay estimates."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from dsest.errors import InputError
from dsest.ingest import align

OMEGA = 0.518


def _irregular(rng, duration, rate, jitter=0.2, start=0.0):
    steps = (1 + rng.uniform(-jitter, jitter, size=int(duration * rate))) / rate
    t = start + np.concatenate([[0.0], np.cumsum(steps)])
    return t[t <= start + duration]


def _x(t, lag=0.0):
    """A smooth trajectory that rests at 0 before 0: (1 - cos) ramp into a sinusoid."""
    s = t - lag
    return np.where(s > 0, 0.05 * np.sin(OMEGA * s) * (1 - np.exp(-s)), 0.0)


def test_uniform_grid_and_median_rate():
    g = align.uniform_grid(1.0, 2.0, 200.0)
    assert g.size == 201 and g[0] == 1.0 and abs(g[-1] - 2.0) < 1e-12
    assert np.allclose(np.diff(g), 0.005)
    t = np.array([0.0, 0.004, 0.009, 0.014, 0.02])
    assert align.median_rate(t) == pytest.approx(200.0)


def test_sample_history_zero_and_hold():
    t = np.array([1.0, 2.0, 3.0])
    v = np.array([5.0, 7.0, 9.0])
    at = np.array([0.5, 1.0, 1.5, 3.0])
    assert list(align.sample(t, v, at, "zero")) == [0.0, 5.0, 6.0, 9.0]
    assert list(align.sample(t, v, at, "hold")) == [5.0, 5.0, 6.0, 9.0]
    with pytest.raises(ValueError):
        align.sample(t, v, at, "mirror")


def test_find_gap_only_inside_the_window():
    t = np.array([0.0, 0.01, 0.02, 0.5, 0.51, 0.52, 2.0])
    assert align.find_gap(t, 0.0, 0.45, 0.1) == (0.02, 0.5)  # the gap overlaps the window
    assert align.find_gap(t, 0.5, 0.52, 0.1) is None
    assert align.find_gap(t, 0.51, 1.0, 0.1) == (0.52, 2.0)
    assert align.find_gap(t, -5.0, 0.015, 0.1) is None  # before the first sample: history


def _channels(rng, delay, rate=200.0, duration=20.0, novice_offset=0.0, logged=True):
    te = _irregular(rng, duration, rate)
    tn = _irregular(rng, duration, rate)
    ch = {
        "x1": (te, 1.5 * _x(te, -0.3)),
        "f1": (te, np.cos(OMEGA * te)),
        "x2": (tn + novice_offset, _x(tn)),
        "f2": (tn + novice_offset, -60 * _x(tn)),
    }
    if logged:
        ch["x2_hat"] = (te, _x(te, delay))
    return ch


def test_align_resamples_irregular_samples_within_the_interpolation_error():
    rng = np.random.default_rng(1)
    ch = _channels(rng, 0.08)
    a = align.align(ch, delay_s=0.08)
    t = a.signals["t"]
    assert t[0] == 0.0 and np.allclose(np.diff(t), np.diff(t)[0])
    assert a.rate_hz == pytest.approx(200.0, rel=0.01)
    # linear interpolation error of a 0.05 m sinusoid at 5 ms steps: < A w^2 h^2 / 8
    bound = 0.05 * OMEGA**2 * (1.2 / 200) ** 2 / 8 + 0.05 * (1.2 / 200) ** 2  # + ramp term
    abs_t = t + a.start_s
    assert np.max(np.abs(a.signals["x2_hat"] - _x(abs_t, 0.08))) < bound
    assert np.max(np.abs(a.signals["x2"] - _x(abs_t))) < bound
    assert a.derived == ("x1_tilde",)
    # derived x1_tilde is x1 shifted by 2 delta, zero before the first sample
    want = 1.5 * _x(abs_t - 0.16, -0.3) * (abs_t - 0.16 >= ch["x1"][0][0])
    assert np.max(np.abs(a.signals["x1_tilde"] - want)) < bound


def test_derived_x2_hat_and_clock_offset():
    rng = np.random.default_rng(2)
    ch = _channels(rng, 0.16, novice_offset=0.0, logged=False)
    a = align.align(ch, delay_s=0.16)
    assert a.derived == ("x2_hat", "x1_tilde")
    abs_t = a.signals["t"] + a.start_s
    assert np.max(np.abs(a.signals["x2_hat"] - _x(abs_t, 0.16))) < 1e-6
    assert np.all(a.signals["x2_hat"][abs_t < 0.16] == 0.0)  # zero history
    hold = align.align({k: (t, v + 0.3) for k, (t, v) in ch.items()}, delay_s=0.16, history="hold")
    assert np.allclose(hold.signals["x2_hat"][abs_t < 0.16], 0.3)


def test_explicit_rate_and_window():
    rng = np.random.default_rng(3)
    ch = _channels(rng, 0.0)
    a = align.align(ch, delay_s=0.0, rate_hz=100.0, window=(2.0, 12.0))
    assert a.rate_hz == 100.0 and a.start_s == 2.0
    assert a.signals["t"].size == 1001
    assert abs(a.signals["t"][-1] - 10.0) < 1e-9
    # a window cut from a longer log uses the real samples before it, not zero history
    abs_t = a.signals["t"] + a.start_s
    assert np.max(np.abs(a.signals["x1_tilde"] - 1.5 * _x(abs_t, -0.3))) < 1e-5
    with pytest.raises(InputError, match="starts at -5 s, before the expert logs"):
        align.align(ch, delay_s=0.0, window=(-5.0, None))


def test_a_gap_is_an_error_naming_channel_and_time():
    rng = np.random.default_rng(4)
    ch = _channels(rng, 0.08)
    t, v = ch["f1"]
    keep = (t < 7.0) | (t > 7.3)
    ch["f1"] = (t[keep], v[keep])
    with pytest.raises(InputError) as info:
        align.align(ch, delay_s=0.08)
    assert info.value.column == "f1"
    assert "from t = 6.99" in info.value.problem and "to 7.30" in info.value.problem
    assert "--max-gap" in info.value.problem
    a = align.align(ch, delay_s=0.08, max_gap_s=0.5)  # a larger limit bridges it
    assert np.isfinite(a.signals["f1"]).all()


def test_novice_starting_late_and_no_overlap_are_errors():
    rng = np.random.default_rng(5)
    ch = _channels(rng, 0.0, novice_offset=3.0)
    with pytest.raises(InputError, match="starts 3.0.. s after the trial start") as info:
        align.align(ch, delay_s=0.0)
    assert info.value.column in ("x2", "f2")
    ch = _channels(rng, 0.0, novice_offset=-30.0)
    with pytest.raises(InputError, match="do not overlap"):
        align.align(ch, delay_s=0.0)


def test_missing_channels():
    rng = np.random.default_rng(6)
    ch = _channels(rng, 0.0, logged=False)
    del ch["x2"]
    with pytest.raises(InputError, match="required"):
        align.align(ch, delay_s=0.0)
    ch = _channels(rng, 0.0, logged=False)
    with pytest.raises(InputError, match="without a logged x2_hat"):
        align.align(ch, delay_s=None)


@pytest.mark.parametrize("delay", [0.0, 0.08, 0.16, 0.32, 0.0123, 0.2475])
def test_estimate_delay_within_a_tenth_of_a_sample(delay):
    rng = np.random.default_rng(7)
    dt = 0.005
    t = np.arange(0, 20, dt)
    own = _x(t) + rng.normal(scale=1e-5, size=t.size)
    received = _x(t, delay) + rng.normal(scale=1e-5, size=t.size)
    est = align.estimate_delay(received, own, dt)
    assert abs(est - delay) < 0.1 * dt


@settings(max_examples=25, deadline=None)
@given(
    delay=st.floats(0.0, 0.5),
    rate=st.sampled_from([100.0, 200.0, 500.0]),
    offset=st.floats(-0.2, 0.2),
)
def test_estimate_delay_property_any_delay_rate_and_dc_offset(delay, rate, offset):
    dt = 1.0 / rate
    t = np.arange(0, 15, dt)
    est = align.estimate_delay(_x(t, delay) + offset, _x(t) + offset, dt)
    assert abs(est - delay) < 0.05 * dt


def test_estimate_delay_errors():
    dt = 0.005
    t = np.arange(0, 20, dt)
    with pytest.raises(InputError, match="leads x2"):
        align.estimate_delay(_x(t, -0.2), _x(t, 0.0), dt)
    with pytest.raises(InputError, match="search limit"):
        align.estimate_delay(_x(t, 0.6), _x(t), dt, max_delay_s=0.3)
    with pytest.raises(InputError, match="constant"):
        align.estimate_delay(np.zeros(t.size), _x(t), dt)


def test_align_auto_delay():
    rng = np.random.default_rng(8)
    ch = _channels(rng, 0.16)
    a = align.align(ch, delay_s=None)
    assert abs(a.delay_s - 0.16) < 0.1 / a.rate_hz
    assert a.derived == ("x1_tilde",)


def test_packet_timestamps_replace_the_shifts():
    """x1 and x2 sampled at the stamps (irregular rows, jittered delays); the realised
    delays are t - sent; without stamps the shifts and a constant delay column."""
    rng = np.random.default_rng(3)
    te = _irregular(rng, 10.0, 200.0)
    tn = _irregular(rng, 10.5, 250.0, start=-0.5)
    d2 = 0.08 + 0.01 * np.abs(rng.standard_normal(te.size))
    d1 = 2 * d2 + 0.005 * rng.random(te.size)
    sent2 = np.maximum.accumulate(te - d2)  # a newest-packet receiver: never backwards
    sent1 = np.maximum.accumulate(te - d1)
    ch = {
        "x1": (te, _x(te, -0.3)),
        "f1": (te, np.cos(OMEGA * te)),
        "x2": (tn, _x(tn)),
        "f2": (tn, -60 * _x(tn)),
        "x2_hat_sent": (te, sent2),
        "x1_tilde_sent": (te, sent1),
    }
    a = align.align(ch, delay_s=0.08)
    grid = a.signals["t"] + a.start_s
    at2, at1 = np.interp(grid, te, sent2), np.interp(grid, te, sent1)
    assert a.stamped == ("x2_hat", "x1_tilde") and a.derived == () and a.observer == "echo"
    assert np.allclose(a.delays["delay_x2_hat_s"], grid - at2, atol=1e-12)
    assert np.allclose(a.delays["delay_x1_tilde_s"], grid - at1, atol=1e-12)
    # x1 at the echoed times (history 0 before te[0]) and x2 at the send times
    assert np.allclose(a.signals["x1_tilde"], align.sample(te, _x(te, -0.3), at1), atol=1e-15)
    assert np.max(np.abs(a.signals["x1_tilde"] - _x(at1, -0.3) * (at1 >= 0))) < 1e-6
    assert np.max(np.abs(a.signals["x2_hat"] - _x(at2))) < 1e-6
    # the fixed shift is measurably different under this jitter
    assert np.max(np.abs(a.signals["x1_tilde"] - _x(grid - 0.16, -0.3) * (grid >= 0.16))) > 1e-4
    # only x2 stamped: x1_tilde shifted (observer "shift"), its delay the constant 2δ
    b = align.align({k: v for k, v in ch.items() if k != "x1_tilde_sent"}, delay_s=0.08)
    assert b.observer == "shift" and b.derived == ("x1_tilde",) and b.stamped == ("x2_hat",)
    assert np.all(b.delays["delay_x1_tilde_s"] == 0.16)
    # a logged x2_hat keeps its values; no stamps at all: no delay columns
    logged = {**ch, "x2_hat": (te, np.full(te.size, 0.01))}
    c = align.align(logged, delay_s=0.08)
    assert np.all(c.signals["x2_hat"] == 0.01) and c.stamped == ("x1_tilde",)
    assert (
        align.align({k: v for k, v in ch.items() if not k.endswith("_sent")}, delay_s=0.08).delays
        is None
    )


def test_check_stamps_causality_and_order():
    t = np.arange(5) * 0.01
    align.check_stamps("x2_hat_sent", t, t - 0.05, 0.005)
    align.check_stamps("x2_hat_sent", t, t + 0.004, 0.005)  # within the tolerance
    with pytest.raises(InputError, match="sample 3: sent at .* cannot arrive before") as err:
        align.check_stamps("x2_hat_sent", t, np.where(t > 0.015, t + 0.02, t), 0.005)
    assert err.value.column == "x2_hat_sent"
    back = np.array([0.0, 0.01, 0.005, 0.02, 0.03]) - 0.05
    with pytest.raises(InputError, match="sample 3: the stamps go backwards"):
        align.check_stamps("x1_tilde_sent", t, back, 0.005)
    align.check_stamps("x1_tilde_sent", t, back, 0.005, monotonic=False)
