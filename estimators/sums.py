"""All of a trial's regressions summed in one cache-blocked pass over its signals.

Each estimate of the paper's form is the ratio of two sums over the trial's samples,
``sum w Phi Y / sum w Phi^2``. :func:`trial_grams` builds the terms of the
requested regressions (:mod:`dsest.estimators.regressions`) for blocks of
:data:`BLOCK` samples and accumulates their sums, and the Gram matrices of every
fit's full design (the offsets, the intervals and the diagnostics) per cluster of
samples, so that the dozen temporaries stay in the CPU cache instead of streaming
through memory (faster than fitting one method after another on whole arrays).
"""

from __future__ import annotations

import math
from collections.abc import Collection
from dataclasses import dataclass

import numpy as np

from dsest.estimators.lsq import BLAS_MAX, dot, weighted_sums
from dsest.estimators.methods import check_fits
from dsest.estimators.regressions import (
    DEFAULT_EPS_M,
    FITS,
)

__all__ = ["BLOCK", "FitSums", "GRAM_COLUMNS", "add_grams", "cluster_starts", "trial_grams"]

#: Samples per block: 8192 float64 are 64 kB per array, so a block's arrays fit in L2; at
#: most BLAS_MAX, so that its sums use BLAS's dot.
BLOCK = min(8192, BLAS_MAX)


#: The columns of each fit's Gram matrix (:func:`trial_grams`), the response ``y`` last.
#: ``phi`` is the paper's regressor (naive: ``d``; OLS, NWLS: ``(x1 - x2_hat) d``;
#: reference: ``e``), ``local = x1 - x2_hat`` and ``geom = x1_tilde - x2_hat`` (m) the
#: offset regressors of the delay-compensated fits, ``one`` the unit column.
GRAM_COLUMNS: dict[str, tuple[str, ...]] = {
    "naive": ("phi", "one", "y"),
    "ols": ("phi", "local", "geom", "one", "y"),
    "nwls": ("phi", "local", "geom", "one", "y"),
    "reference": ("phi", "one", "y"),
}


@dataclass(frozen=True)
class FitSums:
    """One fit's sums over a trial.

    ``start``: ``(sum w Phi Y, sum w Phi^2)`` exactly as ``weighted_sums`` of the
    regression terms gives them blockwise (the paper's estimate, bit for bit).
    ``grams``: shape (G, q, q), for each of the G clusters (consecutive sample
    ranges) the weighted Gram matrix ``sum w z z^T`` of the columns
    :data:`GRAM_COLUMNS` of the fit (q of them); its units are the products of the
    columns' units. ``origin``: the position the displacement is measured from (m).
    """

    start: tuple[float, float]
    grams: np.ndarray
    origin: float

    @property
    def total(self) -> np.ndarray:
        """The Gram matrix of the whole trial, shape (q, q)."""
        total: np.ndarray = self.grams.sum(axis=0)
        return total


def trial_grams(
    fits: Collection[str],
    *,
    f1: np.ndarray | None = None,
    x1: np.ndarray | None = None,
    x2_hat: np.ndarray | None = None,
    x1_tilde: np.ndarray | None = None,
    f2: np.ndarray | None = None,
    x2: np.ndarray | None = None,
    eps_m: float = DEFAULT_EPS_M,
    clusters: np.ndarray | None = None,
    reference_clusters: np.ndarray | None = None,
    block: int = BLOCK,
    mask: np.ndarray | None = None,
    reference_mask: np.ndarray | None = None,
) -> dict[str, FitSums]:
    """``{fit: FitSums}`` over a whole trial in one cache-blocked pass.

    Signals are 1-D float64 arrays of one shape (n,), forces in N and positions in m. ``clusters``
    (expert-side fits) and ``reference_clusters`` (the reference) are the sorted
    first-sample indices of consecutive clusters, starting with 0 (default: one
    cluster); the Gram matrices are summed per cluster, for the cluster-robust
    variance of :mod:`dsest.estimators.inference`. ``mask`` (expert-side fits) and
    ``reference_mask`` (the reference): bool arrays of shape (n,), the samples the sums
    take (``--select``, ``--contact auto``: :mod:`dsest.estimators.sample_masks`); the
    others get weight zero, so that every method, the offsets and the intervals see the
    selected samples only. None: every sample (the sums bit for bit as without).
    """
    check_fits(fits)
    wanted = [f for f in FITS if f in fits]
    expert = [f for f in wanted if f != "reference"]
    delay_comp = [f for f in expert if f in ("ols", "nwls")]
    reference = [f for f in wanted if f == "reference"]
    f1_a, x2_hat_a = _needed(f1, "f1", expert), _needed(x2_hat, "x2_hat", expert)
    x1_a, x1_tilde_a = _needed(x1, "x1", delay_comp), _needed(x1_tilde, "x1_tilde", delay_comp)
    f2_a, x2_a = _needed(f2, "f2", reference), _needed(x2, "x2", reference)
    n = len(x2_hat_a) if expert else len(x2_a)
    starts = {
        f: cluster_starts(reference_clusters if f == "reference" else clusters, n) for f in wanted
    }
    grams = {
        f: np.zeros((len(starts[f]), len(GRAM_COLUMNS[f]), len(GRAM_COLUMNS[f]))) for f in wanted
    }
    totals = {f: np.zeros(2) for f in wanted}
    x2_hat_0 = float(x2_hat_a[0]) if expert and n else math.nan
    x2_0 = float(x2_a[0]) if reference and n else math.nan
    size = min(block, n) if n else 0
    # Scratch memory of the blocks' terms (no samples for the fits not asked for).
    zd = np.empty((5, size if delay_comp else 0))
    zw = np.empty((5, size if "nwls" in delay_comp else 0))
    scratch = np.empty((2, size if "nwls" in delay_comp else 0))
    zn = np.empty((3, size if "naive" in wanted else 0))
    zr = np.empty((3, size if reference else 0))
    zd[3] = 1.0
    zn[1] = 1.0
    zr[1] = 1.0
    for b in range(0, n, block):
        e = min(b + block, n)
        m = e - b
        part = slice(b, e)
        terms: dict[str, tuple[np.ndarray, np.ndarray]] = {}  # fit: (z, z times w)
        keep = None if mask is None else mask[part]
        if expert:
            # The same operations, in the same order, as regression_set and weighted_sums,
            # so that the start sums are bit for bit those of the blockwise weighted_sums.
            xh = x2_hat_a[part]
            if delay_comp:
                z = zd[:, :m]
                d = np.subtract(xh, x2_hat_0)
                np.subtract(x1_tilde_a[part], xh, out=z[2])
                np.subtract(x1_a[part], xh, out=z[1])
                np.multiply(f1_a[part], z[2], out=z[4])
                np.multiply(z[1], d, out=z[0])
                y, phi = z[4], z[0]
                if "ols" in delay_comp:
                    zo = _kept(z, keep)
                    totals["ols"] += weighted_sums(zo[4], zo[0])
                    terms["ols"] = (z, zo)
                if "nwls" in delay_comp:
                    # regressions.weights, into scratch memory (geom and local are kept)
                    w = np.multiply(z[2], z[2], out=scratch[0, :m])
                    w += np.multiply(z[1], z[1], out=scratch[1, :m])
                    np.sqrt(w, out=w)
                    w += eps_m
                    np.reciprocal(w, out=w)
                    zwm = np.multiply(z, w, out=zw[:, :m])
                    if keep is not None:
                        zwm *= keep
                    totals["nwls"] += (dot(zwm[0], y), dot(zwm[0], phi))
                    terms["nwls"] = (z, zwm)
            else:
                d = np.subtract(xh, x2_hat_0)
            if "naive" in wanted:
                z = zn[:, :m]
                z[0] = d
                z[2] = f1_a[part]
                zo = _kept(z, keep)
                totals["naive"] += weighted_sums(zo[2], zo[0])
                terms["naive"] = (z, zo)
        if reference:
            z = zr[:, :m]
            np.negative(f2_a[part], out=z[2])
            np.subtract(x2_a[part], x2_0, out=z[0])
            zo = _kept(z, None if reference_mask is None else reference_mask[part])
            totals["reference"] += weighted_sums(zo[2], zo[0])
            terms["reference"] = (z, zo)
        for fit, (z, zwf) in terms.items():
            add_grams(grams[fit], starts[fit], b, e, z, zwf)
    return {
        f: FitSums(
            start=(float(totals[f][0]), float(totals[f][1])),
            grams=grams[f],
            origin=x2_0 if f == "reference" else x2_hat_0,
        )
        for f in wanted
    }


def _kept(z: np.ndarray, keep: np.ndarray | None) -> np.ndarray:
    """``z`` (q, m) with the samples not in ``keep`` (bool, (m,)) zeroed, in a new array;
    ``z`` itself when ``keep`` is None."""
    return z if keep is None else z * keep


def _needed(signal: np.ndarray | None, name: str, fits: list[str]) -> np.ndarray:
    """``signal`` when one of ``fits`` reads it (ValueError naming the first if it is
    None), an empty placeholder when none does."""
    if not fits:
        return np.empty(0)
    if signal is None:
        raise ValueError(f"{fits[0]} needs {name}")
    return signal


def cluster_starts(clusters: np.ndarray | None, n: int) -> np.ndarray:
    """The first samples of the clusters of ``n`` samples (``clusters``, checked: sorted
    indices starting with 0), or one cluster ``[0]`` when None or empty."""
    if clusters is None or len(clusters) == 0:
        return np.zeros(1, dtype=np.intp)
    starts = np.asarray(clusters, dtype=np.intp)
    if starts[0] != 0 or np.any(np.diff(starts) <= 0) or starts[-1] >= max(n, 1):
        raise ValueError("clusters must be increasing sample indices starting with 0")
    return starts


def add_grams(
    grams: np.ndarray, starts: np.ndarray, b: int, e: int, z: np.ndarray, zw: np.ndarray
) -> None:
    """Add the Gram matrices of samples b..e (columns of ``z``) to their clusters."""
    # One (q, m) x (m, q) product per cluster segment: a third of the time of one dot per
    # matrix entry, which pays numpy's call overhead q (q + 1) / 2 times.
    first = int(np.searchsorted(starts, b, side="right")) - 1
    last = int(np.searchsorted(starts, e - 1, side="right")) - 1
    for c in range(first, last + 1):
        lo = max(int(starts[c]), b) - b
        hi = (min(int(starts[c + 1]), e) if c + 1 < len(starts) else e) - b
        grams[c] += zw[:, lo:hi] @ z[:, lo:hi].T
