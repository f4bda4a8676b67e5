"""Short-trial intervals: statsmodels' HAC, the analytic white and AR(1) cases, the bootstrap."""

import math

import numpy as np
import pytest
import statsmodels.api as sm
from scipy import stats
from statsmodels.stats.sandwich_covariance import S_hac_simple

from dsest.errors import DegenerateFitError
from dsest.estimators.lsq import slope
from dsest.estimators.short_intervals import (
    MAX_DF,
    PHI_MAX,
    _whitened,
    andrews_bandwidth,
    block_bootstrap_fit,
    equivalent_df,
    hac_covariance,
    hac_fit,
    prewhitening,
    short_fit,
)

RATE = 1000.0


def _ar1(rng, n, sd, phi):
    z = rng.standard_normal(n) * sd
    e = np.empty(n)
    e[0] = z[0] / math.sqrt(1 - phi * phi)
    for i in range(1, n):
        e[i] = phi * e[i - 1] + z[i]
    return e


def _push(n=400, depth=0.02):
    t = np.arange(n) / RATE
    w = math.pi / (n / RATE)
    x = depth * np.sin(w * t) ** 2
    v = depth * w * np.sin(2 * w * t)
    return np.column_stack([x, v])


@pytest.fixture
def push_data():
    rng = np.random.default_rng(3)
    x = _push()
    y = 100 * x[:, 0] - 2 * x[:, 1] + _ar1(rng, x.shape[0], 0.05, 0.9)
    w = rng.uniform(0.5, 2.0, x.shape[0])
    return x, y, w


@pytest.mark.parametrize("lags", [0, 1, 7, 40, 399])
def test_hac_covariance_matches_statsmodels_ols(push_data, lags):
    x, y, _ = push_data
    coef, cov = hac_covariance(x, y, lags=lags, correction=False)
    ref = sm.OLS(y, x).fit(cov_type="HAC", cov_kwds={"maxlags": lags})
    np.testing.assert_allclose(coef, ref.params, rtol=1e-10)
    np.testing.assert_allclose(cov, ref.cov_params(), rtol=1e-10, atol=0)
    _, cov1 = hac_covariance(x, y, lags=lags)  # the n / (n - p) correction
    ref1 = sm.OLS(y, x).fit(cov_type="HAC", cov_kwds={"maxlags": lags, "use_correction": True})
    np.testing.assert_allclose(cov1, ref1.cov_params(), rtol=1e-10, atol=0)


@pytest.mark.parametrize("lags", [0, 5, 60])
def test_hac_covariance_matches_statsmodels_wls(push_data, lags):
    x, y, w = push_data
    coef, cov = hac_covariance(x, y, w, lags=lags, correction=False)
    ref = sm.WLS(y, x, weights=w).fit(cov_type="HAC", cov_kwds={"maxlags": lags})
    np.testing.assert_allclose(coef, ref.params, rtol=1e-10)
    np.testing.assert_allclose(cov, ref.cov_params(), rtol=1e-10, atol=0)
    # a one-column slope through the origin: the estimate is lsq.slope's
    c1, v1 = hac_covariance(x[:, 0], y, w, lags=lags, correction=False)
    r1 = sm.WLS(y, x[:, :1], weights=w).fit(cov_type="HAC", cov_kwds={"maxlags": lags})
    assert c1[0] == pytest.approx(slope(y, x[:, 0], w), rel=1e-12)
    np.testing.assert_allclose(v1, r1.cov_params(), rtol=1e-10, atol=0)


def test_hac_fit_at_a_given_bandwidth_is_newey_west_with_t(push_data):
    x, y, w = push_data
    fit = hac_fit(x, y, w, bandwidth=21, prewhiten=False, level=0.9)
    ref = sm.WLS(y, x, weights=w).fit(
        cov_type="HAC", cov_kwds={"maxlags": 20, "use_correction": True}
    )
    np.testing.assert_allclose(fit.se, ref.bse, rtol=1e-10)
    assert fit.ar_order == 0 and fit.bandwidth == 21 and fit.method == "hac"
    assert fit.df == equivalent_df(400, 2, 21) == 57  # 3 * 400 // 21
    half = stats.t.ppf(0.95, fit.df) * fit.se
    np.testing.assert_allclose(fit.low, fit.coef - half, rtol=1e-10)
    np.testing.assert_allclose(fit.high, fit.coef + half, rtol=1e-10)


def test_white_noise_hac_equals_the_ols_se():
    # White noise: at S = 1 (no lags) the se is the HC1 sandwich, which for homoscedastic
    # noise is the textbook OLS se, sigma / ||x||; Andrews' rule picks a few samples at most
    # and prewhitening (AIC may pick a spurious tiny AR term) changes it by little.
    rng = np.random.default_rng(11)
    n = 20000
    x = np.column_stack([np.sin(np.arange(n) / 300), np.ones(n)])
    y = x @ [2.0, 0.5] + rng.standard_normal(n) * 0.1
    ols = sm.OLS(y, x).fit()
    hc1 = sm.OLS(y, x).fit(cov_type="HC1")
    one = hac_fit(x, y, prewhiten=False, bandwidth=1)
    np.testing.assert_allclose(one.se, hc1.bse, rtol=1e-10)
    assert one.df == MAX_DF
    for fit in (hac_fit(x, y, prewhiten=False), hac_fit(x, y)):
        assert fit.bandwidth <= 5 and abs(fit.ar_order) <= 2 and fit.df == MAX_DF
        np.testing.assert_allclose(fit.se, ols.bse, rtol=0.03)
    np.testing.assert_allclose(fit.coef, np.linalg.lstsq(x, y, rcond=None)[0], rtol=1e-10)
    # and the analytic value, with the true sigma
    analytic = 0.1 * np.sqrt(np.diag(np.linalg.inv(x.T @ x)))
    np.testing.assert_allclose(fit.se, analytic, rtol=0.03)


def test_ar1_noise_se_is_the_analytic_one():
    # y = k x + e, e AR(1): Var(k^) = x' Omega x / (x'x)^2, Omega_ij = s2 phi^|i-j| / (1 - phi^2)
    rng = np.random.default_rng(5)
    n, phi, sd = 4000, 0.9, 0.05
    x = np.sin(np.arange(n) * 2 * math.pi / 1000.0)
    gamma = sd**2 / (1 - phi**2) * phi ** np.arange(n)
    xox = sum(gamma[h] * (2 if h else 1) * float(x[h:] @ x[: n - h]) for h in range(400))
    analytic = math.sqrt(xox) / float(x @ x)
    ses = {"pw": [], "nw": [], "boot": []}
    for _ in range(4):
        y = 3.0 * x + _ar1(rng, n, sd, phi)
        ses["pw"].append(hac_fit(x, y).se[0])
        ses["nw"].append(hac_fit(x, y, prewhiten=False).se[0])
        ses["boot"].append(block_bootstrap_fit(x, y, resamples=200, seed=1).se[0])
    assert np.mean(ses["pw"]) == pytest.approx(analytic, rel=0.1)
    assert np.mean(ses["boot"]) == pytest.approx(analytic, rel=0.15)
    assert np.mean(ses["nw"]) == pytest.approx(analytic, rel=0.2)
    iid = sd / math.sqrt(1 - phi**2) / math.sqrt(float(x @ x))
    assert analytic > 3 * iid  # the case is one the textbook se gets wrong


def test_prewhitening_recovers_an_ar1_and_stays_off_on_white_noise():
    rng = np.random.default_rng(2)
    e = _ar1(rng, 10000, 1.0, 0.8)
    f = prewhitening(e)
    assert f.order >= 1 and f.phi == pytest.approx(0.8, abs=0.02)
    white = prewhitening(rng.standard_normal(10000))
    assert abs(white.phi) < 0.03
    assert prewhitening(np.cumsum(rng.standard_normal(500))).phi == pytest.approx(PHI_MAX)
    assert prewhitening(e, max_order=0).order == 0


def test_whitened_scores_sum_to_the_scores(push_data):
    x, y, w = push_data
    coef = np.linalg.lstsq(x * np.sqrt(w)[:, None], y * np.sqrt(w), rcond=None)[0]
    resid = y - x @ coef
    xt, eta, filt = _whitened(x, w, resid, True)
    assert filt.order >= 1
    np.testing.assert_allclose(xt.T @ eta, (x * w[:, None]).T @ resid, atol=1e-12)
    # and eta is the AR(q) filter of the residuals
    a = filt.coef
    t = 50
    assert eta[t] == pytest.approx(resid[t] - a @ resid[t - 1 : t - 1 - a.size : -1])


def test_block_bootstrap_is_deterministic_and_near_hac(push_data):
    x, y, w = push_data
    a = block_bootstrap_fit(x, y, w)
    b = block_bootstrap_fit(x, y, w)
    np.testing.assert_array_equal(a.se, b.se)
    assert not np.array_equal(a.se, block_bootstrap_fit(x, y, w, seed=1).se)
    h = hac_fit(x, y, w)
    assert (a.bandwidth, a.ar_order, a.df) == (h.bandwidth, h.ar_order, h.df)
    np.testing.assert_allclose(a.coef, h.coef, rtol=1e-12)
    np.testing.assert_allclose(a.se, h.se, rtol=0.15)
    assert a.method == "block-bootstrap"


def test_andrews_bandwidth_and_df():
    rng = np.random.default_rng(4)
    white = rng.standard_normal(5000)
    r = float(white[1:] @ white[:-1] / (white[:-1] @ white[:-1]))
    assert andrews_bandwidth(white) == round(
        1.1447 * (4 * r**2 / (1 - r**2) ** 2 * 5000) ** (1 / 3)
    )
    assert andrews_bandwidth(white) <= 3
    # AR(1) with rho: S = 1.1447 (4 rho^2 / ((1 - rho)^2 (1 + rho)^2) n)^(1/3)
    u = _ar1(rng, 5000, 1.0, 0.8)
    rho = 0.8
    expected = 1.1447 * (4 * rho**2 / ((1 - rho) ** 2 * (1 + rho) ** 2) * 5000) ** (1 / 3)
    assert andrews_bandwidth(u) == pytest.approx(expected, rel=0.1)
    assert andrews_bandwidth(np.cumsum(rng.standard_normal(100))) <= 50
    assert equivalent_df(400, 2, 1) == 398
    assert equivalent_df(400, 2, 20, phi=0.9) == math.floor(1 / (1 / 60 + 2 * 1.9 / (400 * 0.1)))
    assert equivalent_df(10**6, 2, 1) == MAX_DF


def test_short_fit_default_and_errors(push_data):
    x, y, w = push_data
    fit = short_fit(x, y, w)
    np.testing.assert_array_equal(fit.se, hac_fit(x, y, w).se)
    assert short_fit(x, y, w, method="block-bootstrap").method == "block-bootstrap"
    assert fit.low[0] < 100 < fit.high[0]
    with pytest.raises(ValueError, match="method must be one of hac, block-bootstrap"):
        short_fit(x, y, method="jackknife")
    with pytest.raises(ValueError, match="level"):
        hac_fit(x, y, level=1.0)
    with pytest.raises(ValueError, match="lags"):
        hac_covariance(x, y, lags=400)
    with pytest.raises(ValueError, match=r"\(400, 2\) and \(3,\)"):
        hac_fit(x, y[:3])
    with pytest.raises(ValueError, match="more than 3 samples"):
        hac_fit(x[:3], y[:3])
    with pytest.raises(ValueError, match="finite"):
        hac_fit(x, np.full_like(y, np.nan))
    with pytest.raises(ValueError, match=">= 0"):
        hac_fit(x, y, -w)
    with pytest.raises(DegenerateFitError, match="zero throughout"):
        hac_fit(np.column_stack([x[:, 0], np.zeros(400)]), y)
    with pytest.raises(DegenerateFitError, match="collinear"):
        hac_fit(np.column_stack([x[:, 0], 2 * x[:, 0]]), y)


def test_innovation_scores_match_statsmodels_inner_matrix(push_data):
    # the prewhitened HAC's inner matrix is Newey-West's on the innovation scores
    x, y, w = push_data
    fit = hac_fit(x, y, w, bandwidth=9)
    coef = fit.coef
    xt, eta, _ = _whitened(x, w, y - x @ coef, True)
    u = xt * eta[:, None]
    inv = np.linalg.inv(x.T @ (x * w[:, None]))
    cov = inv @ S_hac_simple(u, nlags=8) @ inv * (400 / 398)
    np.testing.assert_allclose(fit.se, np.sqrt(np.diag(cov)), rtol=1e-10)


def test_an_explosive_ar_fit_is_not_used_to_whiten():
    # residuals of an oscillating explosive AR(2) (poles 0.5 and -2: the sum -0.5 is under
    # the cap, which bounds positive sums only)
    rng = np.random.default_rng(3)
    e = np.zeros(80)
    for i in range(2, e.size):
        e[i] = -1.5 * e[i - 1] + 1.0 * e[i - 2] + rng.normal()
    assert prewhitening(e).order == 0
    x = np.linspace(-1.0, 1.0, e.size)[:, None]
    fit = hac_fit(x, 3.0 * x[:, 0] + e)
    assert np.all(np.isfinite(fit.se)) and fit.ar_order == 0
