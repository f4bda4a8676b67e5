"""The expert's movement profiles (sine, ramps, human) and what the simulator makes of them."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from dsest.ingest.synth.config import merge, validate
from dsest.ingest.synth.preset import hman
from dsest.ingest.synth.profiles import Sine, ramps, reaches
from dsest.ingest.synth.protocol import profile_stream, trial_specs
from dsest.ingest.synth.simulator import reference_shape, simulate_trials


def test_ramps_run_at_each_speed_slow_to_fast_and_hold():
    speeds, amplitude, hold = (0.02, 0.05, 0.2), 0.05, 0.5
    shape = ramps(speeds, amplitude, hold)
    period = sum(4 * amplitude / v + 4 * hold for v in speeds)
    assert shape.period_s == pytest.approx(period)
    t = np.arange(0.0, period, 1e-3)
    r = amplitude * shape.at(t)
    v = np.gradient(r, t)
    moving = np.abs(v) > 1e-6
    # each speed block: its ramps go at exactly that speed (m/s), in the given order
    start = 0.0
    for speed in speeds:
        block = (t >= start) & (t < start + 4 * amplitude / speed + 4 * hold)
        inner = block & moving & (np.abs(r) < 0.9 * amplitude) & (np.abs(r) > 0.1 * amplitude)
        np.testing.assert_allclose(np.abs(v[inner]), speed, rtol=1e-6)
        assert r[block].max() == pytest.approx(amplitude) and r[block].min() == pytest.approx(
            -amplitude
        )
        start += 4 * amplitude / speed + 4 * hold
    # the holds: 4 per speed of hold_s each (at rest, +A, rest, -A)
    assert (~moving).sum() * 1e-3 == pytest.approx(4 * hold * len(speeds), abs=0.02)
    # periodic and continuous
    np.testing.assert_allclose(shape.at(t + period), shape.at(t), atol=1e-12)


def test_reaches_are_minimum_jerk_with_drawn_targets_and_timing():
    rng = np.random.default_rng(5)
    shape = reaches(rng, 30.0, (0.6, 1.4), (0.1, 0.8), 0.4)
    assert shape.start_s[-1] + shape.duration_s[-1] >= 30.0
    assert np.all((shape.duration_s >= 0.6) & (shape.duration_s <= 1.4))
    pauses = shape.start_s - np.concatenate([[0.0], (shape.start_s + shape.duration_s)[:-1]])
    assert np.all((pauses >= 0.1) & (pauses <= 0.8))
    # targets alternate through rest, |target| in [0.4, 1]
    assert np.all(np.sign(shape.target[1:]) == -np.sign(shape.target[:-1]))
    assert np.all((np.abs(shape.target) >= 0.4) & (np.abs(shape.target) <= 1.0))
    np.testing.assert_array_equal(shape.origin[1:], shape.target[:-1])
    # one reach against the closed form: peak speed 1.875 Δ/T at mid-reach, rest at both ends
    i = 3
    t0, length = shape.start_s[i], shape.duration_s[i]
    delta = shape.target[i] - shape.origin[i]
    t = np.linspace(t0, t0 + length, 20001)
    x = shape.at(t)
    v = np.gradient(x, t)
    assert x[0] == pytest.approx(shape.origin[i]) and x[-1] == pytest.approx(shape.target[i])
    assert np.abs(v).max() == pytest.approx(1.875 * abs(delta) / length, rel=1e-5)
    assert abs(t[np.argmax(np.abs(v))] - (t0 + length / 2)) < 1e-3
    assert abs(v[0]) < 1e-6 * abs(delta) / length * 1e3 and abs(v[-1]) < 1e-3
    # jerk-optimal: the acceleration vanishes at both ends as well (5th-order polynomial)
    a = np.gradient(v, t)
    assert abs(a[5]) < 0.01 * np.abs(a).max()


def test_sine_shape_is_the_papers_reference():
    t = np.linspace(0, 60, 1001)
    np.testing.assert_array_equal(Sine(0.518).at(t), np.sin(0.518 * t))


def test_repeats_reach_differently_and_reproducibly():
    c = validate(
        merge(
            hman(),
            {
                "expert": {"profile": "human"},
                "protocol": {"axes": ["x"], "k0": [60.0], "delays_s": [0.0], "repeats": 3},
                "duration_s": 10.0,
            },
        )
    )
    specs = trial_specs(c)
    assert [s.trial_id for s in specs] == [
        "x-k060-human-d000-r00",
        "x-k060-human-d000-r01",
        "x-k060-human-d000-r02",
    ]
    first = [reference_shape(c, s).target for s in specs]
    again = [reference_shape(c, s).target for s in specs]
    assert all(np.array_equal(a, b) for a, b in zip(first, again, strict=True))
    assert not np.allclose(first[0][:3], first[1][:3])
    # the profile's stream is its own: the trial's plant stream is not consumed by it
    assert profile_stream(0, specs[0]).random() != profile_stream(0, specs[1]).random()


def _ideal(profile: str, **over) -> object:
    data = {
        "ideal": True,
        "duration_s": 8.0,
        "expert": {"profile": profile},
        "protocol": {"axes": ["x"], "k0": [60.0], "delays_s": [0.08], "repeats": 1},
    }
    data.update(over)
    return validate(merge(hman(), data))


@pytest.mark.parametrize("profile", ["ramps", "human"])
def test_the_expert_force_follows_the_profile(profile):
    c = _ideal(profile, duration_s=26.0)  # the ramps' whole series of speeds
    (sim,) = simulate_trials(c, trial_specs(c))
    s = sim.signals
    shape = reference_shape(c, sim.spec)
    np.testing.assert_allclose(
        s["f1"], 120.0 * (0.05 * shape.at(s["t"]) - s["x1"]), rtol=0, atol=1e-12
    )
    # the novice follows: it moves, and faster than the paper's sine makes it move
    sine = _ideal("sine", duration_s=26.0)
    (slow,) = simulate_trials(sine, trial_specs(sine))
    speed = np.abs(np.diff(s["x2"])).max()
    assert speed > 2 * np.abs(np.diff(slow.signals["x2"])).max()


def test_a_sine_trial_is_the_same_stepped_with_other_profiles():
    # the plant reads the reference per step for mixed batches; sine columns bit for bit
    mixed = _ideal("sine")
    mixed = dataclasses.replace(
        mixed, expert=dataclasses.replace(mixed.expert, profile=("sine", "ramps", "human"))
    )
    alone = _ideal("sine")
    sims = {s.spec.trial_id: s for s in simulate_trials(mixed, trial_specs(mixed))}
    (solo,) = simulate_trials(alone, trial_specs(alone))
    together = sims["x-k060-sine-d080-r00"]
    for name in ("x1", "x2", "f1", "f2", "x2_hat", "x1_tilde"):
        np.testing.assert_array_equal(together.signals[name], solo.signals[name])
    assert len(sims) == 3


def test_profiles_are_checked_for_stability_like_the_sine():
    # an unstable plant is refused before stepping whatever the expert does
    from dsest.errors import InputError

    c = _ideal(
        "ramps",
        axis={"x": {"b1": 2.0, "b2": 2.0}},
        protocol={"axes": ["x"], "k0": [60.0], "delays_s": [0.32], "repeats": 1},
    )
    with pytest.raises(InputError, match="diverges on axis x"):
        list(simulate_trials(c, trial_specs(c)))
