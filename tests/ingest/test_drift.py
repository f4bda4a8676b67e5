"""Clock-drift estimation and correction (dsest.ingest.drift), on analytic cases.

The robust line is checked against statsmodels' RLM with the same Huber norm; the
estimates against clocks built from the model ``t_n = (1 + ρ) t_e + c``: a packet
exchange with a held newest packet and loss (stamp path) and two analytic motions
seen through a drifting clock (cross-correlation path), where the true lag of every
window is known in closed form.
"""

import numpy as np
import pytest
import statsmodels.api as sm

from dsest.errors import ConfigError, InputError
from dsest.ingest import align, drift

RHO_PPM = 200.0
T0 = 5000.0  # the expert clock at the trial's reference instant (s)


@pytest.mark.parametrize(
    "text,mode,ppm",
    [
        (None, "none", None),
        ("none", "none", None),
        (" AUTO ", "auto", None),
        ("200", "given", 200.0),
        ("-35.5", "given", -35.5),
        ("12ppm", "given", 12.0),
        (0, "given", 0.0),
        (7.5, "given", 7.5),
    ],
)
def test_parse_drift(text, mode, ppm):
    setting = drift.parse_drift(text)
    assert (setting.mode, setting.ppm) == (mode, ppm)
    assert setting.active == (mode != "none")


@pytest.mark.parametrize("bad", ["fast", "", "nan", "inf", "20000", -1e5, True, "1e9ppm"])
def test_bad_drift_names_the_parameter(bad):
    with pytest.raises(ConfigError) as err:
        drift.parse_drift(bad)
    assert err.value.key == "drift"


def test_to_expert_clock_inverts_the_model():
    rng = np.random.default_rng(0)
    t_e = T0 + np.sort(rng.uniform(0, 60, 500))
    rho = RHO_PPM * 1e-6
    t_n = T0 + (1 + rho) * (t_e - T0)  # the novice clock with the offset at T0 added
    assert np.allclose(drift.to_expert_clock(t_n, RHO_PPM, T0), t_e, rtol=0, atol=1e-9)
    assert drift.to_expert_clock(t_n, 0.0, T0) is t_n
    # at the reference instant the offset alone is right
    assert drift.to_expert_clock(np.array([T0]), RHO_PPM, T0)[0] == T0


def test_robust_line_matches_statsmodels_huber():
    rng = np.random.default_rng(1)
    x = np.linspace(0, 20, 800)
    y = 0.3 - 2e-4 * x + 0.002 * rng.standard_normal(x.size)
    y[rng.choice(x.size, 60, replace=False)] += rng.uniform(0.05, 0.3, 60)  # late packets
    fit = drift.robust_line(x, y)
    ref = sm.RLM(y, sm.add_constant(x), M=sm.robust.norms.HuberT()).fit()
    assert fit.slope == pytest.approx(ref.params[1], rel=1e-3, abs=1e-7)
    assert fit.intercept == pytest.approx(ref.params[0], abs=1e-5)
    ols = np.polyfit(x, y, 1)[0]
    assert abs(fit.slope + 2e-4) < 0.2 * abs(ols + 2e-4)  # the outliers tilt OLS, not Huber
    # on clean data it is the least-squares line
    clean = 0.3 - 2e-4 * x + 1e-3 * np.sin(7 * x)
    lstsq = np.linalg.lstsq(np.column_stack([np.ones_like(x), x]), clean, rcond=None)[0]
    exact = drift.robust_line(x, np.polyval([-2e-4, 0.3], x))
    assert exact.slope == pytest.approx(-2e-4, rel=1e-9)
    assert drift.robust_line(x, clean).slope == pytest.approx(lstsq[1], rel=0.05)


def _exchange(rho_ppm, *, base=0.08, loss=0.05, seconds=20.0, seed=2):
    """Expert rows at 200 Hz holding the newest packet of a 1 kHz stream with loss; the
    stamps on the novice clock (offset added, right at T0) running (1 + ρ) fast."""
    rng = np.random.default_rng(seed)
    send = np.arange(-1.0, seconds, 0.001)
    arrive = np.where(rng.random(send.size) < loss, np.inf, send + base)
    rows = np.arange(0.0, seconds, 0.005)
    i = np.searchsorted(arrive, rows, side="right") - 1  # arrivals are in send order
    held = np.maximum.accumulate(np.where(np.isfinite(arrive), send, -np.inf))[i]
    return T0 + rows, T0 + (1 + rho_ppm * 1e-6) * held


@pytest.mark.parametrize("rho", [0.0, RHO_PPM, -80.0])
def test_drift_from_stamps(rho):
    t, sent = _exchange(rho)
    est = drift.drift_from_stamps(t, sent, T0)
    assert est.ppm == pytest.approx(rho, abs=1.0)
    assert est.method == "packet stamps" and est.n == t.size
    # a burst of stale packets (a 2 s outage) does not move it far
    t_b, sent_b = _exchange(rho, seed=3)
    out = (t_b > T0 + 12) & (t_b < T0 + 14)
    sent_b[out] = sent_b[np.argmax(out) - 1]
    assert drift.drift_from_stamps(t_b, sent_b, T0).ppm == pytest.approx(rho, abs=5.0)
    ols = np.polyfit(t_b - T0, sent_b - t_b, 1)[0] / 1e-6
    assert abs(ols - rho) > 10.0  # least squares would be tilted by the outage


def test_stamp_estimate_beyond_the_limit_is_bad_input():
    t, _ = _exchange(0.0)
    with pytest.raises(InputError) as err:
        drift.drift_from_stamps(t, T0 + 1.02 * (t - T0) - 0.08, T0)  # a clock 2 % fast
    assert err.value.column == "x2_hat_sent" and "10000 ppm" in err.value.problem


def _motion(u):
    return 0.02 * np.sin(0.518 * u + 0.3) + 0.004 * np.sin(1.9 * u + 1.0)


@pytest.mark.parametrize("rho,delay", [(RHO_PPM, 0.08), (0.0, 0.32), (-150.0, 0.0)])
def test_window_lags_follow_the_closed_form(rho, delay):
    """own(t) is x at the true instants t / (1 + ρ); received(t) = x(t - δ): the lag of
    received behind own at time t is exactly (1 + ρ) δ - ρ t."""
    dt = 0.005
    t = np.arange(0, 30, dt)
    own = _motion(t / (1 + rho * 1e-6))
    received = _motion(t - delay)
    centres, lags = drift.window_lags(received, own, dt, 5.0, 1.0)
    assert centres.size == 6
    truth = (1 + rho * 1e-6) * delay - rho * 1e-6 * centres
    assert np.abs(lags[1:] - truth[1:]).max() < 3e-6  # (the first window's head is history)
    # the window midpoints are the wrong times: there the error is ten times larger
    mids = (np.arange(6) + 0.5) * 5.0
    if rho:
        assert np.abs(lags - ((1 + rho * 1e-6) * delay - rho * 1e-6 * mids)).max() > 3e-5


@pytest.mark.parametrize("rho", [RHO_PPM, 0.0, -60.0])
def test_drift_from_lags_on_irregular_clocks(rho):
    rng = np.random.default_rng(4)
    seconds, delay = 30.0, 0.16
    tau_e = np.cumsum(rng.uniform(0.004, 0.006, int(seconds / 0.005)))  # expert instants
    tau_n = np.cumsum(rng.uniform(0.0035, 0.0045, int(seconds / 0.004)))
    t_recv = T0 + tau_e
    received = np.where(tau_e > delay, _motion(tau_e - delay), 0.0)
    t_own = T0 + (1 + rho * 1e-6) * tau_n  # the novice clock, offset right at T0
    est = drift.drift_from_lags(t_recv, received, t_own, _motion(tau_n), T0, max_lag_s=1.0)
    assert est.ppm == pytest.approx(rho, abs=2.0)
    assert est.method == "cross-correlation"
    # the delay estimate of the whole trial is what the drift biases
    corrected = drift.to_expert_clock(t_own, est.ppm, T0)
    grid = np.arange(T0 + 1, T0 + seconds - 1, 0.005)
    for times, off_by in ((t_own, rho * 1e-6 * seconds / 2), (corrected, 0.0)):
        lag = align.correlation_lag(
            np.interp(grid, t_recv, received), np.interp(grid, times, _motion(tau_n)), 0.005
        )
        assert lag == pytest.approx(delay - off_by, abs=2e-4)


def test_lag_estimate_needs_enough_windows_and_lag_room():
    t = T0 + np.arange(0, 12, 0.005)
    with pytest.raises(InputError, match="fewer than 3 windows") as err:
        drift.drift_from_lags(t, _motion(t - T0), t, _motion(t - T0), T0, max_lag_s=1.0)
    assert err.value.column == "x2_hat"
    with pytest.raises(InputError, match="too short"):
        drift.window_lags(np.zeros(2000), np.zeros(2000), 0.005, 5.0, 2.0)
    flat = np.zeros(6000)
    with pytest.raises(InputError, match="in the window from 0.000 s"):
        drift.window_lags(flat, flat, 0.005, 5.0, 1.0)


def test_correlation_lag_is_signed_and_estimate_delay_is_not():
    dt = 0.005
    t = np.arange(0, 10, dt)
    lead = _motion(t + 0.012)  # received ahead of own: a negative lag
    assert align.correlation_lag(lead, _motion(t), dt) == pytest.approx(-0.012, abs=2e-5)
    with pytest.raises(InputError, match="leads"):
        align.estimate_delay(lead, _motion(t), dt)
    assert align.estimate_delay(_motion(t - 0.08), _motion(t), dt) == pytest.approx(0.08, abs=2e-5)
