"""The APE rule: one definition for a results row and for a results table."""

import math

import numpy as np
import pytest

from dsest.estimators.ape import ape_pct, percent_errors

NAN, INF = math.nan, math.inf


def test_ape_and_signed_error():
    assert ape_pct(55.0, 60.0) == pytest.approx(100 * 5 / 60)
    assert ape_pct(65.0, -60.0) == pytest.approx(100 * 125 / 60)
    ape, signed = percent_errors(np.array([55.0, 65.0]), np.array([60.0, 60.0]))
    assert list(ape) == pytest.approx([100 * 5 / 60, 100 * 5 / 60])
    assert list(signed) == pytest.approx([-100 * 5 / 60, 100 * 5 / 60])  # below 0: too low


@pytest.mark.parametrize(
    ("k_hat", "k_ref"),
    [
        (None, 60.0),
        (60.0, None),
        (60.0, 0.0),
        (60.0, -0.0),
        (60.0, NAN),
        (60.0, INF),
        (NAN, 60.0),
        (INF, 60.0),
        (-INF, 60.0),
    ],
)
def test_undefined_where_either_is_missing_or_not_finite_or_the_reference_is_0(k_hat, k_ref):
    assert ape_pct(k_hat, k_ref) is None
    if k_hat is not None and k_ref is not None:
        ape, signed = percent_errors(np.array([k_hat]), np.array([k_ref]))
        assert np.isnan(ape[0]) and np.isnan(signed[0])


def test_the_row_and_the_table_agree_to_the_bit():
    rng = np.random.default_rng(0)
    k_ref = rng.normal(60, 30, 500)
    k_hat = k_ref * (1 + rng.normal(0, 0.2, 500))
    ape, signed = percent_errors(k_hat, k_ref)
    assert [ape_pct(float(h), float(r)) for h, r in zip(k_hat, k_ref, strict=True)] == list(ape)
    assert np.array_equal(np.abs(signed), ape)
    assert ape_pct(1.5e308, -1.5e308) == INF  # beyond float64: inf, for a row and a table alike
    assert percent_errors(np.array([1.5e308]), np.array([-1.5e308]))[0][0] == INF
