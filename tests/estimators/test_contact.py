"""``--contact auto``: the contact samples of a one-sided wall (dsest.estimators.contact)."""

from __future__ import annotations

import numpy as np
import pytest

from dsest.errors import InputError
from dsest.estimators.contact import (
    C_NOISE,
    FLOOR_FRACTION,
    HYSTERESIS,
    Contact,
    find_contact,
    free_level,
    half_sample_mode,
)
from dsest.estimators.selection import parse
from tests.estimators.wall import B, K, wall


def _true_segments(contact: np.ndarray) -> list[tuple[int, int]]:
    edges = np.diff(np.concatenate(([0], contact.astype(int), [0])))
    return list(zip(np.flatnonzero(edges == 1), np.flatnonzero(edges == -1), strict=True))


def _fit(rec: dict[str, np.ndarray], mask: np.ndarray, intercept: bool = False) -> np.ndarray:
    """f2 on [x2, v2] (and 1) over the masked samples, by numpy's least squares."""
    columns = [rec["x2"][mask], rec["v2"][mask]] + ([np.ones(mask.sum())] if intercept else [])
    return np.linalg.lstsq(np.column_stack(columns), rec["f2"][mask], rcond=None)[0]


def _assert_edges(found: Contact, rec: dict[str, np.ndarray], samples: int) -> None:
    truth = _true_segments(rec["contact"])
    assert len(found.segments) == len(truth) == 3
    for (a, b), (ta, tb) in zip(found.segments, truth, strict=True):
        assert abs(a - ta) <= samples and abs(b - tb) <= samples, (found.segments, truth)


@pytest.mark.parametrize("seed", [0, 1, 2, 3])
def test_the_wall_is_found_and_fitted_within_the_issues_tolerances(seed):
    rec = wall(seed=seed)
    found = find_contact(rec["t"], rec["f2"])
    _assert_edges(found, rec, samples=3)
    assert (found.mask != rec["contact"]).sum() <= 12
    np.testing.assert_array_equal(
        found.mask,
        np.isin(np.arange(rec["t"].size), np.r_[tuple(slice(*s) for s in found.segments)]),
    )
    assert found.n_selected == int(found.mask.sum())
    k, b = _fit(rec, found.mask)
    assert abs(k - K) / K < 0.005 and abs(b - B) / abs(B) < 0.02, (k, b)
    # the whole recording, unselected, is far off: the free samples pull k down
    k_all, _ = _fit(rec, np.ones(rec["t"].size, dtype=bool))
    assert k_all < 0.9 * K


def test_select_x2_gt_0_fits_the_wall_too():
    rec = wall(seed=5)
    mask = parse("x2 > 0").mask(rec)
    np.testing.assert_array_equal(mask, rec["contact"])
    k, b = _fit(rec, mask)
    assert abs(k - K) / K < 0.005 and abs(b - B) / abs(B) < 0.02


def test_the_threshold_is_five_noise_sds_from_a_robust_level():
    rec = wall(seed=11, noise_n=0.02)
    found = find_contact(rec["t"], rec["f2"])
    assert abs(found.level) < 0.003
    assert found.noise == pytest.approx(0.02, rel=0.1)
    deviation = np.abs(rec["f2"] - found.level).max()
    assert found.threshold == max(C_NOISE * found.noise, FLOOR_FRACTION * deviation)
    assert found.release == HYSTERESIS * found.threshold
    # outside contact no sample is above the threshold; in contact, the first one is
    assert not np.any(np.abs(rec["f2"][~found.mask] - found.level) > found.threshold)


def test_a_biased_sensor_is_found_at_its_own_level():
    rec = wall(seed=3, bias_n=0.3)
    found = find_contact(rec["t"], rec["f2"])
    assert found.level == pytest.approx(0.3, abs=0.003)
    _assert_edges(found, rec, samples=3)
    k, b, bias = _fit(rec, found.mask, intercept=True)
    assert abs(k - K) / K < 0.005 and abs(b - B) / abs(B) < 0.02 and abs(bias - 0.3) < 0.01


@pytest.mark.parametrize("b", [0.0, 2.0])
def test_a_passive_wall_is_found_within_a_few_samples(b):
    # without damping, the force grows from zero: the samples below the release (K x < 0.05
    # N: x < 0.5 mm, 3 samples at 0.15 m/s) and a little more with the noise are missed
    rec = wall(seed=4, b=b)
    found = find_contact(rec["t"], rec["f2"])
    _assert_edges(found, rec, samples=3 if b else 8)
    k, b_hat = _fit(rec, found.mask)
    assert abs(k - K) / K < 0.005 and abs(b_hat - b) < 0.04


def test_noise_free_data_use_the_floor():
    rec = wall(noise_n=0.0)
    found = find_contact(rec["t"], rec["f2"])
    assert found.noise == 0.0 and found.level == 0.0
    assert found.threshold == FLOOR_FRACTION * np.abs(rec["f2"]).max()
    _assert_edges(found, rec, samples=1)


def test_a_known_level_is_kept():
    rec = wall(seed=2, bias_n=0.1)
    found = find_contact(rec["t"], rec["f2"], level=0.1)
    assert found.level == 0.1
    assert found.noise == pytest.approx(0.02, rel=0.1)


@pytest.mark.parametrize("seed", range(5))
def test_free_motion_alone_has_no_contact(seed):
    rec = wall(pushes=(), gaps=(3.0,), seed=seed)
    assert not rec["contact"].any()
    found = find_contact(rec["t"], rec["f2"])
    assert found.segments == () and not found.mask.any()


def test_a_knock_is_dropped_and_a_short_release_is_bridged():
    t = np.arange(2000) / 1000.0
    f = np.random.default_rng(0).normal(0.0, 0.01, t.size)
    knock = f.copy()
    knock[500:510] += 1.0  # 10 ms: shorter than MIN_DURATION_S
    assert find_contact(t, knock).segments == ()
    split = f.copy()
    split[500:700] += 1.0
    split[730:900] += 1.0  # 30 ms below the level: one contact (MIN_GAP_S is 50 ms)
    assert find_contact(t, split).segments == ((500, 900),)
    apart = f.copy()
    apart[500:700] += 1.0
    apart[800:900] += 1.0  # 100 ms apart: two contacts
    assert find_contact(t, apart).segments == ((500, 700), (800, 900))
    # a contact pushing the other way is found the same (|f - level|)
    assert find_contact(t, -apart).segments == ((500, 700), (800, 900))


def test_the_half_sample_mode():
    assert half_sample_mode([5.0]) == 5.0
    assert half_sample_mode([1.0, 3.0]) == 2.0
    assert half_sample_mode([1.0, 2.0, 2.1]) == pytest.approx(2.05)
    assert half_sample_mode([1.0, 2.0, 3.0]) == 2.0
    assert half_sample_mode([1.0, 1.1, 1.2, 1.25, 7.0, 9.0, 20.0]) == pytest.approx(1.225)
    # a cluster of 30 % among values spread over a wide range: the cluster's centre
    rng = np.random.default_rng(1)
    values = np.concatenate([rng.normal(0.3, 0.01, 300), rng.uniform(-1.0, 3.0, 700)])
    assert half_sample_mode(values) == pytest.approx(0.3, abs=0.01)
    assert free_level(values)[0] == pytest.approx(0.3, abs=0.002)
    with pytest.raises(ValueError):
        half_sample_mode([])


def test_bad_arrays_are_named():
    t = np.arange(5) / 1000.0
    with pytest.raises(InputError, match="column 'f2': must be 1-D like t"):
        find_contact(t, np.zeros(4))
    with pytest.raises(InputError, match="column 'tau': must be finite"):
        find_contact(t, np.array([0.0, np.nan, 0, 0, 0]), column="tau")
    with pytest.raises(InputError, match="column 't': must increase strictly"):
        find_contact(t[::-1], np.zeros(5))
    empty = find_contact(np.zeros(0), np.zeros(0))
    assert empty.segments == () and empty.mask.shape == (0,)
