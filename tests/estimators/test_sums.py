"""The blocked per-trial sums against whole-array fits and numpy.linalg.lstsq."""

import numpy as np
import pytest

from dsest.estimators.lsq import ratio
from dsest.estimators.naive import naive
from dsest.estimators.nwls import nwls
from dsest.estimators.ols import ols
from dsest.estimators.reference import reference
from dsest.estimators.sums import BLOCK
from tests.builders import spring_signals
from tests.estimators.blocked_sums import trial_sums

FITS = ("naive", "ols", "nwls", "reference")


@pytest.fixture
def noisy():
    # Longer than two blocks and not a multiple of the block: the last block is partial.
    s = spring_signals(k0=80.0, delay_s=0.16, n=2 * BLOCK + 1234)
    rng = np.random.default_rng(3)
    for name in ("f1", "x1", "x2_hat", "x1_tilde", "f2", "x2"):
        s[name] = s[name] + rng.normal(scale=1e-4, size=s[name].size)
    return s


def _signals(s):
    return {k: s[k] for k in ("f1", "x1", "x2_hat", "x1_tilde", "f2", "x2")}


def test_every_fit_equals_its_whole_array_estimator(noisy):
    sums = trial_sums(FITS, **_signals(noisy), eps_m=2e-4)
    s = noisy
    expected = {
        "naive": naive(s["f1"], s["x2_hat"]),
        "ols": ols(s["f1"], s["x1"], s["x2_hat"], s["x1_tilde"]),
        "nwls": nwls(s["f1"], s["x1"], s["x2_hat"], s["x1_tilde"], eps=2e-4),
        "reference": reference(s["f2"], s["x2"]),
    }
    for fit in FITS:
        assert ratio(*sums[fit]) == pytest.approx(expected[fit], rel=1e-12), fit


def test_nwls_sums_match_lstsq_on_the_weighted_system(noisy):
    s = noisy
    d = s["x2_hat"] - s["x2_hat"][0]
    geom, local = s["x1_tilde"] - s["x2_hat"], s["x1"] - s["x2_hat"]
    y, phi = s["f1"] * geom, local * d
    sw = np.sqrt(1.0 / (np.hypot(geom, local) + 1e-4))
    expected = np.linalg.lstsq((sw * phi)[:, None], sw * y, rcond=None)[0][0]
    assert ratio(*trial_sums(("nwls",), **_signals(s))["nwls"]) == pytest.approx(expected, rel=1e-9)


@pytest.mark.parametrize("block", [1, 7, 1000, 10**6])
def test_block_size_does_not_change_the_sums(noisy, block):
    whole = trial_sums(FITS, **_signals(noisy), block=10**7)
    blocked = trial_sums(FITS, **_signals(noisy), block=block)
    for fit in FITS:
        assert blocked[fit] == pytest.approx(whole[fit], rel=1e-11), fit


def test_displacement_is_from_the_trials_first_sample_not_the_blocks(noisy):
    # Offsetting x2_hat changes nothing only if every block uses x2_hat[0] of the trial.
    shifted = dict(_signals(noisy))
    for k in ("x1", "x2_hat", "x1_tilde"):
        shifted[k] = shifted[k] + 0.5
    base = trial_sums(FITS, **_signals(noisy), block=100)
    moved = trial_sums(FITS, **shifted, block=100)
    for fit in ("naive", "ols", "nwls"):
        assert ratio(*moved[fit]) == pytest.approx(ratio(*base[fit]), rel=1e-6), fit


def test_only_the_requested_fits_and_their_signals_are_needed(noisy):
    out = trial_sums(("naive",), f1=noisy["f1"], x2_hat=noisy["x2_hat"])
    assert set(out) == {"naive"}
    out = trial_sums(("reference",), f2=noisy["f2"], x2=noisy["x2"])
    assert set(out) == {"reference"}


def test_unknown_fit_is_rejected(noisy):
    with pytest.raises(ValueError, match="unknown fit 'magic'"):
        trial_sums(("magic",), **_signals(noisy))
