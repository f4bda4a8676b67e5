"""velocity_measures: the rows of velocity_index and velocity_bins from one computation."""

import dataclasses

import pytest

from dsest.estimators.driver import Trial
from dsest.estimators.robot import RobotDynamics
from dsest.estimators.velocity import velocity_bins, velocity_index, velocity_measures
from tests.estimators.dyad import damped_signals

ROBOT = (1.5, 20.0, 0.03, 1.5, 20.0)  # m1, b1, coulomb1, m2, b2 (dyad.damped_signals)


def _trial(robot=None):
    s = damped_signals(
        k0=200.0,
        b0=10.0,
        amplitude_m=0.05,
        omegas=(1.0, 3.0),
        duration_s=20.0,
        noise_m=1e-5,
        noise_n=0.05,
        seed=2,
        reflex_gain=0.0 if robot else 20.0,
        robot=robot,
    )
    return Trial(trial_id="m", axis="x", delay_s=0.16, k0_nominal=200.0, repeat=0, **s)


@pytest.mark.parametrize("with_robot", [False, True])
def test_the_same_rows_as_the_two_functions(with_robot):
    robot = RobotDynamics(1.5, 20.0, 0.03, 1.5, 20.0, 0.03) if with_robot else None
    trial = _trial(ROBOT if with_robot else None)
    kw = dict(ci_level=0.9, window_s=0.03, robot=robot, eps=2e-4)
    index, binned = velocity_measures(trial, bins=4, **kw)
    assert index == velocity_index(trial, **kw)
    assert binned == velocity_bins(trial, bins=4, **kw)
    assert {r["method"] for r in index} == {"naive", "ols", "nwls", "reference"}
    assert all(r["vdi"] is not None for r in index) and len(binned) == 16


def test_without_novice_sensors_and_with_fewer_methods():
    trial = dataclasses.replace(_trial(), x2=None, f2=None)
    index, binned = velocity_measures(trial, ("nwls", "reference"), bins=[0.001, 0.02, 0.1])
    assert [r["method"] for r in index] == ["nwls"]
    assert binned == velocity_bins(trial, ("nwls",), bins=[0.001, 0.02, 0.1])
