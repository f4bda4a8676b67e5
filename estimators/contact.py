"""Contact with a one-sided environment (``--contact auto``): the samples where the force is
not at its free-motion level.

A wall, a limb or a piece of foam pushes back only while it is touched; in between, the
force sensor reads its free-motion level (zero, or its bias) plus noise. A stiffness is
carried by the contact samples only, and :func:`find_contact` finds them from the force
``f`` (any unit: N, or N·m on a rotary joint) and the sample times ``t`` (s):

1. **Free-motion level and noise** (:func:`free_level`). The level starts at the
   half-sample mode of ``f`` (Bickel and Frühwirth 2006: keep the ⌈m/2⌉ consecutive sorted
   values of smallest range until three or fewer remain), the densest value of the
   recording, which is free motion as long as free motion is the largest cluster of
   equal forces (contact forces spread over their whole range). The noise starts at
   ``q₂₅(|f − level|) / 0.3186`` (the 25 % quantile of ``|N(0, σ²)|`` is 0.3186 σ). Then,
   until the set stops changing (at most :data:`MAX_ROUNDS` rounds), the free samples are
   those with ``|f − level| <= C_NOISE · noise``, the level is their median and the noise
   is ``1.4826 · MAD`` of them (σ for Gaussian noise; the cut at 5 σ biases it by < 0.1 %).
   A known level (``level=``, e.g. 0 N for a rendered wall) replaces the estimate.
2. **Threshold.** ``threshold = max(C_NOISE · noise, FLOOR_FRACTION · max|f − level|)``
   with ``C_NOISE = 5`` (a free sample of Gaussian noise exceeds it with probability
   5.7e-7) and ``FLOOR_FRACTION = 0.01`` (1 % of the largest force: the threshold of
   noise-free or quantised data); ``release = HYSTERESIS · threshold`` with
   ``HYSTERESIS = 0.5``.
3. **Runs with hysteresis.** A contact run is a maximal run of samples with
   ``|f − level| > release`` that holds at least one sample with ``|f − level| >
   threshold`` (contact starts above the threshold and ends below half of it).
4. **Gaps.** Two runs less than :data:`MIN_GAP_S` = 50 ms apart (from the last sample of
   one to the first of the next) are one contact: the force of a wall with negative
   damping passes through its free level just after the touch (``f = B v`` < 0 at x = 0,
   then ``K x`` takes over), and noise can dip below the release within a contact. That
   passage lasts about ``2 · release / |df/dt|`` (7 ms on a 100 N/m wall pushed at
   0.15 m/s with 0.02 N of noise, 18 ms with 0.05 N); the price is that a release of the
   contact shorter than 50 ms is not seen (its samples count as contact).
5. **Duration.** Runs lasting less than :data:`MIN_DURATION_S` = 20 ms (first to last
   sample) are dropped: a knock or a spike is not a contact.

It returns a :class:`Contact`: the boolean mask (shape (n,)), the segments as half-open
index ranges ``[start, stop)`` (Python slices), and the level, the noise, the threshold and
the release (in the unit of ``f``). A force that never leaves its level gives no segment.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from dsest.errors import InputError

__all__ = [
    "C_NOISE",
    "FLOOR_FRACTION",
    "HYSTERESIS",
    "MAX_ROUNDS",
    "MIN_DURATION_S",
    "MIN_GAP_S",
    "Contact",
    "find_contact",
    "free_level",
    "half_sample_mode",
]

#: The threshold in noise standard deviations.
C_NOISE = 5.0
#: The smallest threshold, as a fraction of the largest ``|f − level|``.
FLOOR_FRACTION = 0.01
#: Contact ends below this fraction of the threshold.
HYSTERESIS = 0.5
#: Runs closer than this (s) are one contact.
MIN_GAP_S = 0.05
#: Runs shorter than this (s) are not a contact.
MIN_DURATION_S = 0.02
#: Most rounds of the level and noise refinement.
MAX_ROUNDS = 20

#: ``q₂₅(|N(0, 1)|)``: the 25 % quantile of the absolute value of a standard normal.
_Q25_HALF_NORMAL = 0.31863936396437514
#: ``1 / Φ⁻¹(3/4)``: the MAD of a normal sample times this is its standard deviation.
_MAD_TO_SD = 1.482602218505602

_Floats = npt.NDArray[np.float64]


@dataclass(frozen=True, eq=False)  # holds an array: compared by identity
class Contact:
    """The contact samples of one recording (:func:`find_contact`).

    ``mask``: bool, shape (n,); ``segments``: half-open ``(start, stop)`` index ranges, in
    order; ``level``, ``noise``, ``threshold``, ``release``: in the unit of the force.
    """

    mask: npt.NDArray[np.bool_]
    segments: tuple[tuple[int, int], ...]
    level: float
    noise: float
    threshold: float
    release: float

    @property
    def n_selected(self) -> int:
        """The number of contact samples."""
        return int(self.mask.sum())


def half_sample_mode(values: npt.ArrayLike) -> float:
    """The half-sample mode of ``values`` (Bickel and Frühwirth 2006), a robust estimate of
    the densest value; ValueError on an empty input."""
    y = np.sort(np.asarray(values, dtype=np.float64).ravel())
    if y.size == 0:
        raise ValueError("the half-sample mode of no values")
    while y.size > 3:
        h = (y.size + 1) // 2
        widths = y[h - 1 :] - y[: y.size - h + 1]
        j = int(np.argmin(widths))
        y = y[j : j + h]
    if y.size == 3:
        low, high = y[1] - y[0], y[2] - y[1]
        if low < high:
            return float((y[0] + y[1]) / 2)
        if high < low:
            return float((y[1] + y[2]) / 2)
        return float(y[1])
    return float(y.mean())


def free_level(force: npt.ArrayLike, level: float | None = None) -> tuple[float, float]:
    """The free-motion ``(level, noise)`` of a force (step 1 of the module's rule).

    ``level`` given: kept, and only the noise is estimated.
    """
    f = np.asarray(force, dtype=np.float64)
    known = level is not None
    centre = float(level) if level is not None else half_sample_mode(f)
    noise = float(np.quantile(np.abs(f - centre), 0.25)) / _Q25_HALF_NORMAL
    free: npt.NDArray[np.bool_] | None = None
    for _ in range(MAX_ROUNDS):
        now = np.abs(f - centre) <= C_NOISE * noise
        if free is not None and np.array_equal(now, free):
            break
        free = now
        kept = f[free]
        if not known:
            centre = float(np.median(kept))
        noise = _MAD_TO_SD * float(np.median(np.abs(kept - centre)))
    return centre, noise


def _runs(flags: npt.NDArray[np.bool_]) -> npt.NDArray[np.int64]:
    """The runs of True in ``flags`` as an (r, 2) array of half-open ``[start, stop)``."""
    edges = np.diff(np.concatenate(([0], flags.astype(np.int8), [0])))
    starts = np.flatnonzero(edges == 1)
    stops = np.flatnonzero(edges == -1)
    return np.stack([starts, stops], axis=1).astype(np.int64)


def _joined(runs: Sequence[tuple[int, int]], t: _Floats, gap_s: float) -> list[tuple[int, int]]:
    """``runs`` with those less than ``gap_s`` apart (last sample to first) merged."""
    out: list[tuple[int, int]] = []
    for start, stop in runs:
        if out and t[start] - t[out[-1][1] - 1] < gap_s:
            out[-1] = (out[-1][0], stop)
        else:
            out.append((start, stop))
    return out


def find_contact(
    t: npt.ArrayLike,
    force: npt.ArrayLike,
    *,
    level: float | None = None,
    c_noise: float = C_NOISE,
    floor_fraction: float = FLOOR_FRACTION,
    hysteresis: float = HYSTERESIS,
    min_gap_s: float = MIN_GAP_S,
    min_duration_s: float = MIN_DURATION_S,
    column: str = "f2",
) -> Contact:
    """The contact samples of a force ``force`` sampled at times ``t`` (s): the rule of this
    module, with its constants as keyword arguments. ``level``: the known free-motion level
    (None: estimated). ``column`` names the force in errors: an
    :class:`~dsest.errors.InputError` for arrays that are not 1-D of one length, a force
    that is not finite, or times that do not increase."""
    times = np.asarray(t, dtype=np.float64)
    f = np.asarray(force, dtype=np.float64)
    if f.ndim != 1 or times.shape != f.shape:
        raise InputError(
            f"must be 1-D like t, got shapes {f.shape} and {times.shape}", column=column
        )
    if not np.all(np.isfinite(f)):
        raise InputError("must be finite to find the contact samples", column=column)
    if f.size > 1 and not np.all(np.diff(times) > 0):
        raise InputError("must increase strictly to find the contact samples", column="t")
    if f.size == 0:
        empty = np.zeros(0, dtype=np.bool_)
        return Contact(empty, (), math.nan, math.nan, math.nan, math.nan)
    centre, noise = free_level(f, level)
    deviation = np.abs(f - centre)
    threshold = max(c_noise * noise, floor_fraction * float(deviation.max()))
    release = hysteresis * threshold
    above = deviation > threshold
    candidates = _runs(deviation > release)
    if candidates.size:
        # a run of samples above the release is contact when one of them is above threshold
        inside = np.concatenate(([0], np.cumsum(above, dtype=np.int64)))
        count = inside[candidates[:, 1]] - inside[candidates[:, 0]]
        candidates = candidates[count > 0]
    runs = _joined([(int(a), int(b)) for a, b in candidates], times, min_gap_s)
    segments = tuple((a, b) for a, b in runs if times[b - 1] - times[a] >= min_duration_s)
    mask = np.zeros(f.size, dtype=np.bool_)
    for a, b in segments:
        mask[a:b] = True
    return Contact(mask, segments, centre, noise, threshold, release)
