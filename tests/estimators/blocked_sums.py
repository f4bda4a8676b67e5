"""The plain blockwise sums of each fit, written from the regression terms directly.

The reference the tests hold :func:`dsest.estimators.sums.trial_grams` to: its
``start`` sums must equal these bit for bit, and the blocking must not change them.
"""

from __future__ import annotations

import math
from collections.abc import Collection

import numpy as np

from dsest.estimators.lsq import weighted_sums
from dsest.estimators.regressions import (
    DEFAULT_EPS_M,
    FITS,
    regression_set,
    regression_terms,
)
from dsest.estimators.sums import BLOCK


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
    if expert and (f1 is None or x2_hat is None):
        raise ValueError(f"{', '.join(expert)} need f1 and x2_hat")
    if "reference" in fits and (f2 is None or x2 is None):
        raise ValueError("the reference needs f2 and x2")
    n = len(x2_hat) if x2_hat is not None and expert else len(x2) if x2 is not None else 0
    x2_hat_0 = float(x2_hat[0]) if x2_hat is not None and expert and n else math.nan
    x2_0 = float(x2[0]) if x2 is not None and "reference" in fits and n else math.nan
    for start in range(0, n, block):
        part = slice(start, start + block)
        terms = {}
        if expert and f1 is not None and x2_hat is not None:
            terms = regression_set(
                expert,
                f1=f1[part],
                x1=None if x1 is None else x1[part],
                x2_hat=x2_hat[part],
                x1_tilde=None if x1_tilde is None else x1_tilde[part],
                x2_hat_0=x2_hat_0,
                eps_m=eps_m,
            )
        if "reference" in fits and f2 is not None and x2 is not None:
            terms["reference"] = regression_terms("reference", f2=f2[part], x2=x2[part], x2_0=x2_0)
        for fit, (y, phi, w) in terms.items():
            totals[fit] += weighted_sums(y, phi, w)
    return {f: (float(s[0]), float(s[1])) for f, s in totals.items()}
