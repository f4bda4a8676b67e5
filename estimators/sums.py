"""All of a trial's regressions summed in one cache-blocked pass over its signals.

Each estimate of DESIGN §2 is the ratio of two sums over the trial's samples,
``sum w Phi Y / sum w Phi^2``. :func:`trial_sums` builds the terms of the
requested regressions (:mod:`dsest.estimators.regressions`) for blocks of
:data:`BLOCK` samples and accumulates their sums, so that the dozen temporaries
stay in the CPU cache instead of streaming through memory: 2.3x faster than
fitting one method after another on whole 60 000-sample arrays.
"""

from __future__ import annotations

from collections.abc import Collection

import numpy as np

from dsest.estimators.lsq import BLAS_MAX, weighted_sums
from dsest.estimators.regressions import DEFAULT_EPS_M, FITS, regression_set, regression_terms

#: Samples per block: 8192 float64 are 64 kB per array, so a block's arrays fit in L2; at
#: most BLAS_MAX, so that its sums use BLAS's dot.
BLOCK = min(8192, BLAS_MAX)


def trial_sums(
    fits: Collection[str],
    *,
    f1: np.ndarray | None = None,
    x1: np.ndarray | None = None,
    x2_hat: np.ndarray | None = None,
    x1_tilde: np.ndarray | None = None,
    f2: np.ndarray | None = None,
    x2: np.ndarray | None = None,
    eps_m: float = DEFAULT_EPS_M,
    block: int = BLOCK,
) -> dict[str, tuple[float, float]]:
    """``{fit: (sum w Phi Y, sum w Phi^2)}`` over a whole trial, for each of ``fits``.

    ``fits`` are names from :data:`~dsest.estimators.regressions.FITS`. Signals
    are 1-D float64 arrays of one shape (n,), forces in N and positions in m; a
    fit needs only its own (naive: f1, x2_hat; ols, nwls: f1, x1, x2_hat,
    x1_tilde; reference: f2, x2). ``eps_m`` (m) regularises the NWLS weights.
    The estimate (N/m) is the first sum over the second
    (:func:`~dsest.estimators.lsq.ratio`).
    """
    unknown = [f for f in fits if f not in FITS]
    if unknown:
        raise ValueError(f"unknown fit {unknown[0]!r}; expected one of {', '.join(FITS)}")
    expert = tuple(f for f in FITS if f in fits and f != "reference")
    totals = {f: np.zeros(2) for f in FITS if f in fits}
    n = len(x2_hat if expert else x2)
    x2_hat_0 = float(x2_hat[0]) if expert and n else None
    x2_0 = float(x2[0]) if "reference" in fits and n else None
    for start in range(0, n, block):
        part = slice(start, start + block)
        terms = {}
        if expert:
            terms = regression_set(expert, f1=f1[part], x1=None if x1 is None else x1[part],
                                   x2_hat=x2_hat[part],
                                   x1_tilde=None if x1_tilde is None else x1_tilde[part],
                                   x2_hat_0=x2_hat_0, eps_m=eps_m)
        if "reference" in fits:
            terms["reference"] = regression_terms("reference", f2=f2[part], x2=x2[part],
                                                  x2_0=x2_0)
        for fit, (y, phi, w) in terms.items():
            totals[fit] += weighted_sums(y, phi, w)
    return {f: (float(s[0]), float(s[1])) for f, s in totals.items()}
