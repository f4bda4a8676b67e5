"""The trials schema: one source of truth, and the validator's errors."""

import numpy as np
import pyarrow as pa
import pytest

from dsest.errors import InputError
from dsest.ingest import schema
from tests.builders import trial


def test_columns_match_design():
    assert schema.NAMES == (
        "trial_id",
        "axis",
        "delay_s",
        "k0_nominal",
        "repeat",
        "t",
        "x1",
        "f1",
        "x2_hat",
        "x1_tilde",
        "x2",
        "f2",
    )
    assert {c.name for c in schema.TRIALS_COLUMNS if c.nullable} == {
        "k0_nominal",
        "repeat",
        "x2",
        "f2",
    }
    assert schema.BY_NAME["f1"].unit == "N" and schema.BY_NAME["x2_hat"].unit == "m"


def test_valid_trial_passes():
    table = trial()
    schema.validate_schema(table.schema, "f")
    schema.validate_trial(table, "f")


def _replace(table, name, values):
    return table.set_column(table.schema.get_field_index(name), name, pa.array(values))


@pytest.mark.parametrize(
    ("mutate", "column", "fragment"),
    [
        (lambda t: _replace(t, "f1", np.r_[np.nan, np.ones(t.num_rows - 1)]), "f1", "non-finite"),
        (lambda t: _replace(t, "x1", np.r_[np.ones(t.num_rows - 1), np.inf]), "x1", "non-finite"),
        (
            lambda t: _replace(t, "t", np.r_[0.0, 0.0, np.arange(2, t.num_rows)]),
            "t",
            "strictly increasing",
        ),
        (lambda t: _replace(t, "axis", ["z"] * t.num_rows), "axis", "expected one of"),
        (lambda t: _replace(t, "delay_s", np.full(t.num_rows, -1.0)), "delay_s", ">= 0"),
        (
            lambda t: _replace(t, "k0_nominal", np.r_[60.0, np.full(t.num_rows - 1, 61.0)]),
            "k0_nominal",
            "not constant",
        ),
        (
            lambda t: _replace(t, "x2", pa.array([None] + [0.0] * (t.num_rows - 1), pa.float64())),
            "x2",
            "null",
        ),
    ],
)
def test_validator_names_trial_and_column(mutate, column, fragment):
    bad = mutate(trial(trial_id="bad-1"))
    with pytest.raises(InputError) as info:
        schema.validate_trial(bad, "data.parquet")
    err = info.value
    assert (err.file, err.trial, err.column) == ("data.parquet", "bad-1", column)
    assert fragment in err.one_line()
    assert err.one_line().startswith("data.parquet: trial 'bad-1': column")


def test_too_few_samples():
    with pytest.raises(InputError, match="at least 2"):
        schema.validate_trial(trial(n=1), "f")


def test_unrecorded_novice_sensors_are_allowed():
    t = trial()
    t = _replace(t, "x2", pa.nulls(t.num_rows, pa.float64()))
    schema.validate_trial(t, "f")
    assert not schema.has_signal(t, "x2") and schema.has_signal(t, "f2")


def test_schema_missing_and_mistyped_columns():
    t = trial()
    with pytest.raises(InputError, match="missing column") as info:
        schema.validate_schema(t.drop_columns(["x1_tilde"]).schema, "f")
    assert info.value.column == "x1_tilde"
    mistyped = t.set_column(t.schema.get_field_index("f1"), "f1", pa.array(["a"] * t.num_rows))
    with pytest.raises(InputError, match="has type string"):
        schema.validate_schema(mistyped.schema, "f")


def test_trial_table_rejects_wrong_length():
    with pytest.raises(ValueError, match="shape"):
        schema.trial_table(
            trial_id="a",
            axis="x",
            delay_s=0,
            k0_nominal=None,
            repeat=None,
            signals={
                "t": np.arange(3.0),
                "x1": np.zeros(2),
                "f1": np.zeros(3),
                "x2_hat": np.zeros(3),
                "x1_tilde": np.zeros(3),
            },
        )


def test_every_extra_column_dsest_writes_is_registered(tmp_path):
    """Simulated trials (network protocol, a k0 schedule) carry only registered extras."""
    import pyarrow.parquet as pq
    from click.testing import CliRunner

    from dsest.cli.main import cli

    out = tmp_path / "t.parquet"
    result = CliRunner().invoke(
        cli,
        [
            "ingest",
            "synth",
            "--protocol",
            "network",
            "--axes",
            "x",
            "--k0",
            "60>120@1",
            "--delays",
            "0.08",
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
    fields = pq.read_schema(out)
    extras = [f for f in fields if f.name not in schema.NAMES]
    assert {f.name for f in extras} >= {"k0_true", "k0_schedule", "observer", "delay_x2_hat_s"}
    for f in extras:
        assert f.name in schema.EXTRAS_BY_NAME, f.name
        assert f.type == schema.EXTRAS_BY_NAME[f.name].type, f.name
    assert all(c.meaning for c in schema.EXTRA_COLUMNS)


def _signals(n=4):
    return {
        "t": np.arange(float(n)),
        "x1": np.zeros(n),
        "f1": np.ones(n),
        "x2_hat": np.zeros(n),
        "x1_tilde": np.zeros(n),
    }


def test_trial_table_with_a_schema_fills_extras_in_its_order_and_types():
    target = schema.output_schema(
        pa.schema(
            [
                schema.extra_field("observer"),
                schema.extra_field("delay_12_s"),
                schema.extra_field("delay_x2_hat_s"),
            ]
        )
    )
    table = schema.trial_table(
        trial_id="a",
        axis="y",
        delay_s=0.08,
        k0_nominal=60,
        repeat=2,
        signals=_signals(),
        extra={"delay_x2_hat_s": None, "observer": "echo", "delay_12_s": 1},
        table_schema=target,
    )
    assert table.schema.equals(target)
    assert table.column("observer").to_pylist() == ["echo"] * 4
    assert table.column("delay_12_s").to_pylist() == [1.0] * 4
    assert table.column("delay_x2_hat_s").null_count == 4
    assert table.column("x2").null_count == 4 and table.column("repeat").to_pylist() == [2] * 4
    schema.validate_trial(table, "f")


def test_trial_table_refuses_a_schema_column_without_a_value():
    target = schema.output_schema(pa.schema([schema.extra_field("observer")]))
    with pytest.raises(ValueError, match="observer"):
        schema.trial_table(
            trial_id="a",
            axis="x",
            delay_s=0,
            k0_nominal=None,
            repeat=None,
            signals=_signals(),
            table_schema=target,
        )


def test_trial_table_without_a_schema_infers_the_extras():
    table = schema.trial_table(
        trial_id="a",
        axis="x",
        delay_s=0,
        k0_nominal=None,
        repeat=None,
        signals=_signals(),
        extra={"k0_true": np.full(4, 60.0), "note": "n", "count": 3},
    )
    assert table.column_names[-3:] == ["k0_true", "note", "count"]
    assert table.schema.field("count").type == pa.int64()
    assert table.column("note").to_pylist() == ["n"] * 4


@pytest.mark.parametrize(
    ("column", "kind", "words"),
    [
        ("x1", pa.int32(), "positions are float metres"),
        ("x2_hat", pa.int64(), "positions are float metres"),
        ("x1_tilde", pa.int16(), "positions are float metres"),
        ("x2", pa.uint32(), "positions are float metres"),
        ("f1", pa.int64(), "forces are float newtons"),
        ("f2", pa.int8(), "forces are float newtons"),
    ],
)
def test_an_integer_position_or_force_column_is_refused(column, kind, words):
    table = trial("mm")
    values = np.abs(np.round(table.column(column).to_numpy() * 1000))  # millimetres, say
    table = table.set_column(
        table.schema.get_field_index(column),
        column,
        pa.array(values, pa.float64()).cast(kind, safe=False),
    )
    schema.validate_schema(table.schema, "f.parquet")  # the schema allows any number
    with pytest.raises(InputError) as info:
        schema.validate_trial(table, "f.parquet")
    err = info.value
    assert (err.file, err.trial, err.column) == ("f.parquet", "mm", column)
    assert err.problem.startswith(f"has type {kind}: {words}")
    # Read as a dictionary, the same.
    coded = table.set_column(
        table.schema.get_field_index(column), column, table.column(column).dictionary_encode()
    )
    with pytest.raises(InputError, match=words):
        schema.validate_trial(coded, "f.parquet")


def test_integer_times_per_trial_numbers_and_unrecorded_sensors_are_accepted():
    table = trial("ok")
    n = table.num_rows
    table = _replace(table, "k0_nominal", np.full(n, 60, dtype=np.int64))
    table = _replace(table, "repeat", np.zeros(n, dtype=np.int32))
    table = _replace(table, "t", np.arange(n, dtype=np.int64))  # seconds, whole ones
    table = table.set_column(table.schema.get_field_index("x2"), "x2", pa.nulls(n, pa.int32()))
    table = table.set_column(table.schema.get_field_index("f2"), "f2", pa.nulls(n, pa.int64()))
    schema.validate_trial(table, "f")
