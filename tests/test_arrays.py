"""Building Arrow arrays without pyarrow.array (dsest.arrays)."""

import numpy as np
import pyarrow as pa
import pytest

from dsest.arrays import (
    as_dictionary,
    from_pylist,
    repeated,
    repeated_string,
    same_bytes_throughout,
    table_from_rows,
)
from dsest.estimators.schema import RESULTS_SCHEMA
from tests.builders import tries_to_import_pandas


def _assert_same(got: pa.Array, expected: pa.Array) -> None:
    got.validate(full=True)
    assert got.type == expected.type
    assert got.null_count == expected.null_count
    assert got.to_pylist() == expected.to_pylist()
    assert got.equals(expected)


@pytest.mark.parametrize(
    ("values", "type_"),
    [
        ([1.5, None, -0.25, 1e308, float("inf"), -float("inf"), None], pa.float64()),
        ([1, 2, 3], pa.float64()),  # ints into a float column
        ([None] * 9, pa.float64()),
        ([1, None, -(2**63), 2**63 - 1, 0], pa.int64()),
        ([None, 7] * 9, pa.int64()),  # validity over 3 bytes
        (["a", None, "", "naïve", "日本語", "🙂", None, "x" * 1000], pa.string()),
        ([None] * 17, pa.string()),
        ([""] * 5, pa.string()),
        ([], pa.float64()),
        ([], pa.int64()),
        ([], pa.string()),
    ],
)
def test_from_pylist_equals_pa_array(values, type_):
    _assert_same(from_pylist(values, type_), pa.array(values, type_))


def test_from_pylist_nan_is_a_value_not_a_null():
    got = from_pylist([float("nan"), None, 2.0], pa.float64())
    got.validate(full=True)
    assert got.null_count == 1 and got.is_null().to_pylist() == [False, True, False]
    assert np.isnan(got[0].as_py()) and got[2].as_py() == 2.0


def test_from_pylist_accepts_numpy_scalars_and_tuples():
    _assert_same(
        from_pylist((np.float64(0.5), np.int64(3), None), pa.float64()),
        pa.array([0.5, 3.0, None], pa.float64()),
    )
    _assert_same(from_pylist([np.int64(4), None], pa.int64()), pa.array([4, None], pa.int64()))


def test_from_pylist_string_offsets_count_utf8_bytes():
    got = from_pylist(["é", "😀", "ab"], pa.string())
    offsets = np.frombuffer(got.buffers()[1], np.int32, 4)
    np.testing.assert_array_equal(offsets, [0, 2, 6, 8])


@pytest.mark.parametrize(
    "type_",
    [pa.int32(), pa.float32(), pa.bool_(), pa.large_string(), pa.binary(), pa.timestamp("s")],
)
def test_from_pylist_unsupported_type(type_):
    with pytest.raises(TypeError, match="unsupported type"):
        from_pylist([1], type_)


def test_table_from_rows_missing_keys_are_null():
    schema = pa.schema(
        [
            pa.field("name", pa.string(), nullable=False),
            pa.field("k", pa.float64()),
            pa.field("n", pa.int64()),
        ]
    )
    rows = [
        {"name": "a", "k": 1.5, "n": 3},
        {"name": "é", "n": None},
        {"name": "", "k": -2.0, "extra": "ignored"},
    ]
    table = table_from_rows(rows, schema)
    table.validate(full=True)
    assert table.schema.equals(schema)
    assert table.to_pylist() == [
        {"name": "a", "k": 1.5, "n": 3},
        {"name": "é", "k": None, "n": None},
        {"name": "", "k": -2.0, "n": None},
    ]
    expected = pa.table(
        {f.name: pa.array([r.get(f.name) for r in rows], f.type) for f in schema}, schema=schema
    )
    assert table.equals(expected)


def test_table_from_rows_empty_keeps_the_schema_and_its_metadata():
    schema = RESULTS_SCHEMA.with_metadata({b"k": b"v"})
    table = table_from_rows([], schema)
    assert table.num_rows == 0
    assert table.schema.equals(schema, check_metadata=True)


def test_table_from_rows_does_not_import_pandas():
    ours = (
        "from dsest.arrays import table_from_rows\n"
        "from dsest.estimators.schema import RESULTS_SCHEMA\n"
        "table_from_rows([], RESULTS_SCHEMA)\n"
        "table_from_rows([{'trial_id': 'a', 'k_hat': 1.0, 'n': 3, 'note': None}], "
        "RESULTS_SCHEMA)\n"
    )
    control = "try:\n    import pandas\nexcept ImportError:\n    pass\n"  # the hook sees one
    assert not tries_to_import_pandas(ours)
    assert tries_to_import_pandas(control)


@pytest.mark.parametrize(
    ("value", "type_"),
    [
        ("trial-1", pa.string()),
        ("", pa.string()),
        (0.08, pa.float64()),
        (-0.0, pa.float64()),
        (7, pa.int64()),
        (None, pa.string()),
        (None, pa.float64()),
        (None, pa.int64()),
    ],
)
def test_repeated_equals_pyarrow_repeat(value, type_):
    expected = pa.repeat(pa.scalar(value, type_), 5)
    got = repeated(value, type_, 5)
    assert got.type == type_ and got.equals(expected)


def test_repeated_rejects_other_types():
    with pytest.raises(TypeError):
        repeated(True, pa.bool_(), 3)


@pytest.mark.parametrize(
    "array",
    [
        repeated_string("x-k060-d000-r00", 1000),  # a per-trial constant
        repeated_string("", 7),
        repeated_string("abc", 50).slice(3, 20),  # an offset into the buffers
        pa.chunked_array([repeated_string("ab", 3), repeated_string("ab", 4)]),
        pa.array(["ab", "ab", "ba", "ab"]),  # same lengths, other bytes
        pa.array(["a", "aa", "a"]),  # other lengths
        pa.array(["a", None, "a"]),  # nulls
        pa.array(["x"]).dictionary_encode(),  # already a dictionary
    ],
)
def test_as_dictionary_keeps_the_values(array):
    got = as_dictionary(array)
    got.validate(full=True)
    assert pa.types.is_dictionary(got.type) and got.type.value_type == pa.string()
    values = array.to_pylist()
    assert got.to_pylist() == values
    if len(set(values)) == 1 and None not in values:
        assert len(got.dictionary) == 1


@pytest.mark.parametrize(
    ("array", "expected"),
    [
        (repeated_string("x-k060-d000-r00", 1000), True),
        (repeated_string("abc", 50).slice(3, 20), True),  # an offset into the buffers
        (repeated_string("", 7), True),
        (pa.array(["ab", "ab", "ba", "ab"]), False),  # same lengths, other bytes
        (pa.array(["a", "aa", "a"]), False),  # other lengths
        (pa.array(["ab", "a", "b"]), False),  # other lengths, same total
        (pa.array(["a", None, "a"]), False),  # nulls
        (pa.array([2.5] * 9), True),
        (pa.array([2.5] * 9 + [2.5000000000000004]), False),
        (pa.array([0.0, -0.0]), False),  # equal floats, other bytes
        (pa.array([float("nan")] * 3), True),
        (pa.array(np.full(12, 7, dtype=np.int64)).slice(2, 5), True),
        (pa.array([7, 7, 8], pa.int32()), False),
        (pa.array([], pa.float64()), False),
        (pa.array([True, True]), False),  # not a fixed-width number
    ],
)
def test_same_bytes_throughout(array, expected):
    assert same_bytes_throughout(array) is expected
    if expected:  # then the values are one value to Python too (NaN: all NaN)
        values = array.to_pylist()
        assert len({repr(v) for v in values}) == 1
