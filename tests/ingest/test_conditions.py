"""The conditions of a manifest (:mod:`dsest.ingest.conditions`): names, types by the
partition keys' rule, cells that cannot be a value, the provenance record."""

from __future__ import annotations

import pyarrow as pa
import pytest

from dsest.ingest.conditions import (
    CONDITIONS_KEY,
    condition_fields,
    conditions_of,
    conditions_record,
    name_problem,
    type_column,
)


def _fail(i: int, problem: str) -> ValueError:
    return ValueError(f"cell {i}: {problem}")


@pytest.mark.parametrize("name", ["speed_deg_s", "environment", "C2", "a"])
def test_valid_names(name: str) -> None:
    assert name_problem(name, reserved={"x1"}) is None


@pytest.mark.parametrize(
    ("name", "words"),
    [
        ("x1", "named like a column"),
        ("speed deg", "not a valid condition name"),
        ("_x", "not a valid condition name"),
        ("2speed", "not a valid condition name"),
        ("", "not a valid condition name"),
        ("a.b", "not a valid condition name"),
    ],
)
def test_invalid_names(name: str, words: str) -> None:
    problem = name_problem(name, reserved={"x1"})
    assert problem is not None and words in problem


@pytest.mark.parametrize(
    ("cells", "kind"),
    [
        (["30", "45", None], "int64"),
        (["-3", "+4"], "int64"),
        (["0.5", "2", None], "float64"),
        (["1e-3", "2"], "float64"),
        (["S01", "2"], "string"),
        ([None, None], "string"),
        (["foam"], "string"),
    ],
)
def test_types_follow_the_partition_keys_rule(cells: list[str | None], kind: str) -> None:
    assert type_column(cells, _fail) == kind


@pytest.mark.parametrize(
    ("cells", "index", "words"),
    [
        (["30", "inf"], 1, "must be finite"),
        (["NaN", "foam"], 0, "must be finite"),
        (["-Infinity"], 0, "must be finite"),
        (["a", "b\x07"], 1, "control character"),
    ],
)
def test_cells_that_cannot_be_values(cells: list[str | None], index: int, words: str) -> None:
    with pytest.raises(ValueError, match=f"cell {index}: .*{words}"):
        type_column(cells, _fail)


def test_fields_and_the_provenance_record_keep_the_column_order() -> None:
    kinds = {"speed": "int64", "env": "string", "gain": "float64"}
    fields = condition_fields(kinds)
    assert [(f.name, f.type, f.nullable) for f in fields] == [
        ("speed", pa.int64(), True),
        ("env", pa.string(), True),
        ("gain", pa.float64(), True),
    ]
    record = conditions_record(kinds)
    assert record == [["speed", "int64"], ["env", "string"], ["gain", "float64"]]
    chain = {"steps": [{"config": {CONDITIONS_KEY: record}}, {"config": {"methods": ["ols"]}}]}
    assert list(conditions_of(chain).items()) == list(kinds.items())
    newer = {"steps": [*chain["steps"], {"config": {CONDITIONS_KEY: [["env", "string"]]}}]}
    assert conditions_of(newer) == {"env": "string"}
    assert conditions_of(None) == {} and conditions_of({"steps": [{"config": {}}]}) == {}
    assert conditions_of({"steps": [{"config": {CONDITIONS_KEY: [["x", "bogus"]]}}]}) == {}
