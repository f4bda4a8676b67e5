"""Each estimator against an independent formulation: numpy.linalg.lstsq on the weighted system."""

import numpy as np
import pytest

from dsest.estimators.naive import naive
from dsest.estimators.nwls import nwls, nwls_weights
from dsest.estimators.ols import ols
from dsest.estimators.reference import reference
from tests.builders import spring_signals


def _lstsq(y, phi, w=None):
    w = np.ones_like(phi) if w is None else w
    sw = np.sqrt(w)
    return np.linalg.lstsq((sw * phi)[:, None], sw * y, rcond=None)[0][0]


@pytest.fixture
def noisy():
    s = spring_signals(k0=80.0, delay_s=0.16, n=3000)
    rng = np.random.default_rng(7)
    for name, sd in (
        ("f1", 0.05),
        ("x1", 1e-4),
        ("x2_hat", 1e-4),
        ("x1_tilde", 1e-4),
        ("f2", 0.05),
        ("x2", 1e-4),
    ):
        s[name] = s[name] + rng.normal(scale=sd, size=s[name].size)
    return s


def test_naive_matches_lstsq(noisy):
    d = noisy["x2_hat"] - noisy["x2_hat"][0]
    assert naive(noisy["f1"], noisy["x2_hat"]) == pytest.approx(_lstsq(noisy["f1"], d), rel=1e-9)


def test_ols_matches_lstsq(noisy):
    s = noisy
    y = s["f1"] * (s["x1_tilde"] - s["x2_hat"])
    phi = (s["x1"] - s["x2_hat"]) * (s["x2_hat"] - s["x2_hat"][0])
    assert ols(s["f1"], s["x1"], s["x2_hat"], s["x1_tilde"]) == pytest.approx(
        _lstsq(y, phi), rel=1e-9
    )


def test_nwls_matches_lstsq(noisy):
    s = noisy
    eps = 2e-4
    y = s["f1"] * (s["x1_tilde"] - s["x2_hat"])
    phi = (s["x1"] - s["x2_hat"]) * (s["x2_hat"] - s["x2_hat"][0])
    w = 1.0 / (np.sqrt((s["x1_tilde"] - s["x2_hat"]) ** 2 + (s["x1"] - s["x2_hat"]) ** 2) + eps)
    np.testing.assert_allclose(
        nwls_weights(s["x1"], s["x2_hat"], s["x1_tilde"], eps), w, rtol=1e-14
    )
    assert nwls(s["f1"], s["x1"], s["x2_hat"], s["x1_tilde"], eps) == pytest.approx(
        _lstsq(y, phi, w), rel=1e-9
    )


def test_reference_matches_lstsq(noisy):
    e = noisy["x2"] - noisy["x2"][0]
    assert reference(noisy["f2"], noisy["x2"]) == pytest.approx(-_lstsq(noisy["f2"], e), rel=1e-9)


def test_nwls_rejects_nonpositive_eps(noisy):
    with pytest.raises(ValueError, match="eps"):
        nwls_weights(noisy["x1"], noisy["x2_hat"], noisy["x1_tilde"], 0.0)
