"""CSV reader: ms timestamps, mm positions, delimiters, and malformed files."""

import numpy as np
import pytest

from dsest.errors import InputError
from dsest.ingest.mapping import parse_mapping
from dsest.ingest.readers.csv import read
from dsest.ingest.readers.registry import reader_for


def _source(time=None, delimiter=None, comment=None, skip_rows=None, **channels):
    src = {
        "role": "expert",
        "format": "csv",
        "time": time or {"column": "time_ms", "unit": "ms"},
        "x1": {"column": "pos_{axis}_mm", "scale": 0.001},
        "f1": {"column": "force_{axis}"},
        "x2_hat": {"column": "remote_mm", "scale": 0.001},
    }
    src.update(channels)
    for key, value in (("delimiter", delimiter), ("comment", comment), ("skip_rows", skip_rows)):
        if value is not None:
            src[key] = value
    return parse_mapping({"source": [src]}, "map.toml").sources[0].for_axis("x")


HEADER = "time_ms,pos_x_mm,force_x,remote_mm,notes"


def _csv(tmp_path, rows, header=HEADER, name="log.csv", sep=","):
    path = tmp_path / name
    path.write_text(header.replace(",", sep) + "\n" + "\n".join(rows) + "\n")
    return path


def test_ms_and_mm_to_seconds_and_metres(tmp_path):
    rows = [
        f"{1000 + 5.1 * i:.3f},{10 * np.sin(i / 10):.6f},{0.5 * i},{i},note {i}" for i in range(50)
    ]
    data = read(_csv(tmp_path, rows), _source())
    assert set(data) == {"x1", "f1", "x2_hat"}
    assert data["x1"].t[0] == pytest.approx(1.0)
    assert np.allclose(np.diff(data["x1"].t), 0.0051)
    assert np.allclose(data["x1"].v, 0.01 * np.sin(np.arange(50) / 10), atol=1e-9)
    assert np.allclose(data["x2_hat"].v, np.arange(50) * 1e-3)
    assert data["f1"].v[-1] == pytest.approx(24.5)
    assert reader_for("csv") is read


def test_semicolon_delimiter_comments_and_preamble(tmp_path):
    path = tmp_path / "hebi.csv"
    path.write_text(
        "HEBI log export v2\n# units: ms, mm, N\ntime_ms;pos_x_mm;force_x;remote_mm\n"
        "0;1;2;3\n# a comment line\n5;2;3;4\n"
    )
    data = read(
        path,
        _source(
            delimiter=";", comment="#", skip_rows=1, f1={"column": "force_{axis}", "scale": 1.0}
        ),
    )
    assert list(data["x1"].t) == [0.0, 0.005]
    assert list(data["f1"].v) == [2.0, 3.0]


def test_integer_columns_time_in_seconds_and_trailing_blank_lines(tmp_path):
    path = _csv(tmp_path, ["0,1,2,3,a", "1,2,3,4,b", "", ""])
    data = read(
        path,
        _source(time={"column": "time_ms", "unit": "s"}, f1={"column": "force_{axis}", "scale": 1}),
    )
    assert data["x1"].t.dtype == np.float64 and list(data["x1"].t) == [0.0, 1.0]
    assert data["f1"].v.dtype == np.float64 and list(data["x1"].v) == [0.001, 0.002]


def _fails(path, source=None) -> str:
    with pytest.raises(InputError) as info:
        read(path, source or _source())
    message = info.value.one_line()
    assert str(path) in message
    return message


def test_text_in_a_numeric_column_names_column_key_and_row(tmp_path):
    rows = [f"{5 * i},{i},{i},{i},x" for i in range(300)]
    rows[212] = "1060,12.5,oops,3,x"
    message = _fails(_csv(tmp_path, rows))
    assert "mapping key source 'expert'.f1.column" in message
    assert "'force_x'" in message and "'oops'" in message and "data row 213" in message


def test_text_in_a_column_that_is_not_mapped_is_fine(tmp_path):
    rows = [f"{5 * i},{i},{i / 2},{i},{'x' if i % 2 else 3.5}" for i in range(10)]
    assert read(_csv(tmp_path, rows), _source())["x1"].v.size == 10


def test_duplicate_timestamps(tmp_path):
    rows = [f"{5 * i},{i},{i},{i},x" for i in range(10)]
    rows[6] = "25,6,6,6,x"
    message = _fails(_csv(tmp_path, rows))
    assert "duplicate timestamp 0.025 s at data row 6 and data row 7" in message
    assert "source 'expert'.time" in message


def test_timestamps_going_backwards(tmp_path):
    rows = [f"{5 * i},{i},{i},{i},x" for i in range(10)]
    rows[4] = "3,4,4,4,x"
    assert "timestamps go backwards at data row 5" in _fails(_csv(tmp_path, rows))


def test_missing_column_lists_the_columns(tmp_path):
    path = _csv(tmp_path, ["0,1,2,3,a"], header="time_ms,pos_y_mm,force_x,remote_mm,notes")
    message = _fails(path)
    assert "x1.column: no column 'pos_x_mm'" in message and "pos_y_mm" in message


def test_empty_cell_nan_and_empty_files(tmp_path):
    message = _fails(_csv(tmp_path, ["0,1,2,3,a", "5,,2,3,a"]))
    assert "x1.column: column 'pos_x_mm' is empty at data row 2" in message
    message = _fails(_csv(tmp_path, ["0,1,2,3,a", "5,NaN,2,3,a"], name="nan.csv"))
    assert "non-finite value nan at data row 2" in message
    header_only = tmp_path / "header_only.csv"
    header_only.write_text(HEADER + "\n")
    assert "no data rows" in _fails(header_only)
    empty = tmp_path / "empty.csv"
    empty.write_text("")
    assert "empty" in _fails(empty)
    assert "no such file" in _fails(tmp_path / "absent.csv")


def test_values_that_overflow_in_si_units_are_bad_input_without_warnings(tmp_path, recwarn):
    rows = [f"{1000 + 5 * i},{1e308 if i == 7 else i},{i},{i},n" for i in range(20)]
    path = _csv(tmp_path, rows)
    with pytest.raises(InputError, match="data row 8 overflows in SI units"):
        read(path, _source(x1={"column": "pos_{axis}_mm", "scale": 1000.0}))
    rows = [
        f"{-1e308 if i == 0 else 1e308 if i == 19 else 1000 + 5 * i},{i},{i},{i},n"
        for i in range(20)
    ]
    with pytest.raises(InputError, match="memory"):
        read(_csv(tmp_path, rows, name="far.csv"), _source(time={"column": "time_ms", "unit": "s"}))
    assert not [w for w in recwarn if issubclass(w.category, RuntimeWarning)]


def test_an_integer_position_or_force_column_needs_an_explicit_scale(tmp_path):
    rows = [f"{5 * i},{10 * i},{i},{i / 4},n" for i in range(20)]  # force_x: whole newtons?
    path = _csv(tmp_path, rows)
    message = _fails(path)
    assert (
        "mapping key source 'expert'.f1: column 'force_x' holds integers (ADC counts or "
        "millinewtons, most likely), not float newtons"
    ) in message
    assert "add scale = ... to source 'expert'.f1" in message and "scale = 1 if" in message
    data = read(path, _source(f1={"column": "force_{axis}", "scale": 1}))
    assert list(data["f1"].v[:3]) == [0.0, 1.0, 2.0]
    # A position in whole millimetres without its scale: named, with what to add.
    message = _fails(
        path, _source(x1={"column": "pos_{axis}_mm"}, f1={"column": "force_{axis}", "scale": 1})
    )
    assert "source 'expert'.x1: column 'pos_x_mm' holds integers" in message
    assert "not float metres" in message and "0.001 for millimetres" in message
    # Values written as floats are floats, whatever they are; stamps and times may be
    # integers (their unit converts them).
    floats = _csv(
        tmp_path, [f"{5 * i},{10 * i},{i}.0,{i / 4},n" for i in range(20)], name="floats.csv"
    )
    assert list(read(floats, _source())["f1"].v[:2]) == [0.0, 1.0]
    stamps = _csv(
        tmp_path,
        [f"{5 * i},{10 * i},{i}.5,{i / 4},{5 * i - 3}" for i in range(20)],
        header="time_ms,pos_x_mm,force_x,remote_mm,sent_ms",
        name="stamps.csv",
    )
    data = read(stamps, _source(x2_hat_sent={"column": "sent_ms", "unit": "ms"}))
    assert np.allclose(data["x2_hat_sent"].v, (5 * np.arange(20) - 3) * 1e-3)
