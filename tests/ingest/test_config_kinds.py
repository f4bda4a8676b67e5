"""The simulator configuration's keys: one per dataclass field, read by the kind of its type."""

from dataclasses import fields

import pytest

from dsest.errors import ConfigError
from dsest.ingest.synth.config_kinds import DIALECT, REAL, STRING, WHOLE, ListOf, Schedule, kind_of
from dsest.ingest.synth.config_toml import table
from dsest.ingest.synth.config_types import SECTIONS, AxisConfig, LimbConfig
from dsest.tomlschema import FLAG, At


@pytest.mark.parametrize("cls", [*SECTIONS.values(), AxisConfig, LimbConfig])
def test_every_field_is_a_key_listed_by_name(cls):
    assert table(cls).names == tuple(sorted(f.name for f in fields(cls)))


def test_the_kind_of_a_field_follows_its_type():
    assert kind_of(bool) is FLAG and kind_of(int) is WHOLE
    assert kind_of(float) is REAL and kind_of(str) is STRING
    assert kind_of(tuple[float, ...]) == ListOf(REAL)
    assert table(LimbConfig)["tone"].kind == Schedule("tone factor", "")
    assert table(SECTIONS["protocol"])["k0"].kind == ListOf(Schedule("stiffness", "N/m"))


@pytest.mark.parametrize(
    "kind, value, read",
    [
        (REAL, 2, 2.0),
        (WHOLE, 3.0, 3),
        (STRING, "", ""),
        (ListOf(REAL), 1, (1.0,)),
        (ListOf(STRING), ["a", "b"], ("a", "b")),
        (Schedule(), "60>120@30", "60>120@30"),
        (Schedule(), 60, 60.0),
    ],
)
def test_each_kind_reads_what_the_file_may_hold(kind, value, read):
    out = kind.read(value, At("k", DIALECT))
    assert out == read and type(out) is type(read)


@pytest.mark.parametrize(
    "kind, value, message",
    [
        (REAL, True, "must be a number, got True"),
        (WHOLE, 1.5, "must be an integer, got 1.5"),
        (STRING, 1, "must be a string, got 1"),
        (ListOf(REAL), True, "must be a list, got True"),
        (ListOf(REAL), ["a"], "must be a number, got 'a'"),
    ],
)
def test_each_kind_refuses_naming_the_key(kind, value, message):
    with pytest.raises(ConfigError) as err:
        kind.read(value, At("protocol.k", DIALECT))
    assert err.value.key == "protocol.k" and message in str(err.value)
