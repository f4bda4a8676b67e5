"""Overlap-normalised cross-correlation of two signals on one uniform grid.

:func:`lagged_correlation` is the one implementation behind the delay search of
:mod:`dsest.ingest.align` (and, per window, :mod:`dsest.ingest.drift`) and the lag of
a stiffness track behind its truth (:mod:`dsest.estimators.tracking_metrics`).
"""

from __future__ import annotations

import numpy as np

__all__ = ["lagged_correlation"]


def lagged_correlation(
    a: np.ndarray, b: np.ndarray, lags: np.ndarray, *, floor: float = 0.0
) -> np.ndarray:
    """Pearson correlation of ``a[j]`` with ``b[j - L]`` over their overlap, for each lag L.

    ``a`` and ``b`` are sampled on one uniform grid, shape (n,), in any (matching or
    not) units; ``lags`` are integer lags in samples with ``|L| < n``, shape (m,). Each
    overlap (``n - |L|`` samples) is centred on its own means, so the shrinking overlap
    does not bias the correlation. Returns shape (m,); ``-inf`` where a part of the
    overlap does not vary: its sum of squared deviations is not above ``floor`` times the
    larger sum of squares of the two (centred) signals (``floor = 0``: exactly constant).
    """
    n = a.size
    if b.shape != (n,) or a.ndim != 1:
        raise ValueError("a and b must be 1-D arrays of one length")
    lags = np.asarray(lags)
    # Covariances do not depend on an offset: centre first so the sums keep their precision.
    a = a - a.mean()
    b = b - b.mean()
    cross = _cross_sums(a, b, lags)
    ca = np.concatenate([[0.0], np.cumsum(a)])
    ca2 = np.concatenate([[0.0], np.cumsum(a * a)])
    cb = np.concatenate([[0.0], np.cumsum(b)])
    cb2 = np.concatenate([[0.0], np.cumsum(b * b)])
    pos = lags >= 0
    # overlap of a: [max(L,0), n + min(L,0)); of b: [max(-L,0), n - max(L,0))
    a_lo = np.where(pos, lags, 0)
    a_hi = np.where(pos, n, n + lags)
    b_lo = np.where(pos, 0, -lags)
    b_hi = np.where(pos, n - lags, n)
    count = (n - np.abs(lags)).astype(np.float64)
    sa, sa2 = ca[a_hi] - ca[a_lo], ca2[a_hi] - ca2[a_lo]
    sb, sb2 = cb[b_hi] - cb[b_lo], cb2[b_hi] - cb2[b_lo]
    cov = cross - sa * sb / count
    va = sa2 - sa * sa / count
    vb = sb2 - sb * sb / count
    least = floor * max(float(ca2[n]), float(cb2[n]), 1e-300) if floor else 0.0
    var = va * vb
    ok = (va > least) & (vb > least) & (var > 0)  # var 0: the product underflowed
    r = np.full(lags.shape, -np.inf)
    r[ok] = cov[ok] / np.sqrt(var[ok])
    return r


def _cross_sums(a: np.ndarray, b: np.ndarray, lags: np.ndarray) -> np.ndarray:
    """``sum_j a[j] b[j - L]`` for each lag L (shape (m,)), by one real FFT of length >= 2n.

    Not ``scipy.signal.correlate(a, b, method="fft")``: measured (#23), it changes the
    estimated delays in their last bits (362 of 400 random trials, by up to 6e-12
    samples), so the trials files of ``dsest ingest logs --delay auto`` would not stay
    byte-identical; and ``scipy.signal`` takes 0.6 s to import, ``scipy.fft`` 0.14 s.
    """
    # scipy.fft is imported on first use: 0.14 s that commands without a lag search skip.
    from scipy import fft

    n = a.size
    nfft = fft.next_fast_len(2 * n, real=True)
    cc = fft.irfft(fft.rfft(a, nfft) * np.conj(fft.rfft(b, nfft)), nfft)
    # for L >= 0 the sum is cc[L]; for L < 0 it is cc[nfft + L] (no wrap: nfft >= 2n).
    return np.asarray(cc[lags % nfft])
