"""The model checks: each flag fires on its case and not on a clean linear trial.

Independent checks: statsmodels' cluster-robust OLS (the covariance and the F test of the
curvature terms), scipy's F distribution, numpy's lstsq (each side's slope), and the
estimators on the exact quasi-static dyad.
"""

import dataclasses

import numpy as np
import pytest
import scipy.stats
import statsmodels.api as sm

from dsest.estimators import model_checks as mc
from dsest.estimators.diagnostics import movement_cycles
from dsest.estimators.driver import Trial, estimate_trial
from tests.estimators.dyad import dyad

K = 80.0


def _motion(seconds: float = 40.0, rate: float = 500.0, seed: int = 0) -> np.ndarray:
    """A displacement over several swings (m): two tones, 25 mm, sensor noise 10 µm."""
    t = np.arange(0.0, seconds, 1 / rate)
    rng = np.random.default_rng(seed)
    d = 0.02 * np.sin(0.9 * t) + 0.005 * np.sin(2.3 * t + 0.4)
    return d + rng.normal(0.0, 1e-5, t.size)


def _noise(n: int, seed: int = 1, sd: float = 0.05) -> np.ndarray:
    return np.random.default_rng(seed).normal(0.0, sd, n)


@pytest.fixture(scope="module")
def d() -> np.ndarray:
    return _motion()


@pytest.fixture(scope="module")
def linear(d):
    return K * d + _noise(d.size)


def test_a_clean_linear_trial_raises_no_check(d, linear):
    for check in (mc.one_sided(d, linear), mc.misfit(d, linear)):
        assert not check.applies, check.reason
    assert not mc.ref_gap(81.0, (80.5, 81.5), 80.0, (79.6, 80.4)).applies
    level = mc.force_level(linear)
    assert not mc.implausible_units(float(np.ptp(d)), level, k_hat=81.0, k0_nominal=80).applies
    assert not mc.negative(80.0).applies


def test_one_sided_fires_on_a_wall_with_its_units(d):
    wall = K * np.maximum(d, 0.0) + _noise(d.size)
    check = mc.one_sided(d, wall)
    assert check.applies and check.flag == "one_sided"
    assert "below 0 mm" in check.reason and " N " in check.reason
    # the same wall seen from an origin in free space (the split moves to the mid-level)
    shifted = d - 0.012
    assert mc.one_sided(shifted, K * np.maximum(shifted, 0.0) + _noise(d.size)).applies


def test_one_sided_fires_on_two_slopes_beyond_their_intervals(d):
    """Half as stiff below 0: the force is not near zero there, the slopes differ; each
    side's slope is numpy's least-squares line and its interval statsmodels' cluster one."""
    force = np.where(d > 0, K * d, 0.5 * K * d) + _noise(d.size)
    check = mc.one_sided(d, force)
    assert check.applies and "differ beyond their intervals" in check.reason
    batches = movement_cycles(d).batches
    groups = np.searchsorted(batches, np.arange(d.size), side="right") - 1
    up = d > 0
    x = np.column_stack([np.ones(up.sum()), d[up]])
    slope = np.linalg.lstsq(x, force[up], rcond=None)[0][1]
    ours = mc.cluster_ols(x, force[up], groups[up])
    res = sm.OLS(force[up], x).fit(cov_type="cluster", cov_kwds={"groups": groups[up]})
    assert ours[0][1] == pytest.approx(slope, rel=1e-10)
    assert ours[1] is not None
    assert np.allclose(ours[1], res.cov_params(), rtol=1e-8)
    half = scipy.stats.t.ppf(0.975, ours[2] - 1) * np.sqrt(ours[1][1, 1])
    assert f"{slope:.4g} ± {half:.2g} N/m above 0 mm" in check.reason


def test_one_sided_spares_a_spring_moved_mostly_to_one_side():
    d = _motion() + 0.012  # a quarter of the range below the start, the rest above
    assert not mc.one_sided(d, K * d + _noise(d.size)).applies
    ramp = np.linspace(0.0, 0.03, 2000)  # one stretch from a hold: split at its mid-level
    out = mc.one_sided(ramp, K * ramp)
    assert not out.applies and out.reason == "stiffness 80 N/m above 15 mm, 80 N/m below"
    steps = np.r_[np.zeros(100), np.full(100, 0.03)]  # two holds: no slope on either side
    assert "not testable" in mc.one_sided(steps, K * steps).reason


def test_misfit_fires_on_a_quadratic_spring_and_matches_statsmodels(d):
    force = K * d * (1 + 0.3 * d / np.max(np.abs(d))) + _noise(d.size)
    check = mc.misfit(d, force)
    assert check.applies and check.flag == "misfit"
    batches = movement_cycles(d).batches
    groups = np.searchsorted(batches, np.arange(d.size), side="right") - 1
    z = d / np.max(np.abs(d))
    x = np.column_stack([np.ones_like(d), d, z * z, z * np.abs(z)])
    res = sm.OLS(force, x).fit(cov_type="cluster", cov_kwds={"groups": groups})
    test = res.f_test(np.array([[0, 0, 1, 0], [0, 0, 0, 1]]))
    f_stat, p = float(np.squeeze(test.fvalue)), float(test.pvalue)
    assert int(test.df_denom) == len(batches) - 1
    assert f"F = {f_stat:.3g} on 2 and {len(batches) - 1} df, p = {p:.2g}" in check.reason
    # the size rule: the RMS change of the fitted force over the straight line's variation
    line = np.column_stack([np.ones_like(d), d])
    b0 = np.linalg.lstsq(line, force, rcond=None)[0]
    change = res.fittedvalues - line @ b0
    fraction = np.sqrt(np.mean(change**2)) / (abs(b0[1]) * np.std(d))
    assert f"{100 * fraction:.3g} %" in check.reason and fraction > mc.MISFIT_FRACTION
    # a curvature too small to matter is significant but not flagged
    slight = K * d * (1 + 0.02 * d / np.max(np.abs(d))) + _noise(d.size)
    assert not mc.misfit(d, slight).applies


def test_the_f_tail_with_two_numerator_degrees_is_exact():
    for f_stat, m in ((0.5, 3), (2.0, 9), (7.3, 40), (40.0, 120)):
        assert mc.f_pvalue_2(f_stat, m) == pytest.approx(scipy.stats.f.sf(f_stat, 2, m), rel=1e-9)
    assert mc.f_pvalue_2(0.0, 5) == 1.0


def test_ref_gap_needs_both_the_factor_and_both_intervals():
    assert mc.ref_gap(84.0, (83.0, 85.0), 60.0, (59.5, 60.5)).applies  # 1.4 apart
    assert mc.ref_gap(60.0, (59.0, 61.0), 84.0, (83.5, 84.5)).applies  # the reference high
    assert mc.ref_gap(100.0, None, 60.0, None).applies  # no intervals: the factor decides
    assert not mc.ref_gap(72.0, (71.0, 73.0), 60.0, (59.5, 60.5)).applies  # 1.2: the misfit
    # 1.4 apart but the intervals overlap: 84 - 60 = 24 < 14 + 11
    assert not mc.ref_gap(84.0, (70.0, 98.0), 60.0, (49.0, 71.0)).applies
    assert not mc.ref_gap(84.0, None, -60.0, None).applies  # negative speaks for it
    check = mc.ref_gap(84.0, (83.0, 85.0), 60.0, (59.5, 60.5), units="rotary")
    assert "1.4 times apart (+40 %)" in check.reason and "N·m/rad" in check.reason


def test_ref_gap_on_the_exact_dyad_with_a_reference_40_percent_off():
    s = dyad(60.0, delay_s=0.16, duration_s=60.0, noise_m=1e-5, noise_n=0.05)
    trial = Trial("t", "x", 0.16, 60.0, 0, s["t"], s["x1"], s["f1"], s["x2_hat"],
                  s["x1_tilde"], s["x2"], s["f2"])  # fmt: skip
    for factor, fires in ((1.0, False), (1.4, True), (0.6, True)):
        rows = estimate_trial(dataclasses.replace(trial, f2=factor * trial.f2))
        for row in rows[1:]:  # OLS, NWLS: exact on this dyad
            ci = (row["ci_low"], row["ci_high"])
            assert mc.ref_gap(row["k_hat"], ci, row["k_ref"], None).applies is fires


def test_implausible_units_catches_a_missing_mm_scale_and_a_wrong_force_unit(d, linear):
    span, level = float(np.ptp(d)), mc.force_level(linear)
    mm = mc.implausible_units(1e3 * span, level, k_hat=K / 1e3, k0_nominal=K)
    assert mm.applies
    assert f"displacement range {1e6 * span:.3g} mm is outside 0.1 mm to 2000 mm" in mm.reason
    assert "0.001 times k0_nominal" in mm.reason
    assert mc.implausible_units(span, 5e3).applies  # kN read as N... or a crash
    assert mc.implausible_units(span, 5e-4).applies  # mN read as N
    assert mc.implausible_units(1e-5, level).applies  # no motion at all
    assert mc.implausible_units(span, level, k_hat=K * 40, k0_nominal=K).applies
    assert not mc.implausible_units(span, level, k_hat=K * 20, k0_nominal=K).applies
    rotary = mc.implausible_units(80.0, 12.0, units="rotary")  # degrees read as rad
    assert rotary.applies and "80 rad" in rotary.reason
    assert not mc.implausible_units(1.4, 12.0, units="rotary").applies
    assert mc.force_level(np.r_[-np.ones(995), 1e6 * np.ones(5)]) == 1.0  # 0.5 % spikes


def test_negative_k_ref_from_a_flipped_force_sensor():
    s = dyad(60.0, delay_s=0.0, duration_s=30.0, noise_n=0.05)
    trial = Trial("t", "x", 0.0, 60.0, 0, s["t"], s["x1"], s["f1"], s["x2_hat"],
                  s["x1_tilde"], s["x2"], -s["f2"])  # fmt: skip
    k_ref = estimate_trial(trial, methods=("ols",))[0]["k_ref"]
    check = mc.negative(k_ref)
    assert check.applies and f"k_ref = {k_ref:.4g} N/m is not positive" in check.reason
    assert not mc.negative(-k_ref).applies and not mc.negative(None).applies
    assert "k_hat" in mc.negative(-1.0, name="k_hat").reason


def test_bad_arguments_are_refused(d, linear):
    with pytest.raises(ValueError, match="units"):
        mc.misfit(d, linear, units="imperial")
    with pytest.raises(ValueError, match="batches"):
        mc.one_sided(d, linear, batches=[5, 10])
    with pytest.raises(ValueError, match="shape"):
        mc.misfit(d, linear[:-1])
    assert "not testable" in mc.misfit(np.zeros(100), np.zeros(100)).reason
