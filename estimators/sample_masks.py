"""The samples of a trial that its fits take: ``--select EXPR`` and ``--contact auto``.

A wall, a limb or a piece of foam pushes back only while touched; the free-motion samples
between the pushes pull k̂ far below its stiffness. :func:`sample_masks` turns a parsed
selection (:mod:`dsest.estimators.selection`) and/or the contact rule
(:func:`dsest.estimators.contact.find_contact`) into the masks of a trial's fits:

* ``--select EXPR``: one mask, the samples where ``EXPR`` holds, for every fit;
* ``--contact auto``: the contact samples of the force each side measures: ``f1`` (the
  expert-side force) for the expert-side fits (naive, ols, nwls), ``f2`` (the novice's own
  force sensor) for the reference, the novice-side fit of a device trial;
* both: the samples both keep.

The fits (:mod:`dsest.estimators.sums`, :mod:`dsest.estimators.damping`) give the other
samples weight zero, so that every method, both offsets modes, both models and the
intervals see the selected samples only, while the velocities are still computed on the
whole trial. The selected samples of all segments are fitted together as one estimate;
the interval's clusters (:func:`selection_clusters`) are the selected segments'
half-swings, or the segment itself when it has fewer than :data:`MIN_SEGMENT_SWINGS`
whole half-swings (one push into a wall is one cluster).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from dsest.errors import InputError
from dsest.estimators.contact import find_contact
from dsest.estimators.defaults import CONTACT_MODES
from dsest.estimators.diagnostics import movement_cycles
from dsest.estimators.selection import Selection
from dsest.estimators.trial import Mask, Signal, Trial

__all__ = [
    "CONTACT_AUTO",
    "CONTACT_CHOICES",
    "CONTACT_OFF",
    "MIN_SEGMENT_SWINGS",
    "SampleMasks",
    "sample_masks",
    "segment_ranges",
    "selection_clusters",
    "trial_channels",
]

#: ``--contact`` values (:data:`dsest.estimators.defaults.CONTACT_MODES`): no contact
#: rule (the default), or the rule of :mod:`dsest.estimators.contact`.
CONTACT_CHOICES = CONTACT_MODES
CONTACT_OFF, CONTACT_AUTO = CONTACT_MODES

#: A selected segment with at least this many whole half-swings is clustered by its
#: half-swings; one with fewer is one cluster.
MIN_SEGMENT_SWINGS = 2


@dataclass(frozen=True, eq=False)  # holds arrays: compared by identity
class SampleMasks:
    """The samples a trial's fits take (bool arrays of shape (n,)): ``expert`` for the
    expert-side fits (naive, ols, nwls), ``reference`` for the reference (None when the
    trial has no novice sensors)."""

    expert: Mask
    reference: Mask | None


def trial_channels(trial: Trial) -> dict[str, Signal | None]:
    """The channels of :data:`dsest.estimators.selection.CHANNELS` a trial has, in SI units
    (``t`` from the trial's first sample); those it lacks (the logged ``v1``, ``v2``,
    ``a2``, the novice's sensors) are None."""
    t = trial.t - trial.t[0] if len(trial.t) else trial.t
    return {
        "t": t,
        "x1": trial.x1,
        "x2_hat": trial.x2_hat,
        "x1_tilde": trial.x1_tilde,
        "x2": trial.x2,
        "f1": trial.f1,
        "f2": trial.f2,
        "v1": trial.v1,
        "v2": trial.v2,
        "a2": trial.a2,
    }


def sample_masks(
    trial: Trial, selection: Selection | None = None, contact: str = CONTACT_OFF
) -> SampleMasks | None:
    """The masks of ``trial``'s fits under ``selection`` and ``contact`` (the module's
    rule); None when neither is given (every sample, the fits as without).

    Raises :class:`~dsest.estimators.selection.SelectionError` (exit 2) when the selection
    names a channel the trial lacks, and :class:`InputError` naming the trial (and the
    force column under ``--contact auto``) when a fit is left with no sample.
    """
    if contact not in CONTACT_CHOICES:
        raise ValueError(f"contact must be one of {', '.join(CONTACT_CHOICES)}, got {contact!r}")
    if selection is None and contact == CONTACT_OFF:
        return None
    has_ref = trial.x2 is not None and trial.f2 is not None
    n = len(trial.t)
    chosen = np.ones(n, dtype=np.bool_)
    what = []
    if selection is not None:
        chosen &= selection.mask(trial_channels(trial))
        what.append(f"--select {selection.text!r}")
    expert, reference = chosen, chosen.copy() if has_ref else None
    column = None
    if contact == CONTACT_AUTO:
        what.append("--contact auto")
        expert = chosen & _contact(trial, trial.f1, "f1")
        if reference is not None and trial.f2 is not None:
            reference = chosen & _contact(trial, trial.f2, "f2")
        column = "f1"
    for mask, side, force in ((expert, "expert-side", "f1"), (reference, "reference", "f2")):
        if mask is not None and not mask.any():
            raise InputError(
                f"{' and '.join(what)} selects no sample of the {side} fits "
                f"(of {n}); loosen the selection",
                trial=trial.trial_id,
                column=None if column is None else force,
            )
    return SampleMasks(expert=expert, reference=reference)


def _contact(trial: Trial, force: Signal, column: str) -> Mask:
    """The contact samples of ``force`` (:func:`~dsest.estimators.contact.find_contact`)."""
    try:
        return find_contact(trial.t, force, column=column).mask
    except InputError as exc:
        raise exc.located(trial=trial.trial_id) from None


def segment_ranges(mask: npt.NDArray[np.bool_]) -> npt.NDArray[np.intp]:
    """The runs of selected samples of ``mask`` as an (r, 2) array of half-open
    ``[start, stop)`` sample ranges, in order."""
    edges = np.diff(np.concatenate(([0], mask.astype(np.int8), [0])))
    return np.stack([np.flatnonzero(edges == 1), np.flatnonzero(edges == -1)], axis=1).astype(
        np.intp
    )


def selection_clusters(
    mask: npt.NDArray[np.bool_], x: Signal
) -> tuple[npt.NDArray[np.intp], npt.NDArray[np.int64]]:
    """``(starts, lengths)``: the interval's clusters of the samples ``mask`` selects of a
    trial whose movement is ``x`` (m, shape (n,)), as the fits take them (first samples of
    consecutive clusters, starting with 0; selected samples per cluster).

    Each selected segment is cut at its half-swings (its crossings of
    :func:`~dsest.estimators.diagnostics.movement_cycles` on the segment alone) when it
    has at least :data:`MIN_SEGMENT_SWINGS` whole half-swings, and is one cluster
    otherwise. The samples before the first segment and after the last are clusters of
    their own (the partial first and last batches that the batch-means interval leaves
    out, as a whole trial's; none when the selection starts at the first sample or ends at
    the last), those between two segments belong to the earlier one. A mask that selects
    every sample gives a whole trial's half-swings.
    """
    n = mask.size
    starts: list[int] = [0]
    ranges = segment_ranges(mask)
    for a, b in ranges:
        crossings = movement_cycles(x[a:b]).batches[1:]
        if int(a) > 0:
            starts.append(int(a))
        if crossings.size - 1 >= MIN_SEGMENT_SWINGS:
            starts.extend(int(a + c) for c in crossings)
    if ranges.size and int(ranges[-1, 1]) < n:
        starts.append(int(ranges[-1, 1]))
    out = np.asarray(starts, dtype=np.intp)
    lengths = np.add.reduceat(mask.astype(np.int64), out) if n else np.zeros(1, np.int64)
    return out, lengths
