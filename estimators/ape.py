"""The percentage errors of a stiffness estimate k̂ against its reference k_ref (N/m).

One rule, for a results row (:func:`ape_pct`, written by the driver) and for a results
table (:func:`percent_errors`, recomputed by the report: :func:`dsest.stats.summary.with_ape`):
the errors are defined when k̂ and k_ref are both present and finite and k_ref is not 0;
``APE = |k̂ - k_ref| / |k_ref| * 100`` and ``signed = (k̂ - k_ref) / |k_ref| * 100``
(negative: an underestimate), in %. :func:`_defined` and :func:`_errors` are that rule,
for floats and for arrays alike.
"""

from __future__ import annotations

from typing import TypeVar

import numpy as np

__all__ = ["ape_pct", "percent_errors"]

#: A float (one row) or a float64 array (a table's column).
Value = TypeVar("Value", float, np.ndarray)


def ape_pct(k_hat: float | None, k_ref: float | None) -> float | None:
    """The APE (%) of one estimate (N/m); None where the rule leaves it undefined."""
    if k_hat is None or k_ref is None or not _defined(k_hat, k_ref):
        return None
    return _errors(k_hat, k_ref)[0]


def percent_errors(k_hat: np.ndarray, k_ref: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``(APE, signed error)`` in % of the estimates ``k_hat`` against ``k_ref`` (N/m,
    float64, shape (n,), NaN for a missing value); NaN where the rule leaves them
    undefined."""
    defined = _defined(k_hat, k_ref)
    ape = np.full(k_hat.shape, np.nan)
    signed = np.full(k_hat.shape, np.nan)
    with np.errstate(over="ignore"):  # beyond float64 the error is inf, as for a float
        ape[defined], signed[defined] = _errors(k_hat[defined], k_ref[defined])
    return ape, signed


def _defined(k_hat: Value, k_ref: Value) -> np.bool_ | np.ndarray:
    defined: np.bool_ | np.ndarray = np.isfinite(k_hat) & np.isfinite(k_ref) & (k_ref != 0)
    return defined


def _errors(k_hat: Value, k_ref: Value) -> tuple[Value, Value]:
    """(APE, signed error) in % where the rule defines them."""
    diff = k_hat - k_ref
    scale = abs(k_ref)
    return abs(diff) / scale * 100.0, diff / scale * 100.0
