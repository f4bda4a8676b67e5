"""Mapping files: parsing, defaults, {axis} placeholders and every validation error."""

import pytest

from dsest.errors import InputError
from dsest.ingest.mapping import load_mapping, parse_mapping

DESIGN_EXAMPLE = """
[[source]]
role = "expert"                       # or "novice"
format = "csv"                        # csv | mcap | mat
time = { column = "time", unit = "s" }        # or unit = "ms"/"us"/"ns"
x1 = { column = "pos_x", scale = 1.0 }        # value x scale -> SI unit
f1 = { column = "force_x", scale = 1.0 }
x2_hat = { column = "remote_x" }              # optional: what the expert received

[[source]]
role = "novice"
format = "mcap"
x2 = { topic = "/novice/pose", field = "pose.position.x" }
f2 = { topic = "/novice/wrench", field = "wrench.force.x", scale = -1.0 }
time = { field = "header.stamp" }             # default: the MCAP log time
"""


def _write(tmp_path, text, name="map.toml"):
    path = tmp_path / name
    path.write_text(text)
    return path


def _error(tmp_path, text, default_format=None) -> str:
    path = _write(tmp_path, text)
    with pytest.raises(InputError) as info:
        load_mapping(path, default_format)
    message = info.value.one_line()
    assert str(path) in message
    return message


def test_design_example_parses(tmp_path):
    m = load_mapping(_write(tmp_path, DESIGN_EXAMPLE))
    assert m.names == ("expert", "novice")
    expert, novice = m.sources
    assert (expert.role, expert.format, novice.format) == ("expert", "csv", "mcap")
    assert expert.time.column == "time" and expert.time.seconds_per_unit == 1.0
    assert set(expert.channels) == {"x1", "f1", "x2_hat"}
    assert novice.channels["f2"].scale == -1.0
    assert novice.channels["x2"].field == "pose.position.x"
    assert novice.time.field == "header.stamp"
    assert m.channel_source("x2").name == "novice"
    assert m.channel_source("x1_tilde") is None


def test_defaults_format_from_the_command_and_mcap_log_time(tmp_path):
    m = load_mapping(
        _write(
            tmp_path,
            """
[[source]]
role = "expert"
x1 = { topic = "/a", field = "x" }
f1 = { topic = "/b", field = "f", offset = 0.5 }
x2_hat = { topic = "/c", field = "x" }
""",
        ),
        default_format="mcap",
    )
    src = m.sources[0]
    assert src.format == "mcap" and src.name == "expert"
    assert src.time.record == "log_time" and src.time.field is None
    assert src.channels["f1"].offset == 0.5
    assert src.channels["f1"].to_si(2.0) == 2.5


def test_axis_placeholder_is_substituted(tmp_path):
    m = load_mapping(
        _write(
            tmp_path,
            """
[[source]]
role = "expert"
format = "csv"
time = { column = "t_{axis}" }
x1 = { column = "pos_{axis}_mm", scale = 0.001 }
f1 = { column = "force_{axis}" }
[[source]]
role = "novice"
format = "mcap"
x2 = { topic = "/{axis}/joints", field = "position", joint = "axis_{axis}" }
""",
        )
    )
    expert = m.sources[0].for_axis("y")
    assert expert.channels["x1"].column == "pos_y_mm"
    assert expert.time.column == "t_y"
    novice = m.sources[1].for_axis("x")
    assert novice.channels["x2"].topic == "/x/joints"
    assert novice.channels["x2"].joint == "axis_x"
    assert m.sources[0].channels["x1"].column == "pos_{axis}_mm"  # the original is unchanged


@pytest.mark.parametrize(
    "text, key",
    [
        ("source = []\nextra = 1", "extra"),
        ('[[source]]\nrole = "expert"\nformat = "csv"\nscael = 1\n', "source 'expert'.scael"),
        (
            '[[source]]\nrole = "expert"\nformat = "csv"\ntime = { column = "t" }\n'
            'x1 = { column = "p", scael = 2 }\nf1 = { column = "f" }\nx2_hat = { column = "r" }\n',
            "source 'expert'.x1.scael",
        ),
        (
            '[[source]]\nrole = "expert"\nformat = "csv"\ntime = { column = "t", zone = "utc" }\n'
            'x1 = { column = "p" }\nf1 = { column = "f" }\nx2_hat = { column = "r" }\n',
            "source 'expert'.time.zone",
        ),
        (
            '[[source]]\nrole = "expert"\nformat = "mcap"\n'
            'x1 = { topic = "/p", field = "x", column = "c" }\n',
            "source 'expert'.x1.column",
        ),
    ],
)
def test_unknown_keys_are_named(tmp_path, text, key):
    message = _error(tmp_path, text)
    assert f"mapping key {key}: unknown key" in message


@pytest.mark.parametrize(
    "body, expect",
    [
        (
            '[[source]]\nrole = "expert"\nformat = "csv"\ntime = { column = "t" }\n'
            'x1 = { column = "p" }\nf1 = { column = "f" }\nx2 = { column = "n" }\n',
            "x2 is a novice channel; it cannot be in an expert source",
        ),
        ('[[source]]\nrole = "patient"\n', "source #1.role: is 'patient'"),
        ('[[source]]\nrole = "expert"\nformat = "xlsx"\n', "format: is 'xlsx'"),
        ('[[source]]\nrole = "expert"\n', "format: missing"),
        (
            '[[source]]\nrole = "expert"\nformat = "csv"\ntime = { column = "t", unit = "min" }\n',
            "time.unit: is 'min'",
        ),
        (
            '[[source]]\nrole = "expert"\nformat = "csv"\nx1 = { column = "p" }\n'
            'f1 = { column = "f" }\nx2_hat = { column = "r" }\n',
            "time: missing",
        ),
        (
            '[[source]]\nrole = "expert"\nformat = "csv"\ntime = { column = "t" }\n'
            'x1 = { column = "p" }\nx2_hat = { column = "r" }\n',
            "mapping key f1: missing",
        ),
        (
            '[[source]]\nrole = "expert"\nformat = "csv"\ntime = { column = "t" }\n'
            'x1 = { column = "p" }\nf1 = { column = "f" }\n',
            "mapping key x2_hat: missing",
        ),
        (
            '[[source]]\nrole = "expert"\nformat = "csv"\ntime = { column = "t" }\n'
            'x1 = { column = "p", scale = "1e-3" }\n',
            "x1.scale: must be a number",
        ),
        (
            '[[source]]\nrole = "expert"\nformat = "csv"\ntime = { column = "t" }\n'
            'x1 = { column = "p", scale = 0 }\n',
            "x1.scale: must not be 0",
        ),
        (
            '[[source]]\nrole = "expert"\nformat = "csv"\ntime = { column = "t" }\n'
            'x1 = { column = "pos_{axes}" }\n',
            "unknown placeholder {axes}",
        ),
        (
            '[[source]]\nrole = "expert"\nformat = "mcap"\nx1 = { topic = "/p" }\n',
            "x1.field: missing",
        ),
        (
            '[[source]]\nrole = "expert"\nformat = "mcap"\n'
            'time = { field = "header.stamp", record = "log_time" }\n',
            "give either field",
        ),
        (
            '[[source]]\nrole = "expert"\nformat = "mat"\nx1 = { variable = "p", index = -1 }\n',
            "x1.index: must be >= 0",
        ),
        (
            '[[source]]\nrole = "expert"\nformat = "mat"\nx1 = { variable = "p", signal = 0 }\n',
            "x1.signal: must be >= 1",
        ),
        (
            '[[source]]\nrole = "expert"\nformat = "csv"\ndelimiter = ";;"\n',
            "delimiter: must be one",
        ),
        ('[[source]]\nname = "axis"\nrole = "expert"\nformat = "csv"\n', "'axis' is reserved"),
        ('[[source]]\nrole = "expert"\nformat = "csv"\n', "maps no channel"),
        ("source = 3\n", "must be an array of tables"),
        ("# nothing\n", "source: missing"),
    ],
)
def test_invalid_mappings_name_the_key(tmp_path, body, expect):
    assert expect in _error(tmp_path, body)


def test_a_channel_mapped_twice_and_duplicate_names(tmp_path):
    two = (
        '[[source]]\nrole = "expert"\nformat = "csv"\ntime = { column = "t" }\n'
        'x1 = { column = "p" }\nf1 = { column = "f" }\nx2_hat = { column = "r" }\n'
        '[[source]]\nname = "forces"\nrole = "expert"\nformat = "csv"\n'
        'time = { column = "t" }\nf1 = { column = "f" }\n'
    )
    assert "channel f1 is already mapped in source 'expert'" in _error(tmp_path, two)
    same = two.replace('name = "forces"\n', "").replace('f1 = { column = "f" }\n', "", 1)
    assert "two sources share this name" in _error(tmp_path, same)


def test_not_toml_and_missing_file(tmp_path):
    assert "not valid TOML" in _error(tmp_path, "[[source]\nrole = 1")
    with pytest.raises(InputError, match="no such mapping file"):
        load_mapping(tmp_path / "absent.toml")


def test_parse_mapping_takes_a_document():
    m = parse_mapping(
        {
            "source": [
                {
                    "role": "expert",
                    "format": "mat",
                    "time": {"variable": "log.t", "unit": "ms"},
                    "x1": {"variable": "log.pos", "index": 1},
                    "f1": {"variable": "scope", "signal": "F"},
                    "x2_hat": {"variable": "ts"},
                }
            ]
        },
        "inline",
    )
    src = m.sources[0]
    assert src.time.variable == "log.t" and src.time.seconds_per_unit == 1e-3
    assert src.channels["x1"].index == 1 and src.channels["f1"].signal == "F"


def test_a_given_scale_is_what_lets_an_integer_channel_be_read(tmp_path):
    m = load_mapping(_write(tmp_path, DESIGN_EXAMPLE))
    expert, novice = m.sources
    assert expert.channels["x1"].scaled and expert.channels["x1"].integer_problem() is None
    assert novice.channels["f2"].scaled
    # No scale: integers are refused, with the key and what to add.
    problem = expert.channels["x2_hat"].integer_problem()
    assert problem.startswith(
        "mapping key source 'expert'.x2_hat: column 'remote_x' holds integers"
    )
    assert "not float metres" in problem and "add scale = ... to source 'expert'.x2_hat" in problem
    assert "topic '/novice/pose' field 'pose.position.x'" in novice.channels["x2"].integer_problem()
    forces = parse_mapping(
        {
            "source": [
                {
                    "role": "expert",
                    "format": "mat",
                    "x1": {"variable": "x", "scale": 1e-3},
                    "f1": {"variable": "adc"},
                    "x2_hat": {"variable": "r", "scale": 1e-3},
                    "x2_hat_sent": {"variable": "sent"},
                }
            ]
        },
        "m.toml",
    )
    channels = forces.sources[0].channels
    assert "variable 'adc' holds integers (ADC counts or millinewtons" in (
        channels["f1"].integer_problem()
    )
    assert "not float newtons" in channels["f1"].integer_problem()
    assert channels["x2_hat_sent"].integer_problem() is None  # a time: its unit converts it
