"""The results and tracks schemas: every column has a unit entry where numeric, and a meaning."""

import pyarrow as pa

from dsest.estimators import schema, tracks_schema
from dsest.estimators.methods import FLAGS, METHODS, OFFSETS


def test_every_results_column_has_a_meaning_and_numeric_ones_a_unit():
    assert set(schema.MEANINGS) == set(schema.ALL_RESULTS_SCHEMA.names)
    for field in schema.ALL_RESULTS_SCHEMA:
        if pa.types.is_floating(field.type):
            assert field.name in schema.UNITS, field.name
    assert set(tracks_schema.MEANINGS) == set(tracks_schema.ALL_TRACKS_SCHEMA.names)
    for field in tracks_schema.ALL_TRACKS_SCHEMA:
        if pa.types.is_floating(field.type):
            assert field.name in tracks_schema.UNITS, field.name


def test_the_names_are_defined_once_and_re_exported():
    assert schema.METHODS is METHODS and schema.OFFSETS is OFFSETS and schema.FLAGS is FLAGS
    for flag in FLAGS:
        assert flag in schema.MEANINGS["flags"]


def test_the_stiffness_only_results_have_no_damping_column():
    assert schema.results_schema("k") is schema.RESULTS_SCHEMA
    assert schema.results_schema("kb") is schema.RESULTS_SCHEMA_KB
    assert not set(schema.DAMPING_COLUMNS) & set(schema.RESULT_NAMES)
    assert [n for n in schema.RESULT_NAMES_KB if n not in schema.DAMPING_COLUMNS] == list(
        schema.RESULT_NAMES
    )
    assert all(schema.UNITS[c] == "N·s/m" for c in schema.DAMPING_COLUMNS)


def test_conditions_come_after_the_key_columns():
    fields = [pa.field("speed", pa.int64()), pa.field("env", pa.string())]
    got = schema.with_conditions(schema.RESULTS_SCHEMA_KB, fields)
    keys = list(schema.KEY_COLUMNS)
    assert got.names[: len(keys) + 2] == [*keys, "speed", "env"]
    assert [n for n in got.names if n not in ("speed", "env")] == list(schema.RESULT_NAMES_KB)
    assert got.field("speed").type == pa.int64()
    assert schema.with_conditions(schema.RESULTS_SCHEMA, []) is schema.RESULTS_SCHEMA
