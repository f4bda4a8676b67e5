"""Holm's step-down adjustment of a family of p-values (R's ``p.adjust(p, "holm")``)."""

from __future__ import annotations

import math
from collections.abc import Sequence

__all__ = ["holm"]


def holm(p_values: Sequence[float | None]) -> list[float | None]:
    """Holm-adjusted p-values, in the order given.

    Sorted ascending ``p_(1) <= ... <= p_(m)``, the adjusted value of ``p_(i)`` is
    ``min(1, max_{j <= i} (m - j + 1) p_(j))``. ``None`` or NaN entries (tests not
    performed) stay ``None`` and do not count in the family size ``m``, as in R.
    """
    present = [
        (i, float(p)) for i, p in enumerate(p_values) if p is not None and not math.isnan(float(p))
    ]
    for _, p in present:
        if not 0.0 <= p <= 1.0:
            raise ValueError(f"p-value {p} is outside [0, 1]")
    m = len(present)
    out: list[float | None] = [None] * len(p_values)
    running = 0.0
    for rank, (i, p) in enumerate(sorted(present, key=lambda item: item[1])):
        running = max(running, min(1.0, (m - rank) * p))
        out[i] = running
    return out
