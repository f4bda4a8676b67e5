"""Diagnostics of one estimate: movement cycles, excitation, and the flags a lab should see.

Pure numpy on one trial's arrays (or, for :func:`outlier_flags`, on the estimates of
a file's repeats). The flags (:data:`dsest.estimators.methods.FLAGS`):

* ``negative``: k̂ <= 0 N/m, not a spring.
* ``low_excitation``: fewer than :data:`MIN_CYCLES` movement cycles, or a
  displacement range below :data:`MIN_RANGE_M`: too little motion to pin k down.
* ``delay_vs_duration``: the round trip 2δ is more than :data:`MAX_DELAY_FRACTION`
  of the trial, so the round-trip-delayed signals cover little of it (a delay typed
  in the wrong unit looks like this).
* ``offset_suspect``: the estimates with offsets measured from the start and with
  offsets fitted differ by more than the interval (and by more than
  :data:`OFFSET_TOLERANCE` of k̂): the trial did not start at rest or its force
  sensor is biased, so the paper's form is not to be trusted.
* ``k0_varies``: the trial's true stiffness (``k0_true``, simulated trials) changes within
  it (a step or ramp schedule, a limb's tone): k̂ is one stiffness fitted over the whole
  trial and its APE is against the whole-trial reference fit, not a score of k0 at each
  moment (:func:`k0_range`; ``dsest track`` follows the change).
* ``outlier``: far from the other repeats of its condition (a robust z-score,
  :func:`outlier_flags`).
"""

from __future__ import annotations

import math
from collections import defaultdict
from collections.abc import Hashable, Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

__all__ = [
    "Cycles",
    "HYSTERESIS",
    "K0_VARIES_TOLERANCE",
    "MAX_DELAY_FRACTION",
    "MIN_CYCLES",
    "MIN_RANGE_M",
    "OFFSET_TOLERANCE",
    "OUTLIER_MIN_REPEATS",
    "OUTLIER_Z",
    "describe",
    "k0_range",
    "k0_varies_note",
    "movement_cycles",
    "null_warning",
    "outlier_flags",
    "trial_flags",
]

#: Fewer movement cycles than this flag ``low_excitation``.
MIN_CYCLES = 2.0
#: A peak-to-peak displacement below this (m) flags ``low_excitation``: 1 mm is 20-50x
#: below the paper protocol's motion and 100x above an encoder's resolution.
MIN_RANGE_M = 1e-3
#: A round trip 2δ longer than this fraction of the trial flags ``delay_vs_duration``.
MAX_DELAY_FRACTION = 0.1
#: ``offset_suspect`` needs start and fit to differ by at least this fraction of k̂ too:
#: the intervals measure sensor noise only, and a model misfit (damping, friction) alone
#: moves the two forms apart by a few tenths of a per cent.
OFFSET_TOLERANCE = 0.01
#: Modified z-score ``0.6745 |k - median| / MAD`` above which a repeat is an ``outlier``
#: (Iglewicz and Hoaglin's rule).
OUTLIER_Z = 3.5
#: Fewest estimates in a condition for the outlier rule to apply.
OUTLIER_MIN_REPEATS = 5
#: Hysteresis of the cycle counter, as a fraction of the displacement range.
HYSTERESIS = 0.25
#: A ``k0_true`` whose range exceeds this fraction of its largest magnitude flags
#: ``k0_varies`` (the truth is exact: a constant trial repeats one value).
K0_VARIES_TOLERANCE = 1e-9


@dataclass(frozen=True)
class Cycles:
    """Movement cycles of one displacement signal.

    ``count``: cycles (stretches on one side of the mid-level, halved; float).
    ``batches``: sorted first-sample indices of the batches used for the interval,
    starting with 0: one batch per half-swing (from one crossing of the mid-level to
    the next), plus the partial pieces before the first crossing and after the last.
    ``range_m``: the peak-to-peak displacement (m).
    """

    count: float
    batches: np.ndarray
    range_m: float


def movement_cycles(x: np.ndarray) -> Cycles:
    """Cycles of a position signal ``x`` (m, shape (n,)).

    The signal is classified as above or below its mid-level with a hysteresis
    band of :data:`HYSTERESIS` of its range (so sensor noise does not count); each
    change of side is a half-swing.
    """
    x = np.asarray(x, dtype=np.float64)
    n = x.size
    lo, hi = (float(np.min(x)), float(np.max(x))) if n else (0.0, 0.0)
    span = hi - lo
    if not (math.isfinite(span) and span > 0):
        return Cycles(0.0, np.zeros(1, dtype=np.intp), span if math.isfinite(span) else 0.0)
    mid = (lo + hi) / 2
    band = HYSTERESIS * span / 2
    side = np.zeros(n, dtype=np.int8)
    side[x > mid + band] = 1
    side[x < mid - band] = -1
    marked = np.flatnonzero(side)
    values = side[marked]
    change = np.flatnonzero(values[1:] != values[:-1]) + 1
    crossings = marked[change]
    runs = crossings.size + 1 if marked.size else 0  # stretches on one side of the mid-level
    return Cycles(runs / 2, np.concatenate([[0], crossings]).astype(np.intp), span)


def trial_flags(
    k_hat: float | None,
    *,
    cycles: float,
    range_m: float,
    delay_s: float,
    duration_s: float,
    other_k: float | None = None,
    half_width: float | None = None,
) -> list[str]:
    """The flags of one estimate (all but ``outlier``, which needs the other repeats).

    ``k_hat`` and ``other_k``: the estimate and the one with the other offsets mode
    (N/m); ``half_width``: the larger half-width of their intervals (N/m; None
    without intervals); ``cycles``, ``range_m`` (m): the trial's motion;
    ``delay_s``, ``duration_s``: the one-way delay and the trial's length (s).
    """
    flags = []
    if k_hat is not None and k_hat <= 0:
        flags.append("negative")
    if cycles < MIN_CYCLES or not range_m >= MIN_RANGE_M:
        flags.append("low_excitation")
    if duration_s > 0 and 2 * delay_s > MAX_DELAY_FRACTION * duration_s:
        flags.append("delay_vs_duration")
    if k_hat is not None and other_k is not None:
        gap = abs(k_hat - other_k)
        if gap > OFFSET_TOLERANCE * abs(k_hat) and (half_width is None or gap > half_width):
            flags.append("offset_suspect")
    return flags


def k0_range(k0_true: np.ndarray | None) -> tuple[float, float] | None:
    """The lowest and highest true stiffness (N/m) of a trial whose ``k0_true`` (shape (n,),
    finite) changes within it (by more than :data:`K0_VARIES_TOLERANCE` of its magnitude);
    None for a constant or unknown (None, empty) truth."""
    if k0_true is None or not len(k0_true):
        return None
    lo, hi = float(np.min(k0_true)), float(np.max(k0_true))
    if not hi - lo > K0_VARIES_TOLERANCE * max(abs(lo), abs(hi)):
        return None
    return lo, hi


def k0_varies_note(lo: float, hi: float) -> str:
    """The results ``note`` of an estimate flagged ``k0_varies`` (``lo``, ``hi``: the range of
    the trial's true stiffness, N/m)."""
    return (
        f"k0_varies: k0_true goes from {lo:.4g} to {hi:.4g} N/m within the trial; k_hat is "
        "one stiffness fitted over the whole trial and ape_pct is against the whole-trial "
        "reference fit k_ref, not against k0 at each moment (dsest track follows the "
        "change)"
    )


def null_warning(trial_id: str, method: str, why: str) -> str:
    """The warning line of a null estimate (``dsest estimate``) or a null track (``dsest
    track``): ``why`` says what made it null."""
    return f"trial {trial_id!r}: {method} estimate is null: {why}"


def outlier_flags(keys: Sequence[Hashable], k_hat: Sequence[float | None]) -> list[bool]:
    """Which estimates are outliers among those with the same key (a condition x method).

    A group of at least :data:`OUTLIER_MIN_REPEATS` estimates flags those whose
    modified z-score ``0.6745 |k - median| / MAD`` exceeds :data:`OUTLIER_Z`
    (median and MAD of the group; a group with MAD 0 flags nothing). Null estimates
    are never outliers.
    """
    groups: dict[Hashable, list[int]] = defaultdict(list)
    for i, (key, k) in enumerate(zip(keys, k_hat, strict=True)):
        if k is not None and math.isfinite(k):
            groups[key].append(i)
    out = [False] * len(keys)
    for members in groups.values():
        if len(members) < OUTLIER_MIN_REPEATS:
            continue
        values = np.array([k_hat[i] for i in members], dtype=np.float64)
        med = float(np.median(values))
        mad = float(np.median(np.abs(values - med)))
        if not mad > 0:
            continue
        z = 0.6745 * np.abs(values - med) / mad
        for i, zi in zip(members, z, strict=True):
            out[i] = bool(zi > OUTLIER_Z)
    return out


def describe(flag: str, row: Mapping[str, Any]) -> str:
    """A short explanation of one flag of a results row, for a warning line."""
    k = row.get("k_hat")
    if flag == "negative":
        return f"k_hat = {k:.4g} N/m is not positive"
    if flag == "low_excitation":
        return (
            f"{row.get('cycles', 0):.1f} movement cycles, displacement range "
            f"{1e3 * (row.get('disp_range_m') or 0):.3g} mm: too little motion"
        )
    if flag == "delay_vs_duration":
        return (
            f"the round trip 2 x {row['delay_s']:.4g} s is long against the "
            f"{row['duration_s']:.4g} s trial (is the delay in the right unit?)"
        )
    if flag == "offset_suspect":
        return (
            "the estimate changes with the offsets mode (the trial did not start at "
            "rest or a force sensor is biased: fit the offsets)"
            if row.get("offsets") == "start"
            else "the estimate changes with the offsets mode (start vs fit)"
        )
    if flag == "k0_varies":
        mean, ref = row.get("k0_true"), row.get("k_ref")
        what = f" (mean k0_true {mean:.4g} N/m)" if mean is not None else ""
        against = f" = {ref:.4g} N/m" if ref is not None else ""
        return (
            f"the stiffness changes within the trial{what}: k_hat is one fit over the "
            f"whole trial, scored against the whole-trial reference fit k_ref{against} "
            "(dsest track follows the change)"
        )
    if flag == "outlier":
        return "far from the other repeats of its condition"
    return flag
