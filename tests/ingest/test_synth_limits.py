"""The simulator refuses physics it cannot render (issue 22): a schedule change outside the
trial, an amplitude beyond any workspace, a frequency above Nyquist or beyond the step, an
encoder coarser than the motion, jitter larger than the trial, and the same kind of limit
on the network and limb keys. Each is a ConfigError naming the key, the value and the
limit (exit 2), raised by the config validation every entry point goes through."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import pytest
from click.testing import CliRunner

import dsest
from dsest.cli.main import cli
from dsest.errors import ConfigError
from dsest.ingest.synth.config import merge, validate
from dsest.ingest.synth.preset import hman, with_protocol

#: A 5 s trial: short, so that the trial-length limits are easy to cross.
SHORT = {"duration_s": 5.0}
LIMB = {
    "novice": {"model": "limb"},
    "protocol": {"axes": ["x"], "limbs": ["spastic"]},
    "duration_s": 5.0,
}
GILBERT = {"loss_model": "gilbert-elliott", "loss_rate": [0.1]}


def _with(*tables: dict[str, Any]) -> dict[str, Any]:
    """The tables merged key by key (a later table's section extends an earlier one's)."""
    out: dict[str, Any] = {}
    for table in tables:
        for key, value in table.items():
            if isinstance(value, dict) and isinstance(out.get(key), dict):
                out[key] = {**out[key], **value}
            else:
                out[key] = value
    return out


@pytest.mark.parametrize(
    "data,key,says",
    [
        # a step or schedule outside the trial
        (
            _with(SHORT, {"protocol": {"k0": ["60>120@99"]}}),
            "protocol.k0",
            "last sample at 4.999 s",
        ),
        (_with(SHORT, {"protocol": {"k0": ["60>120@5"]}}), "protocol.k0", "outside the 5 s trial"),
        (_with(SHORT, {"protocol": {"k0": ["60>120@4.9995"]}}), "protocol.k0", "4.999 s"),
        (_with(SHORT, {"protocol": {"k0": ["60>120@0"]}}), "protocol.k0", "after 0 s"),
        (_with(SHORT, {"protocol": {"k0": ["60>120@2:9"]}}), "protocol.k0", "end by 5 s"),
        (_with(SHORT, {"protocol": {"k0": ["60>120@6:9"]}}), "protocol.k0", "does not fit"),
        (_with(SHORT, {"protocol": {"k0": [60.0, "60>120@1>60@7"]}}), "protocol.k0", "step at 7 s"),
        (_with(LIMB, {"limb": {"spastic": {"tone": "1>2@9"}}}), "limb.spastic.tone", "tone step"),
        # an amplitude beyond any workspace
        ({"expert": {"amplitude_m": 1e300}}, "expert.amplitude_m", "<= 1 m"),
        ({"expert": {"amplitude_m": 1.5}}, "expert.amplitude_m", "<= 1 m"),
        ({"noise": {"position_sd": 1e300}}, "noise.position_sd", "< 1 m"),
        # a frequency above Nyquist, or one the step cannot resolve
        ({"expert": {"omega_rad_s": 1e6}}, "expert.omega_rad_s", "Nyquist"),
        ({"expert": {"omega_rad_s": 3141.5926535897934}}, "expert.omega_rad_s", "3142 rad/s"),
        (
            {"sample_rate_hz": 100.0, "expert": {"omega_rad_s": 400.0}},
            "expert.omega_rad_s",
            "314.2 rad/s",
        ),
        ({"expert": {"omega_rad_s": 1000.0}}, "expert.omega_rad_s", "up to 500 rad/s"),
        (
            {"expert": {"profile": ["ramps"], "ramp_speeds_m_s": [0.1, 1e9]}},
            "expert.ramp_speeds_m_s",
            "Nyquist",
        ),
        (
            {"expert": {"profile": ["ramps"], "ramp_speeds_m_s": [10.0]}},
            "expert.ramp_speeds_m_s",
            "up to 500 rad/s",
        ),
        (
            {"expert": {"profile": ["human"], "reach_duration_s": [1e-9, 1e-9]}},
            "expert.reach_duration_s",
            "Nyquist",
        ),
        (
            {"expert": {"profile": ["human"], "reach_duration_s": [0.005, 1.0]}},
            "expert.reach_duration_s",
            "internal step",
        ),
        (
            _with(LIMB, {"limb": {"spastic": {"tremor_frequency_hz": 200.0}}}),
            "limb.spastic.tremor_frequency_hz",
            "up to 500 rad/s",
        ),
        # a reference that never moves within the trial
        (
            _with(SHORT, {"expert": {"profile": ["ramps"], "ramp_hold_s": 10.0}}),
            "expert.ramp_hold_s",
            "shorter than the 5 s trial",
        ),
        (
            _with(
                SHORT, {"expert": {"profile": ["sine", "human"], "reach_pause_s": [100.0, 200.0]}}
            ),
            "expert.reach_pause_s",
            "shorter than the 5 s trial",
        ),
        # an encoder resolution coarser than the motion
        (
            {"noise": {"encoder_resolution_m": 1e9}},
            "noise.encoder_resolution_m",
            "< expert.amplitude_m = 0.05 m",
        ),
        ({"noise": {"encoder_resolution_m": 0.05}}, "noise.encoder_resolution_m", "0.05"),
        # jitter (and other network times) larger than the trial
        (
            _with(SHORT, {"protocol": {"delays_s": [0.08]}, "network": {"jitter_sd_s": [100.0]}}),
            "network.jitter_sd_s",
            "200.16 s",
        ),
        (
            _with(
                SHORT,
                {"network": {"delay_12_s": [0.1], "delay_21_s": [0.3], "jitter_sd_s": [0.0, 2.4]}},
            ),
            "network.jitter_sd_s",
            "5.2 s",
        ),
        (
            _with(SHORT, {"network": {"packet_period_s": 100.0}}),
            "network.packet_period_s",
            "shorter than the 5 s trial",
        ),
        (_with(SHORT, {"network": {"packet_period_s": 5.0}}), "network.packet_period_s", "5 s"),
        (
            _with(SHORT, {"network": {**GILBERT, "burst_length": 1e300}}),
            "network.burst_length",
            "5000 packets",
        ),
        (
            _with(SHORT, {"network": {**GILBERT, "packet_period_s": 0.01, "burst_length": 500.0}}),
            "network.burst_length",
            "500 packets",
        ),
        # limb parameters: a reflex later than the trial never acts
        (
            _with(LIMB, {"limb": {"spastic": {"reflex_delay_s": 1e5}}}),
            "limb.spastic.reflex_delay_s",
            "shorter than the 5 s trial",
        ),
    ],
)
def test_physics_the_simulator_cannot_render_is_refused_naming_key_value_and_limit(data, key, says):
    with pytest.raises(ConfigError) as info:
        validate(merge(hman(), data))
    assert info.value.key == key
    assert str(info.value).startswith(f"{key}: ")
    assert says in str(info.value)


@pytest.mark.parametrize(
    "data",
    [
        _with(SHORT, {"protocol": {"k0": ["60>120@4.999"]}}),  # a step on the last sample
        _with(SHORT, {"protocol": {"k0": ["60>120@0:5"]}}),  # a ramp over the whole trial
        _with(SHORT, {"protocol": {"k0": ["60>120@1>60@2:5"]}}),
        {"expert": {"amplitude_m": 1.0}},
        {"expert": {"omega_rad_s": 500.0}},  # step × ω = 0.5, the scheme's limit
        {"noise": {"encoder_resolution_m": 0.049, "position_sd": 0.01}},
        _with(SHORT, {"protocol": {"delays_s": [0.08]}, "network": {"jitter_sd_s": [2.4]}}),
        _with(SHORT, {"network": {"packet_period_s": 1.0}}),
        _with(SHORT, {"network": {**GILBERT, "burst_length": 4999.0}}),
        _with(LIMB, {"limb": {"spastic": {"tone": "1>2@1:5", "reflex_delay_s": 4.0}}}),
        # a value the protocol does not use is not judged against this trial
        {"expert": {"profile": ["ramps"], "omega_rad_s": 1e6}},
        {"expert": {"ramp_speeds_m_s": [1e9], "reach_duration_s": [1e-9, 1e-9]}},
        _with(SHORT, {"limb": {"spastic": {"reflex_delay_s": 1e5, "tone": "1>2@9"}}}),
        _with(SHORT, {"network": {"burst_length": 1e300}}),  # independent losses: no bursts
    ],
)
def test_values_within_the_limits_or_unused_are_accepted(data):
    validate(merge(hman(), data))


@pytest.mark.parametrize("name", ["paper", "network", "limb"])
def test_the_protocol_presets_stay_within_the_limits(name):
    # The network protocol's 10 and 30 ms of jitter on the 0 ms delay are by design.
    c = validate(with_protocol(hman(), name))
    validate(merge(c, {"duration_s": 2.0, "sample_rate_hz": 100.0}))


#: The issue's five cases on the command line (tiny trials; each refused before simulating).
CASES = [
    (["--k0", "60>120@99"], "protocol.k0", "4.999 s"),
    (["--set", "expert.amplitude_m=1e300"], "expert.amplitude_m", "<= 1 m"),
    (["--set", "expert.omega_rad_s=1e6"], "expert.omega_rad_s", "Nyquist"),
    (["--set", "noise.encoder_resolution_m=1e9"], "noise.encoder_resolution_m", "0.05 m"),
    (
        ["--delays", "0.08", "--set", "network.jitter_sd_s=[100.0]"],
        "network.jitter_sd_s",
        "200.16 s",
    ),
]
TINY = ["--axes", "x", "--k0", "60", "--delays", "0", "--repeats", "2", "--duration", "5"]


@pytest.mark.parametrize("args,key,says", CASES)
def test_ingest_synth_exits_2_before_simulating_and_keeps_a_good_file(
    tmp_path: Path, args, key, says
):
    out = tmp_path / "trials.parquet"
    out.write_bytes(b"an earlier good file")
    result = CliRunner().invoke(cli, ["ingest", "synth", *TINY, *args, "-q", "-o", str(out)])
    assert result.exit_code == 2, result.output
    assert key in result.output and says in result.output
    assert "Traceback" not in result.output
    assert out.read_bytes() == b"an earlier good file"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["trials.parquet"]


@pytest.mark.parametrize("args,key,says", CASES[:3])
def test_dsest_run_exits_2_and_writes_nothing(tmp_path: Path, args, key, says):
    out = tmp_path / "rep"
    result = CliRunner().invoke(cli, ["run", *TINY, *args, "-q", "-o", str(out)])
    assert result.exit_code == 2, result.output
    assert key in result.output and says in result.output
    assert not out.exists()


def test_a_sweep_grid_value_beyond_the_limits_exits_2_naming_the_key(tmp_path: Path):
    grid = tmp_path / "grid.toml"
    grid.write_text("""
[base]
duration_s = 5.0
sample_rate_hz = 100.0
[base.protocol]
axes = ["x"]
k0 = ["60>120@4"]
delays_s = [0.0]
repeats = 1
[grid]
"expert.omega_rad_s" = [0.518, 1e6]
""")
    out = tmp_path / "sweep"
    result = CliRunner().invoke(cli, ["sweep", str(grid), "-q", "-o", str(out)])
    assert result.exit_code == 2, result.output
    assert "expert.omega_rad_s" in result.output and "Nyquist" in result.output
    assert not out.exists()
    # a swept duration that leaves the base's step outside the trial
    grid.write_text(
        grid.read_text().replace('"expert.omega_rad_s" = [0.518, 1e6]', "duration_s = [5.0, 3.0]")
    )
    result = CliRunner().invoke(cli, ["sweep", str(grid), "-q", "-o", str(out)])
    assert result.exit_code == 2, result.output
    assert "protocol.k0" in result.output and "outside the 3 s trial" in result.output
    assert not out.exists()


def test_the_python_api_raises_the_config_error(tmp_path: Path):
    small = {
        "protocol": {"axes": ["x"], "k0": ["60>120@99"], "delays_s": [0.0], "repeats": 1},
        "duration_s": 5.0,
    }
    with pytest.raises(ConfigError) as info:
        dsest.simulate(small)
    assert info.value.key == "protocol.k0"
    constant = {**small["protocol"], "k0": [60.0]}
    with pytest.raises(ConfigError) as info:
        dsest.simulate(protocol=constant, duration_s=5.0, expert={"amplitude_m": 1e300})
    assert info.value.key == "expert.amplitude_m"
    with pytest.raises(ConfigError) as info:
        dsest.simulate(protocol=constant, duration_s=5.0, noise={"encoder_resolution_m": 1e9})
    assert info.value.key == "noise.encoder_resolution_m"
    out = tmp_path / "sweep"
    with pytest.raises(ConfigError, match="expert.amplitude_m"):
        dsest.sweep(
            {
                "base": {**small, "protocol": constant},
                "grid": {"expert": {"amplitude_m": [0.05, 1e300]}},
            },
            out_dir=out,
        )
    assert not out.exists()
