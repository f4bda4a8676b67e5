"""``dsest.tomlschema``: each kind's checks and conversions, the dialect's wording, unknown
and required keys, defaults, and one table read in two files' words."""

import math

import pytest

from dsest.errors import ConfigError
from dsest.tomlschema import (
    ANYTHING,
    CHAR,
    FLAG,
    MISSING,
    NUMBER,
    TABLE,
    TEXT,
    Array,
    At,
    Choice,
    Dialect,
    Integer,
    Key,
    Number,
    Table,
)


def _fail(path: str, problem: str) -> ConfigError:
    return ConfigError(problem, key=path)


PLAIN = Dialect(_fail)


def _refused(kind, value, dialect=PLAIN) -> str:
    with pytest.raises(ConfigError) as err:
        kind.read(value, At("t.k", dialect))
    assert err.value.key == "t.k"
    return str(err.value)


@pytest.mark.parametrize(
    "kind, value, converted",
    [
        (TABLE, {"a": 1}, {"a": 1}),
        (Array(), [1], [1]),
        (TEXT, "x", "x"),
        (CHAR, ";", ";"),
        (NUMBER, 2, 2.0),
        (Number(nonzero=True), -0.5, -0.5),
        (Integer(minimum=1), 1, 1),
        (Choice(("a", "b")), "b", "b"),
        (FLAG, False, False),
        (ANYTHING, None, None),
    ],
)
def test_each_kind_converts_what_it_accepts(kind, value, converted):
    out = kind.read(value, At("k", PLAIN))
    assert out == converted and type(out) is type(converted)


@pytest.mark.parametrize(
    "kind, value, message",
    [
        (TABLE, [1], "must be a table, got [1]"),
        (Array(), {}, "must be an array, got {}"),
        (Array(nonempty=True), [], "must be an array, got []"),
        (Array(tables=True), [{}, 1], "must be an array, got [{}, 1]"),
        (TEXT, "", "must be a non-empty string, got ''"),
        (TEXT, 3, "must be a non-empty string, got 3"),
        (CHAR, ";;", "must be one character, got ';;'"),
        (NUMBER, True, "must be a number, got True"),
        (NUMBER, "1", "must be a number, got '1'"),
        (NUMBER, math.inf, "must be finite, got inf"),
        (Number(nonzero=True), 0, "must not be 0"),
        (Integer(), 1.0, "must be an integer, got 1.0"),
        (Integer(minimum=0), True, "must be an integer, got True"),
        (Integer(minimum=1), 0, "must be >= 1, got 0"),
        (Choice(("a", "b")), "c", "must be one of a, b, got 'c'"),
        (Choice(("a", "b")), 1, "must be one of a, b, got 1"),
        (FLAG, 1, "must be true or false, got 1"),
    ],
)
def test_each_kind_refuses_with_the_default_words(kind, value, message):
    assert _refused(kind, value) == f"t.k: {message}"


def test_a_dialect_words_its_problems_and_shows_values_its_way():
    dialect = Dialect(
        _fail,
        words={
            "minimum": "must be >= {minimum}{unit}, got {value}",
            "choice": "is {quoted}; expected one of {choices}",
        },
        got=lambda v: f"<{type(v).__name__}>",
        quote=lambda v: f"«{v}»",
    )
    assert _refused(NUMBER, "x", dialect) == "t.k: must be a number, got <str>"
    assert _refused(Choice(("s", "ms")), "min", dialect) == "t.k: is «min»; expected one of s, ms"
    at = At("t.k", dialect, unit=" s")
    with pytest.raises(ConfigError, match=r"must be >= 2 s, got 1$"):
        Integer(minimum=2).read(1, at)


def test_a_dialect_may_word_a_problem_of_its_own_kinds():
    dialect = Dialect(_fail, words={"list": "must be a list, got {got}"})
    assert dialect.word("list") == "must be a list, got {got}"
    assert dialect.word("bool") == "must be true or false, got {got}"
    with pytest.raises(ConfigError, match=r"^t\.k: must be a list, got 3$"):
        raise At("t.k", dialect).refuse_kind("list", 3)
    with pytest.raises(KeyError):
        PLAIN.word("list")  # a problem no dialect words


def test_a_key_names_its_path_and_may_word_its_kind_itself():
    table = Table(
        Key("n", Integer(minimum=1), required="missing: say how many"),
        Key("base", TABLE, default={}, wrong="must be a table of keys"),
        Key("seed", Integer(minimum=0), default=0),
        Key("note", TEXT),
    )
    read = table.read({"n": 3}, "[sample]", PLAIN)
    assert read == {"n": 3, "base": {}, "seed": 0}  # an absent key without a default is left out
    with pytest.raises(ConfigError, match=r"^\[sample\]\.n: missing: say how many$"):
        table.read({}, "[sample]", PLAIN)
    with pytest.raises(ConfigError, match=r"^base: must be a table of keys$"):
        table.read({"n": 1, "base": 2}, "", PLAIN)
    spaced = Dialect(_fail, separator=" ")
    with pytest.raises(ConfigError, match=r"^\[sample\] seed: must be >= 0, got -1$"):
        table.read({"n": 1, "seed": -1}, "[sample]", spaced)
    # a default is copied: a reader may change what it gets
    first = table["base"].get({}, "", PLAIN)
    first["x"] = 1
    assert table["base"].get({}, "", PLAIN) == {}
    assert table["note"].read({}, "", PLAIN) is MISSING
    with pytest.raises(KeyError):
        table["note"].get({}, "", PLAIN)


def test_unknown_keys_are_refused_in_the_order_of_the_file():
    table = Table(Key("a", NUMBER), Key("b", NUMBER))
    with pytest.raises(ConfigError) as err:
        table.read({"a": 1, "z": 2, "y": 3}, "t", PLAIN)
    assert (err.value.key, str(err.value)) == ("t.z", "t.z: unknown key (known: a, b)")
    # names read elsewhere are known too, listed after the table's own
    with pytest.raises(ConfigError, match=r"unknown key \(known: a, b, x1, f1\)"):
        table.check_known({"q": 1}, "", PLAIN, also=("x1", "f1"))
    table.check_known({"x1": {}}, "", PLAIN, also=("x1", "f1"))
    tables = Table(Key("base", TABLE), unknown="unknown table (known: {known})")
    with pytest.raises(ConfigError, match=r"^bse: unknown table \(known: base\)$"):
        tables.read({"bse": {}}, "", PLAIN)
    # reading without the known check: only the table's own keys are read
    assert table.read({"a": 1, "z": 2}, "t", PLAIN, known=False) == {"a": 1.0}


def test_tables_add_up_and_keep_their_order():
    both = Table(Key("column", TEXT)) + Table(Key("scale", NUMBER), Key("offset", NUMBER))
    assert both.names == ("column", "scale", "offset")
    assert [k.name for k in both] == list(both.names)
    with pytest.raises(ConfigError, match="unknown key .known: column, scale, offset."):
        both.read({"colunm": "x"}, "", PLAIN)


def test_one_table_in_the_words_of_a_mapping_file_and_of_a_grid_file():
    """The same key gives each file's message: the mapping's InputError names the file, the
    grid's ConfigError has key ``grid``."""
    from dsest.errors import InputError
    from dsest.ingest.mapping import CONVERSION, parse_mapping
    from dsest.jobs.sweep_grid import SAMPLE, parse_grid

    assert CONVERSION.names == ("scale", "offset") and SAMPLE.names == ("n", "seed", "ranges")
    with pytest.raises(InputError) as mapping:
        parse_mapping(
            {
                "source": [
                    {
                        "role": "expert",
                        "format": "csv",
                        "time": {"column": "t"},
                        "x1": {"column": "p", "scale": "1e-3"},
                    }
                ]
            },
            "m.toml",
        )
    assert mapping.value.one_line() == (
        "m.toml: mapping key source 'expert'.x1.scale: must be a number, got str \"'1e-3'\""
    )
    with pytest.raises(ConfigError) as grid:
        parse_grid({"sample": {"n": 0, "ranges": {"noise.force_sd": [0.0, 0.1]}}}, "g.toml")
    assert (grid.value.key, str(grid.value)) == (
        "grid",
        "grid: g.toml: [sample] n: must be an integer >= 1, got 0",
    )
