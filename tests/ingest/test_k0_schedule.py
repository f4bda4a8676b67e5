"""Stiffness schedules: parsing, evaluation, the plant's per-step array, errors."""

import numpy as np
import pytest

from dsest.errors import ConfigError
from dsest.ingest.synth.schedule import Change, K0Schedule, parse_schedule, per_step


def test_constant_step_ramp_and_chain():
    assert parse_schedule(60) == K0Schedule(60.0)
    assert parse_schedule("60").constant
    step = parse_schedule("60>120@30")
    assert step == K0Schedule(60.0, (Change(120.0, 30.0, 30.0),))
    np.testing.assert_array_equal(step.at(np.array([0.0, 29.999, 30.0, 59.0])), [60, 60, 120, 120])
    ramp = parse_schedule("60 > 120 @ 20:40")
    np.testing.assert_allclose(
        ramp.at(np.array([10.0, 20.0, 25.0, 40.0, 50.0])), [60, 60, 75, 120, 120]
    )
    chain = parse_schedule("60>120@30>60@45:50")
    np.testing.assert_allclose(
        chain.at(np.array([0, 30, 44, 45, 47.5, 50, 60.0])), [60, 120, 120, 120, 90, 60, 60]
    )
    assert chain.values == (60.0, 120.0, 60.0)


def test_text_round_trip_and_id_label():
    for text in ("60", "60>120@30", "60>120@20:40", "60.5>120@30>60@45:50", "1e2>50@1.5"):
        s = parse_schedule(text)
        assert parse_schedule(s.text) == s
    assert parse_schedule("60>120@30").id_label() == "060to120at30"
    assert parse_schedule("60>120@20:40").id_label() == "060to120at20-40"
    assert parse_schedule(7.5).id_label() == "007.5"


def test_per_step_array_scales_each_trial():
    schedules = [parse_schedule("60>120@0.005"), parse_schedule(80)]
    k0 = per_step(schedules, np.array([1.0, 1.1]), 1e-3, 10)
    assert k0.shape == (10, 2)
    np.testing.assert_allclose(k0[:, 0], [60] * 5 + [120] * 5)
    np.testing.assert_allclose(k0[:, 1], 88.0)


@pytest.mark.parametrize(
    "bad",
    [
        "",
        "abc",
        "60>",
        "60>120",
        "60>120@",
        "-5",
        "0",
        "60>0@3",
        "60>120@30>60@20",
        "60>120@40:30",
        "60>120@3x",
        True,
    ],
)
def test_bad_schedules_are_config_errors_naming_the_key(bad):
    with pytest.raises(ConfigError) as err:
        parse_schedule(bad, key="--k0")
    assert str(err.value).startswith("--k0: ")
