"""TrialTracker's selection of samples (the signals MASK and REFERENCE_MASK): a mask of
every sample changes nothing, unselected samples hold the estimate, and chunks give the
rows of one call, for both models."""

from __future__ import annotations

import numpy as np
import pytest

from dsest.estimators.tracker import MASK, REFERENCE_MASK, GridRows, TrialTracker
from dsest.jobs.track_trial import concat_rows
from tests.estimators.dyad import dyad


def _signals(k0: np.ndarray | float) -> dict[str, np.ndarray]:
    s = dyad(k0, delay_s=0.05, duration_s=20.0, rate_hz=200.0, noise_n=0.01, seed=2)
    s.pop("k0_true", None)
    return s


def _rows(model: str, signals: dict[str, np.ndarray], chunks: int = 1) -> GridRows:
    tracker = TrialTracker(
        ("naive", "ols", "nwls"), horizon_s=3.0, rate_hz=20.0, offsets="fit", model=model
    )
    n = signals["t"].size
    parts = []
    for piece in np.array_split(np.arange(n), chunks):
        parts.append(tracker.update({k: v[piece] for k, v in signals.items()}))
    parts.append(tracker.finish())
    return concat_rows(parts)


@pytest.mark.parametrize("model", ["k", "kb"])
def test_a_mask_of_every_sample_changes_nothing(model: str) -> None:
    signals = _signals(60.0)
    every = np.ones(signals["t"].size, dtype=np.bool_)
    plain = _rows(model, signals)
    masked = _rows(model, {**signals, MASK: every, REFERENCE_MASK: every})
    for name in ("k_hat", "memory_s", "stale_s", "k_ref"):
        np.testing.assert_array_equal(getattr(masked, name), getattr(plain, name))


@pytest.mark.parametrize("model", ["k", "kb"])
def test_unselected_samples_hold_the_estimate(model: str) -> None:
    """The stiffness steps from 60 to 200 N/m at 10 s, but only the first 10 s are selected:
    the track holds its 60 N/m (and its memory) to the end, while stale_s grows; the
    reference, selected throughout, follows the step. Chunked, the same rows."""
    signals = _signals(np.where(np.arange(4000) < 2000, 60.0, 200.0))
    t = signals["t"]
    mask = t < 10.0
    selected = {**signals, MASK: mask, REFERENCE_MASK: np.ones_like(mask)}
    rows = _rows(model, selected)
    late = rows.t > 10.5
    for i in range(3):
        held = rows.k_hat[i, late]
        assert np.all(held == held[0]) and abs(held[0] - 60.0) < 3.0
        assert np.all(rows.memory_s[i, late] == rows.memory_s[i, late][0])
        assert np.all(np.diff(rows.stale_s[i, late]) > 0)
    assert rows.k_ref[-1] > 150.0  # moving to 200 N/m, far from the held 60
    chunked = _rows(model, selected, chunks=7)
    np.testing.assert_allclose(chunked.k_hat, rows.k_hat, rtol=1e-9)
