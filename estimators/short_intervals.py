"""Intervals for short trials: HAC and moving-block-bootstrap standard errors over samples.

The batch-means intervals of :mod:`dsest.estimators.inference` need at least 3 whole
half-swings of the movement; a trial of one push or one clinical stretch has fewer and
gets none. This module is the fallback: it estimates the standard error of a (weighted)
least-squares fit from the trial's **samples**, allowing for the serial correlation of
the sensor noise, with no reference to the movement's cycles. The samples must be
consecutive and equally spaced (one segment; lags count in samples).

**The fit.** ``X`` (n, p) the regressors (one column for a slope ``y = k φ``, two for
``[k, b]`` with a displacement and a velocity column, a unit column for an offset), ``y``
(n,) the response and ``w`` (n,) the weights (ones when None), in the trial's own units:
``coef[j]`` is in the units of ``y`` per unit of column ``j`` (N/m and N·s/m for positions
in m, velocities in m/s and forces in N). With ``H = Σ_t w_t x_t x_tᵀ``,
``β̂ = H⁻¹ Σ_t w_t x_t y_t`` and the residuals ``ê = y − X β̂``,

    Cov(β̂) = c · H⁻¹ Ŝ H⁻¹,   c = n / (n − p),

with ``Ŝ`` the long-run covariance of ``Σ_t w_t x_t e_t``.

**Prewhitening** (on by default; ``prewhiten=False`` skips it, ``q = 0``). An AR(q) is
fitted to the residuals by least squares, ``ê_t = Σ_{i ≤ q} a_i ê_{t−i} + η_t``, its
order ``q`` in ``0..Q``, ``Q = ⌈n^(1/3)⌉``, by AIC (``m log σ̂_q² + 2 q``, every order
fitted on the same ``m = n − Q`` samples). The sum
``φ = Σ a_i``, which sets the long-run variance ``σ²/(1 − φ)²``, is biased low in short
samples; each ``a_i`` gets ``(1 + 3 φ) / (q n)`` added (Kendall's AR(1) bias, spread over
the coefficients), and ``φ`` is capped at :data:`PHI_MAX` (the ``a_i`` scaled down). Then
``η = A(L) ê`` (``η_t = ê_t − Σ a_i ê_{t−i}``, pre-sample residuals taken as 0) and
``x̃`` the anti-causal filter of the weighted regressors, ``x̃_s = w_s x_s + Σ a_i
x̃_{s+i}`` (zero beyond the last sample), so that ``Σ_t w_t x_t ê_t = Σ_s x̃_s η_s``
exactly. ``Ŝ`` is estimated from the scores ``u_s = x̃_s η_s``, which are nearly white
when the AR(q) fits the noise. Without prewhitening ``u_t = w_t x_t ê_t``.

**Ŝ**, by one of :data:`METHODS`:

* ``hac`` (Newey–West 1987): ``Ŝ = Σ_{|h| ≤ L} (1 − |h| / S) Γ_h``,
  ``Γ_h = Σ_t u_t u_{t−h}ᵀ`` (``Γ_{−h} = Γ_hᵀ``), the Bartlett kernel with bandwidth
  ``S = L + 1``. Without prewhitening and without ``c`` it is statsmodels'
  ``OLS/WLS(...).fit(cov_type="HAC", cov_kwds={"maxlags": L})`` (:func:`hac_covariance`).
* ``block-bootstrap`` (Künsch 1989), on the fixed design: :data:`BOOTSTRAP_RESAMPLES`
  resamples of ``⌈n / l⌉`` blocks of ``l`` consecutive centred innovations
  ``η − mean(η)`` (each block's start drawn uniformly from the ``n − l + 1`` possible),
  cut to ``n``, give ``β̂* − β̂ = H⁻¹ Σ_s x̃_s η*_s`` (without prewhitening: of the centred
  residuals and ``w x``); ``se`` is the standard deviation of ``β̂*`` over the resamples,
  times ``√c``. Generator ``numpy.random.default_rng(seed)``, seed 0 by default: the same
  arrays give the same interval. The moving-block variance is asymptotically the Bartlett
  HAC with bandwidth ``l``, so ``l = S``.

**Bandwidth** (both), Andrews (1991) for the Bartlett kernel with an AR(1) plug-in: for
each score column ``a``, ``u_a,s = ρ_a u_a,s−1 + ε`` by least squares (``σ_a²`` the
variance of ``ε``, ``ρ_a`` clipped to ±:data:`PHI_MAX`), then

    α = Σ_a 4 ρ_a² σ_a⁴ / ((1 − ρ_a)⁶ (1 + ρ_a)²)  /  Σ_a σ_a⁴ / (1 − ρ_a)⁴,
    S = 1.1447 (α n)^(1/3),

rounded to a whole number of samples in ``1..max(1, n // 2)`` (:func:`andrews_bandwidth`).
White scores give ``S = 1`` (``L = 0``: the HC1 sandwich).

**Interval**: ``β̂_j ± t_{ν, (1 + level)/2} se_j``. The variance estimate is itself
noisy, and Student's t at its equivalent degrees of freedom widens the interval for it:
``ν_S = ⌊3 n / S⌋`` for the Bartlett estimate (Priestley 1981, §6.2.4, ``∫ k² = 2/3``) and
``ν_φ = n (1 − φ) / (2 (1 + φ))`` for the prewhitening (the delta method on
``1/(1 − φ̂)²`` with ``Var φ̂ ≈ (1 − φ²)/n``; none when ``φ ≤ 0``), combined as
``ν = ⌊1 / (1/ν_S + 1/ν_φ)⌋``, within ``1..min(n − p, MAX_DF)`` (:func:`equivalent_df`).
With white noise ``ν = n − p``, the textbook t.

**Which** (:data:`DEFAULT_METHOD`): chosen by the coverage of the true k and b over 200
simulated one-push segments per noise case, ``bench/short_coverage.py``. What the
interval covers: the sensor noise, as a stationary process correlated over a few ms to
a few tens of ms. A deterministic model misfit (an unfitted damping or inertia) is
counted as correlated noise (wider intervals); noise correlated over the segment's own
length (drift) cannot be told from the signal and is not covered. Everything is a pure
function of arrays; nothing is read or written.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from dsest.estimators.inference import normal_inverse, t_quantile

__all__ = [
    "BOOTSTRAP_RESAMPLES",
    "DEFAULT_METHOD",
    "MAX_DF",
    "METHODS",
    "PHI_MAX",
    "Prewhitening",
    "ShortFit",
    "andrews_bandwidth",
    "block_bootstrap_fit",
    "equivalent_df",
    "hac_covariance",
    "hac_fit",
    "prewhitening",
    "short_fit",
]

Array = npt.NDArray[np.float64]

#: The estimators of the long-run variance, by name.
METHODS = ("hac", "block-bootstrap")

#: The method :func:`short_fit` uses by default (chosen by bench/short_coverage.py).
DEFAULT_METHOD = "hac"

#: Resamples of the moving-block bootstrap.
BOOTSTRAP_RESAMPLES = 999

#: Largest autoregressive sum φ of the prewhitening, and |ρ| of the bandwidth rule
#: (beyond it 1/(1 − φ)² grows without bound).
PHI_MAX = 0.97

#: Largest degrees of freedom of the t quantile (t_1000 is within 0.1 % of the normal).
MAX_DF = 1000


@dataclass(frozen=True)
class ShortFit:
    """A fit with its short-trial interval, every array of shape (p,), in the units of
    ``y`` per unit of each column of ``X``.

    ``coef`` the estimate, ``se`` its standard error, ``low``/``high`` the two-sided
    ``level`` interval; ``df`` the t quantile's degrees of freedom ``ν``; ``bandwidth``
    the Bartlett bandwidth ``S`` in samples (HAC lags ``S − 1``; the bootstrap's block
    length); ``ar_order`` the prewhitening's order ``q`` (0: none); ``method`` one of
    :data:`METHODS`.
    """

    coef: Array
    se: Array
    low: Array
    high: Array
    df: int
    level: float
    bandwidth: int
    ar_order: int
    method: str


@dataclass(frozen=True)
class Prewhitening:
    """The AR(q) filter of the residuals: ``coef`` (q,) the bias-corrected, capped
    ``a_1..a_q`` (empty for q = 0) and ``phi`` their sum."""

    coef: Array
    phi: float

    @property
    def order(self) -> int:
        """The order q."""
        return int(self.coef.size)


def _design(
    x: npt.ArrayLike, y: npt.ArrayLike, w: npt.ArrayLike | None
) -> tuple[Array, Array, Array]:
    """``X`` as (n, p), ``y`` and ``w`` as (n,) float64; ValueError on a shape mismatch, a
    non-finite value, a negative weight or too few samples (n ≤ p + 1)."""
    xa = np.asarray(x, dtype=np.float64)
    if xa.ndim == 1:
        xa = xa[:, None]
    ya = np.asarray(y, dtype=np.float64)
    if xa.ndim != 2 or ya.ndim != 1 or xa.shape[0] != ya.shape[0]:
        raise ValueError(f"need X (n, p) and y (n,), got {xa.shape} and {ya.shape}")
    n, p = xa.shape
    wa = np.ones(n) if w is None else np.asarray(w, dtype=np.float64)
    if wa.shape != (n,):
        raise ValueError(f"need w of shape ({n},), got {wa.shape}")
    if n <= p + 1:
        raise ValueError(f"need more than {p + 1} samples for {p} coefficients, got {n}")
    if not (np.isfinite(xa).all() and np.isfinite(ya).all() and np.isfinite(wa).all()):
        raise ValueError("X, y and w must be finite")
    if bool((wa < 0).any()):
        raise ValueError("the weights must be >= 0")
    return xa, ya, wa


def _solve(x: Array, y: Array, w: Array) -> tuple[Array, Array, Array]:
    """``(β̂, H⁻¹, ê)`` of the weighted fit; DegenerateFitError when ``H`` is singular."""
    wx = x * w[:, None]
    inv = normal_inverse(x.T @ wx)
    coef = inv @ (wx.T @ y)
    return np.asarray(coef), inv, y - x @ coef


def _long_run(u: Array, lags: int) -> Array:
    """Newey–West's ``Σ_{|h| ≤ L} (1 − |h|/(L + 1)) Γ_h`` of the scores ``u`` (n, p)."""
    s = u.T @ u
    for h in range(1, lags + 1):
        g = u[h:].T @ u[:-h]
        s += (1.0 - h / (lags + 1)) * (g + g.T)
    return np.asarray(s)


def hac_covariance(
    x: npt.ArrayLike,
    y: npt.ArrayLike,
    w: npt.ArrayLike | None = None,
    *,
    lags: int,
    correction: bool = True,
) -> tuple[Array, Array]:
    """``(β̂, Cov(β̂))`` of the weighted fit with the Newey–West covariance at ``lags``
    (no prewhitening).

    ``x`` (n, p) or (n,), ``y`` (n,), ``w`` (n,) or None. ``correction`` multiplies by
    ``n / (n − p)``; without it the covariance is statsmodels' ``cov_type="HAC"`` with
    ``maxlags = lags`` (its default ``use_correction=False``). Raises ValueError on bad
    shapes or ``lags`` outside ``0..n−1``, DegenerateFitError when the regressors are
    collinear or zero.
    """
    xa, ya, wa = _design(x, y, w)
    n, p = xa.shape
    if not 0 <= lags < n:
        raise ValueError(f"need 0 <= lags < {n}, got {lags}")
    coef, inv, resid = _solve(xa, ya, wa)
    cov = inv @ _long_run(xa * (wa * resid)[:, None], lags) @ inv.T
    if correction:
        cov *= n / (n - p)
    return coef, np.asarray(cov)


def andrews_bandwidth(u: npt.ArrayLike) -> int:
    """The Bartlett bandwidth ``S`` (samples) of Andrews' AR(1) rule for the scores ``u``
    (n, p) or (n,): see the module docstring. An integer in ``1..max(1, n // 2)``."""
    ua = np.asarray(u, dtype=np.float64)
    if ua.ndim == 1:
        ua = ua[:, None]
    n = ua.shape[0]
    num = den = 0.0
    for col in ua.T:
        prev, cur = col[:-1], col[1:]
        ss = float(prev @ prev)
        if not ss > 0:
            continue
        rho = min(max(float(prev @ cur) / ss, -PHI_MAX), PHI_MAX)
        eps = cur - rho * prev
        s4 = float(eps @ eps / eps.size) ** 2
        num += 4 * rho**2 * s4 / ((1 - rho) ** 6 * (1 + rho) ** 2)
        den += s4 / (1 - rho) ** 4
    if not den > 0:
        return 1
    bw = round(1.1447 * (num / den * n) ** (1 / 3))
    return int(min(max(bw, 1), max(1, n // 2)))


def prewhitening(resid: npt.ArrayLike, max_order: int | None = None) -> Prewhitening:
    """The AR(q) prewhitening filter of the residuals ``resid`` (n,): order by AIC up to
    ``max_order`` (default ``⌈n^(1/3)⌉``), Kendall's bias correction, φ capped at
    :data:`PHI_MAX` (module docstring)."""
    e = np.asarray(resid, dtype=np.float64)
    n = e.size
    top = math.ceil(n ** (1 / 3)) if max_order is None else max_order
    top = max(0, min(top, n // 4))
    # every order on the same samples e[top:], from one Gram matrix of the lags
    target = e[top:]
    lagged = np.column_stack([e[top - i - 1 : n - i - 1] for i in range(top)] + [target])
    gram = lagged.T @ lagged  # (top + 1, top + 1), the response last
    yy = gram[top, top]
    best_ic, best = math.inf, np.zeros(0)
    for q in range(top + 1):
        try:
            coef = np.linalg.solve(gram[:q, :q], gram[:q, top]) if q else np.zeros(0)
        except np.linalg.LinAlgError:  # the lags are collinear: no higher order
            break
        s2 = float(yy - coef @ gram[:q, top]) / target.size
        if not s2 > 0:
            break
        ic = target.size * math.log(s2) + 2 * q
        if ic < best_ic:
            best_ic, best = ic, np.asarray(coef, dtype=np.float64)
    if best.size == 0:
        return Prewhitening(best, 0.0)
    phi = float(best.sum())
    best = best + (1 + 3 * phi) / (best.size * n)
    phi = float(best.sum())
    if phi > PHI_MAX:
        best, phi = best * (PHI_MAX / phi), PHI_MAX
    # The whitening runs the filter's inverse, an all-pole recursion: with a pole (a root of
    # z^q − Σ a_i z^(q−i)) on or outside the unit circle it diverges (1e98 on a short bag
    # trial), and the rule then falls back to no prewhitening.
    if np.any(np.abs(np.roots(np.concatenate(([1.0], -best)))) >= 1.0):
        return Prewhitening(np.zeros(0), 0.0)
    return Prewhitening(best, phi)


def _whitened(
    xa: Array, wa: Array, resid: Array, prewhiten: bool
) -> tuple[Array, Array, Prewhitening]:
    """``(x̃ (n, p), η (n,), filter)``: ``Σ w x ê = Σ x̃ η`` (module docstring)."""
    filt = prewhitening(resid) if prewhiten else Prewhitening(np.zeros(0), 0.0)
    wx = xa * wa[:, None]
    q = filt.order
    if q == 0:
        return wx, resid, filt
    a = filt.coef
    eta = resid.copy()
    for i in range(1, q + 1):
        eta[i:] -= a[i - 1] * resid[:-i]
    # start-up time: scipy.signal (~1 s) only when a short trial is fitted
    from scipy.signal import lfilter

    # the anti-causal recursion x̃_s = w x_s + Σ a_i x̃_{s+i}: a causal all-pole filter run
    # backwards (a Python loop over the samples took 50 ms per fit of 20 000 samples)
    xt = lfilter([1.0], np.concatenate(([1.0], -a)), wx[::-1], axis=0)[::-1]
    return np.ascontiguousarray(xt), eta, filt


def equivalent_df(n: int, p: int, bandwidth: int, phi: float = 0.0) -> int:
    """``ν`` for ``n`` samples, ``p`` coefficients, Bartlett bandwidth ``S`` and the
    prewhitening's sum ``phi``: ``1 / (1/⌊3n/S⌋ + 1/ν_φ)``, within ``1..min(n − p,
    MAX_DF)`` (module docstring)."""
    inverse = 1.0 / (3 * n // bandwidth)
    if phi > 0:
        inverse += 2 * (1 + phi) / (n * (1 - phi))
    return int(max(1, min(math.floor(1.0 / inverse), n - p, MAX_DF)))


def _check_level(level: float) -> None:
    if not 0 < level < 1:
        raise ValueError(f"need 0 < level < 1, got {level!r}")


def _result(
    coef: Array, se: Array, level: float, n: int, bandwidth: int, filt: Prewhitening, method: str
) -> ShortFit:
    df = equivalent_df(n, coef.size, bandwidth, filt.phi)
    half = t_quantile(0.5 + level / 2, df) * se
    return ShortFit(coef, se, coef - half, coef + half, df, level, bandwidth, filt.order, method)


@dataclass(frozen=True)
class _Whitened:
    """What both estimators start from: the fit (``coef``, ``inv`` = H⁻¹), the whitened
    regressors ``xt`` and innovations ``eta`` with the scores ``u = xt η``, the filter
    and the bandwidth ``S``."""

    coef: Array
    inv: Array
    xt: Array
    eta: Array
    u: Array
    filt: Prewhitening
    bandwidth: int


def _whitened_fit(
    x: npt.ArrayLike,
    y: npt.ArrayLike,
    w: npt.ArrayLike | None,
    *,
    level: float,
    bandwidth: int | None,
    prewhiten: bool,
    what: str,
) -> _Whitened:
    """The shared prologue of :func:`hac_fit` and :func:`block_bootstrap_fit`: the checks,
    the fit, the prewhitening and the bandwidth (Andrews' rule when None; ``what`` names
    it in the error)."""
    _check_level(level)
    xa, ya, wa = _design(x, y, w)
    n = xa.shape[0]
    coef, inv, resid = _solve(xa, ya, wa)
    xt, eta, filt = _whitened(xa, wa, resid, prewhiten)
    u = xt * eta[:, None]
    if bandwidth is None:
        bandwidth = andrews_bandwidth(u)
    if not 1 <= bandwidth <= n:
        raise ValueError(f"need {what} in 1..{n}, got {bandwidth}")
    return _Whitened(coef, inv, xt, eta, u, filt, bandwidth)


def hac_fit(
    x: npt.ArrayLike,
    y: npt.ArrayLike,
    w: npt.ArrayLike | None = None,
    *,
    level: float = 0.95,
    bandwidth: int | None = None,
    prewhiten: bool = True,
) -> ShortFit:
    """The weighted fit of ``y`` on ``x`` with (prewhitened) Newey–West standard errors and
    t_ν intervals (module docstring); ``bandwidth`` S in samples (lags S − 1), Andrews'
    rule when None. Raises as :func:`hac_covariance`."""
    fit = _whitened_fit(
        x, y, w, level=level, bandwidth=bandwidth, prewhiten=prewhiten, what="a bandwidth"
    )
    n, p = fit.u.shape
    cov = fit.inv @ _long_run(fit.u, fit.bandwidth - 1) @ fit.inv.T * (n / (n - p))
    se = np.sqrt(np.maximum(np.diag(cov), 0.0))
    return _result(fit.coef, se, level, n, fit.bandwidth, fit.filt, "hac")


def block_bootstrap_fit(
    x: npt.ArrayLike,
    y: npt.ArrayLike,
    w: npt.ArrayLike | None = None,
    *,
    level: float = 0.95,
    bandwidth: int | None = None,
    prewhiten: bool = True,
    resamples: int = BOOTSTRAP_RESAMPLES,
    seed: int = 0,
) -> ShortFit:
    """The weighted fit of ``y`` on ``x`` with (prewhitened) moving-block-bootstrap standard
    errors and t_ν intervals (module docstring); ``bandwidth`` the block length in
    samples, Andrews' rule when None; ``resamples`` and ``seed`` of the deterministic
    generator. Raises as :func:`hac_covariance`."""
    if resamples < 2:
        raise ValueError(f"need at least 2 resamples, got {resamples}")
    fit = _whitened_fit(
        x, y, w, level=level, bandwidth=bandwidth, prewhiten=prewhiten, what="a block length"
    )
    n, p = fit.u.shape
    bandwidth = fit.bandwidth
    centred = fit.eta - fit.eta.mean()
    blocks = -(-n // bandwidth)
    proj = fit.xt @ fit.inv.T  # (n, p): β̂* − β̂ = η* @ proj
    rng = np.random.default_rng(seed)
    offsets = np.arange(bandwidth)
    draws = np.empty((resamples, p))
    chunk = max(1, 2_000_000 // n)  # resamples per pass: at most ~2e6 drawn samples
    for start in range(0, resamples, chunk):
        m = min(chunk, resamples - start)
        starts = rng.integers(0, n - bandwidth + 1, size=(m, blocks))
        idx = (starts[:, :, None] + offsets).reshape(m, -1)[:, :n]
        draws[start : start + m] = centred[idx] @ proj
    se = np.sqrt(draws.var(axis=0, ddof=1) * (n / (n - p)))
    return _result(fit.coef, se, level, n, bandwidth, fit.filt, "block-bootstrap")


def short_fit(
    x: npt.ArrayLike,
    y: npt.ArrayLike,
    w: npt.ArrayLike | None = None,
    *,
    level: float = 0.95,
    method: str = DEFAULT_METHOD,
) -> ShortFit:
    """The short-trial fallback: the fit of ``y`` on ``x`` (weights ``w``) with its
    standard errors and ``level`` intervals by ``method`` (one of :data:`METHODS`), every
    rule at its default (prewhitened, Andrews' bandwidth). Raises ValueError on an
    unknown method, as :func:`hac_covariance` otherwise."""
    if method == "hac":
        return hac_fit(x, y, w, level=level)
    if method == "block-bootstrap":
        return block_bootstrap_fit(x, y, w, level=level)
    raise ValueError(f"method must be one of {', '.join(METHODS)}, got {method!r}")
