"""Simulator configuration: preset, TOML loading, overrides, validation naming the key."""

from __future__ import annotations

import math
from pathlib import Path

import pytest

from dsest.errors import ConfigError
from dsest.ingest.synth.config import SynthConfig, from_dict, load, merge, validate
from dsest.ingest.synth.preset import hman


def test_preset_is_the_paper_protocol():
    c = load()
    assert c.protocol.axes == ("x", "y")
    assert c.protocol.k0 == (60.0, 120.0)
    assert c.protocol.delays_s == (0.0, 0.08, 0.16, 0.32)
    assert c.protocol.repeats == 10
    assert (c.duration_s, c.sample_rate_hz, c.n_samples) == (60.0, 1000.0, 60000)
    assert (c.coupling.k, c.expert.kc, c.expert.amplitude_m, c.expert.omega_rad_s) == (
        200.0,
        120.0,
        0.05,
        0.518,
    )
    # the Y axis is the heavier one
    assert c.axis["y"].m1 > c.axis["x"].m1 and c.axis["y"].m2 > c.axis["x"].m2
    assert c.substeps == 1 and c.step_s == 1e-3


def test_toml_file_overrides_only_its_keys(tmp_path: Path):
    path = tmp_path / "lab.toml"
    path.write_text("""
seed = 7
duration_s = 10

[protocol]
axes = ["y"]
delays_s = [0.0, 0.32]

[axis.y]
b1 = 30.0

[noise]
force_sd = 0.0
""")
    c = load(path)
    assert c.seed == 7 and c.duration_s == 10.0 and c.protocol.axes == ("y",)
    assert c.protocol.delays_s == (0.0, 0.32) and c.protocol.k0 == (60.0, 120.0)
    assert c.axis["y"].b1 == 30.0 and c.axis["y"].b2 == hman().axis["y"].b2
    assert c.noise.force_sd == 0.0 and c.noise.k0_spread == hman().noise.k0_spread


@pytest.mark.parametrize(
    "data,key",
    [
        ({"axis": {"y": {"m1": -1.0}}}, "axis.y.m1"),
        ({"axis": {"x": {"m2": 0}}}, "axis.x.m2"),
        ({"sample_rate_hz": 0}, "sample_rate_hz"),
        ({"duration_s": -5}, "duration_s"),
        ({"protocol": {"delays_s": [0.0, 40.0]}}, "protocol.delays_s"),
        ({"protocol": {"k0": [0.0]}}, "protocol.k0"),
        ({"protocol": {"k0": [60.0, 60.0]}}, "protocol.k0"),
        ({"protocol": {"axes": ["z"]}}, "protocol.axes"),
        ({"protocol": {"repeats": 0}}, "protocol.repeats"),
        ({"coupling": {"k": -200.0}}, "coupling.k"),
        ({"axis": {"y": {"coulomb2": -0.1}}}, "axis.y.coulomb2"),
        ({"noise": {"force_sd": -1}}, "noise.force_sd"),
        ({"network": {"jitter_sd_s": -0.01}}, "network.jitter_sd_s"),
        ({"network": {"jitter_sd_s": [0.01, 0.01]}}, "network.jitter_sd_s"),
        ({"network": {"loss_rate": 1.0}}, "network.loss_rate"),
        (
            {"network": {"loss_rate": 0.9, "loss_model": "gilbert-elliott", "burst_length": 1}},
            "network.loss_rate",
        ),
        ({"network": {"jitter": "lognormal"}}, "network.jitter"),
        ({"network": {"jitter_shape": 0}}, "network.jitter_shape"),
        ({"network": {"loss_model": "bursty"}}, "network.loss_model"),
        ({"network": {"burst_length": 0.5}}, "network.burst_length"),
        ({"network": {"out_of_order": "oldest"}}, "network.out_of_order"),
        ({"network": {"packet_period_s": 0.0015}}, "network.packet_period_s"),
        ({"network": {"delay_12_s": [0.1]}}, "network.delay_12_s"),
        ({"network": {"delay_12_s": [-0.1], "delay_21_s": [0.1]}}, "network.delay_12_s"),
        ({"network": {"delay_12_s": [40.0], "delay_21_s": [40.0]}}, "network.delay_12_s"),
        ({"network": {"observers": ["echo", "mirror"]}}, "network.observers"),
        ({"network": {"observers": []}}, "network.observers"),
        ({"protocol": {"k0": ["60>0@30"]}}, "protocol.k0"),
        ({"protocol": {"k0": ["60>120@"]}}, "protocol.k0"),
        ({"solver": {"max_step_s": 0.0}}, "solver.max_step_s"),
        ({"seed": -1}, "seed"),
        ({"ideal": "yes"}, "ideal"),
        ({"protocol": {"repeats": 2.5}}, "protocol.repeats"),
        ({"expert": {"kc": "120"}}, "expert.kc"),
        ({"colour": 1}, "colour"),
        ({"axis": {"x": {"mass": 1}}}, "axis.x.mass"),
        ({"axis": {"w": {"m1": 1}}}, "axis.w"),
        ({"protocol": 3}, "protocol"),
    ],
)
def test_invalid_values_name_their_key(data, key):
    with pytest.raises(ConfigError) as info:
        validate(merge(hman(), data))
    assert info.value.key == key
    assert str(info.value).startswith(key)


def test_delay_longer_than_the_trial_says_so():
    with pytest.raises(ConfigError, match="round trip") as info:
        validate(merge(hman(), {"duration_s": 0.5, "protocol": {"delays_s": [0.32]}}))
    assert info.value.key == "protocol.delays_s"


def test_bad_file_is_a_config_error(tmp_path: Path):
    bad = tmp_path / "bad.toml"
    bad.write_text("seed = = 1\n")
    with pytest.raises(ConfigError, match="not valid TOML"):
        load(bad)
    with pytest.raises(ConfigError, match="no such file"):
        load(tmp_path / "missing.toml")


def test_to_dict_round_trips_and_is_complete():
    c = merge(hman(), {"seed": 3, "protocol": {"repeats": 2}, "axis": {"y": {"b1": 31.0}}})
    data = c.to_dict()
    assert data["seed"] == 3 and data["axis"]["y"]["b1"] == 31.0
    assert data["derived"] == {"n_samples": 60000, "substeps": 1, "step_s": 1e-3}
    assert from_dict(data) == validate(c)
    # every leaf is plain TOML-able data
    import json

    json.dumps(data)


def test_ideal_turns_off_every_noise_friction_and_spread():
    c = merge(hman(), {"ideal": True}).effective()
    assert all(a.coulomb1 == 0 and a.coulomb2 == 0 for a in c.axis.values())
    n = c.noise
    assert (n.force_sd, n.position_sd, n.encoder_resolution_m, n.k0_spread, n.friction_spread) == (
        0,
        0,
        0,
        0,
        0,
    )
    # the mechanics stay
    assert c.axis["y"].m1 == hman().axis["y"].m1 and c.axis["y"].b1 == hman().axis["y"].b1
    assert hman().effective() is not None and hman().effective().noise == hman().noise


def test_low_output_rate_uses_substeps():
    c = validate(merge(hman(), {"sample_rate_hz": 100.0}))
    assert c.substeps == 10 and math.isclose(c.step_s, 1e-3)
    c = validate(merge(hman(), {"sample_rate_hz": 300.0}))
    assert c.substeps == 4 and c.step_s <= 1e-3
    c = validate(merge(hman(), {"sample_rate_hz": 2000.0}))
    assert c.substeps == 1 and c.step_s == 5e-4


def test_a_single_value_is_accepted_as_a_list():
    c = validate(merge(hman(), {"protocol": {"k0": 90, "axes": "y"}}))
    assert c.protocol.k0 == (90.0,) and c.protocol.axes == ("y",)


def test_default_dataclass_is_not_silently_valid():
    # SynthConfig() has no plant: validating it must name what is missing
    with pytest.raises(ConfigError) as info:
        validate(SynthConfig())
    assert info.value.key == "protocol.axes"
