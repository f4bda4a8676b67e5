"""The limb and profile configuration keys: defaults, tables, and every bad value named (exit 2)."""

from __future__ import annotations

from pathlib import Path

import pytest
from click.testing import CliRunner

from dsest.cli.main import cli
from dsest.errors import ConfigError
from dsest.ingest.synth.config import LimbConfig, from_dict, merge, validate
from dsest.ingest.synth.preset import NON_SPASTIC, SPASTIC, hman, with_protocol

LIMB = {"novice": {"model": "limb"}}


def test_defaults_keep_the_robot_novice_and_the_sine():
    c = validate(hman())
    assert c.novice.model == "robot" and not c.limb_model
    assert c.expert.profile == ("sine",)
    # the built-in limbs differ only in their reflex
    assert set(c.limb) == {"non-spastic", "spastic"}
    assert NON_SPASTIC.reflex_gain == 0 and SPASTIC.reflex_gain > 0
    assert {k: v for k, v in vars(NON_SPASTIC).items() if not k.startswith("reflex")} == {
        k: v for k, v in vars(SPASTIC).items() if not k.startswith("reflex")
    }
    assert LimbConfig() == NON_SPASTIC


def test_a_new_limb_starts_from_the_non_spastic_one_and_round_trips():
    c = validate(
        merge(
            hman(),
            {
                **LIMB,
                "limb": {"mine": {"k": 350.0, "tone": "1>1.5@20:30"}},
                "protocol": {"limbs": ["mine", "spastic"]},
                "expert": {"profile": ["ramps", "human"]},
            },
        )
    )
    assert c.limb["mine"].k == 350.0 and c.limb["mine"].b == NON_SPASTIC.b
    assert c.limb["mine"].tone == "1>1.5@20:30"
    assert from_dict(c.to_dict()) == c


def test_the_limb_protocol_preset():
    c = validate(with_protocol(hman(), "limb"))
    assert c.limb_model and c.protocol.limbs == ("non-spastic", "spastic")
    assert c.protocol.delays_s == (0.0, 0.08, 0.16) and c.protocol.repeats == 10
    assert c.expert.profile == ("sine", "ramps", "human")


@pytest.mark.parametrize(
    "data,key",
    [
        ({"novice": {"model": "human"}}, "novice.model"),
        ({**LIMB, "protocol": {"limbs": ["elbow"]}}, "protocol.limbs"),
        ({**LIMB, "protocol": {"limbs": []}}, "protocol.limbs"),
        ({**LIMB, "protocol": {"limbs": ["spastic", "spastic"]}}, "protocol.limbs"),
        ({**LIMB, "protocol": {"k0": [90.0]}}, "protocol.k0"),
        ({"limb": {"k": 300.0}}, "limb.k"),
        ({"limb": 3}, "limb"),
        ({"limb": {"spastic": {"colour": 1}}}, "limb.spastic.colour"),
        ({"limb": {"spastic": {"k": 0.0}}}, "limb.spastic.k"),
        ({"limb": {"spastic": {"b": -1.0}}}, "limb.spastic.b"),
        ({"limb": {"spastic": {"m": -0.5}}}, "limb.spastic.m"),
        ({"limb": {"spastic": {"stiffening": -10.0}}}, "limb.spastic.stiffening"),
        ({"limb": {"spastic": {"reflex_gain": -1.0}}}, "limb.spastic.reflex_gain"),
        (
            {"limb": {"spastic": {"reflex_threshold_m_s": -0.1}}},
            "limb.spastic.reflex_threshold_m_s",
        ),
        ({"limb": {"spastic": {"reflex_delay_s": 0.0}}}, "limb.spastic.reflex_delay_s"),
        ({"limb": {"spastic": {"reflex_delay_s": 0.0005}}}, "limb.spastic.reflex_delay_s"),
        ({"limb": {"spastic": {"reflex_delay_s": "fast"}}}, "limb.spastic.reflex_delay_s"),
        ({"limb": {"spastic": {"tone": -1.0}}}, "limb.spastic.tone"),
        ({"limb": {"spastic": {"tone": "1>0@3"}}}, "limb.spastic.tone"),
        ({"limb": {"spastic": {"tone": "high"}}}, "limb.spastic.tone"),
        ({"limb": {"spastic": {"tremor_amplitude_n": -0.1}}}, "limb.spastic.tremor_amplitude_n"),
        ({"limb": {"spastic": {"tremor_frequency_hz": 0.0}}}, "limb.spastic.tremor_frequency_hz"),
        ({"limb": {"spastic": {"tremor_frequency_hz": 600.0}}}, "limb.spastic.tremor_frequency_hz"),
        ({"expert": {"profile": ["wave"]}}, "expert.profile"),
        ({"expert": {"profile": []}}, "expert.profile"),
        ({"expert": {"profile": ["ramps", "ramps"]}}, "expert.profile"),
        ({"expert": {"ramp_speeds_m_s": [0.1, -0.2]}}, "expert.ramp_speeds_m_s"),
        ({"expert": {"ramp_speeds_m_s": []}}, "expert.ramp_speeds_m_s"),
        ({"expert": {"ramp_hold_s": -1.0}}, "expert.ramp_hold_s"),
        ({"expert": {"reach_duration_s": [0.5]}}, "expert.reach_duration_s"),
        ({"expert": {"reach_duration_s": [0.0, 1.0]}}, "expert.reach_duration_s"),
        ({"expert": {"reach_duration_s": [1.5, 1.0]}}, "expert.reach_duration_s"),
        ({"expert": {"reach_pause_s": [-0.1, 1.0]}}, "expert.reach_pause_s"),
        ({"expert": {"reach_min_fraction": 0.0}}, "expert.reach_min_fraction"),
        ({"expert": {"reach_min_fraction": 1.5}}, "expert.reach_min_fraction"),
        ({"noise": {"b_spread": -0.1}}, "noise.b_spread"),
    ],
)
def test_invalid_values_name_their_key(data, key):
    with pytest.raises(ConfigError) as info:
        validate(merge(hman(), data))
    assert info.value.key == key
    assert str(info.value).startswith(key)


@pytest.mark.parametrize(
    "args,key",
    [
        (["--set", "limb.spastic.reflex_delay_s=0"], "limb.spastic.reflex_delay_s"),
        (["--set", "expert.profile='jog'"], "expert.profile"),
        (["--protocol", "limb", "--k0", "60"], "protocol.k0"),
        (["--set", "novice.model='arm'"], "novice.model"),
    ],
)
def test_command_line_exits_2_naming_the_key(tmp_path: Path, args, key):
    out = tmp_path / "t.parquet"
    result = CliRunner().invoke(cli, ["ingest", "synth", *args, "-o", str(out)])
    assert result.exit_code == 2, result.output
    assert key in result.output and "Traceback" not in result.output
    assert not out.exists()


def test_limb_protocol_on_the_command_line(tmp_path: Path):
    out = tmp_path / "limb.parquet"
    result = CliRunner().invoke(
        cli,
        [
            "ingest",
            "synth",
            "--protocol",
            "limb",
            "--repeats",
            "1",
            "--duration",
            "2",
            "-q",
            "-o",
            str(out),
        ],
    )
    assert result.exit_code == 0, result.output
    import pyarrow.parquet as pq

    table = pq.read_table(out, columns=["trial_id", "k0_nominal", "b_true"])
    ids = sorted(set(table.column("trial_id").to_pylist()))
    assert len(ids) == 2 * 3 * 3 and "x-spastic-ramps-d080-r00" in ids
    assert table.column("b_true").null_count == 0
