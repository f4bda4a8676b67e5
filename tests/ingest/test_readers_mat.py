""".mat reader on files written with scipy.io.savemat: plain arrays, structs, matrices,
timeseries and Simulink scope layouts, and the errors (damaged, missing, not numeric).
The v7.3 twins of these files are in tests/ingest/readers/test_mat_v73.py."""

import numpy as np
import pytest
from scipy.io import savemat

from dsest.errors import InputError
from dsest.ingest.mapping import parse_mapping
from dsest.ingest.readers.mat import read
from dsest.ingest.readers.registry import reader_for

N = 400
T = 12.5 + np.arange(N) * 0.002  # a HEBI-like module clock, s
X = 0.04 * np.sin(0.518 * np.arange(N) * 0.002 * 50)


def _source(doc):
    src = {"role": "expert", "format": "mat", **doc}
    src.setdefault("f1", {"variable": "f"})
    src.setdefault("x2_hat", {"variable": "f"})
    return parse_mapping({"source": [src]}, "map.toml").sources[0].for_axis("y")


def _scope():
    signals = np.empty((1, 2), dtype=[("values", object), ("label", object)])
    signals[0, 0] = (X[:, None], "position")
    signals[0, 1] = ((-60 * X)[:, None], "force")
    return {"time": T[:, None], "signals": signals, "blockName": "model/Scope"}


def mat_variables() -> dict:
    """The variables of the test file: every layout the reader knows, and a few it refuses."""
    return {
        "t_us": (T * 1e6)[None, :],  # a row vector, microseconds
        "f": 3 * X[:, None],
        "log": {"expert": {"pos_y": X[:, None], "time": T}},
        "position": np.column_stack([X, 2 * X, 3 * X]),  # samples x actuators
        "position_t": np.vstack([X, 2 * X]),  # actuators x samples
        "ts_y": {"Time": T[:, None], "Data": (X / 2)[:, None]},
        "scope": _scope(),
        "name": "trial 7",
        "modules": np.array([["a"], ["b"]], dtype=object),
    }


@pytest.fixture
def matfile(tmp_path):
    path = tmp_path / "hebi.mat"
    savemat(path, mat_variables())
    return path


def test_plain_vectors_struct_fields_and_units(matfile):
    log = read(
        matfile,
        _source(
            {
                "time": {"variable": "t_us", "unit": "us"},
                "x1": {"variable": "log.expert.pos_{axis}", "scale": 1000.0},
            }
        ),
    )
    assert np.allclose(log["x1"].t, T) and np.allclose(log["x1"].v, 1000 * X)
    assert np.allclose(log["f1"].v, 3 * X)
    assert reader_for("mat") is read
    struct_time = read(
        matfile, _source({"time": {"variable": "log.expert.time"}, "x1": {"variable": "f"}})
    )
    assert np.allclose(struct_time["x1"].t, T)


def test_matrix_columns_either_orientation(matfile):
    src = _source(
        {
            "time": {"variable": "t_us", "unit": "us"},
            "x1": {"variable": "position", "index": 2},
            "f1": {"variable": "position_t", "index": 1},
        }
    )
    log = read(matfile, src)
    assert np.allclose(log["x1"].v, 3 * X) and np.allclose(log["f1"].v, 2 * X)


def test_timeseries_and_scope_layouts_carry_their_own_time(matfile):
    log = read(
        matfile,
        _source(
            {
                "x1": {"variable": "ts_{axis}"},
                "f1": {"variable": "scope", "signal": "force"},
                "x2_hat": {"variable": "scope", "signal": 1},
            }
        ),
    )
    assert np.allclose(log["x1"].t, T) and np.allclose(log["x1"].v, X / 2)
    assert np.allclose(log["f1"].v, -60 * X) and np.allclose(log["x2_hat"].v, X)
    via_path = read(
        matfile,
        _source(
            {
                "time": {"variable": "scope.time"},
                "x1": {"variable": "scope.signals(2).values"},
                "f1": {"variable": "scope.signals[0].values"},
            }
        ),
    )
    assert np.allclose(via_path["x1"].v, -60 * X) and np.allclose(via_path["f1"].v, X)


def _fails(path, doc) -> str:
    with pytest.raises(InputError) as info:
        read(path, _source(doc))
    message = info.value.one_line()
    assert str(path) in message
    return message


def test_missing_variables_fields_and_signals(matfile):
    time = {"variable": "t_us", "unit": "us"}
    message = _fails(matfile, {"time": time, "x1": {"variable": "pos"}})
    assert "x1.variable: no variable 'pos'" in message and "position" in message
    message = _fails(matfile, {"time": time, "x1": {"variable": "log.expert.pos_x"}})
    assert "struct log.expert has no field 'pos_x' (fields: pos_y, time)" in message
    message = _fails(matfile, {"x1": {"variable": "scope", "signal": "torque"}})
    assert "no signal labelled 'torque'" in message and "position, force" in message
    message = _fails(matfile, {"x1": {"variable": "scope"}})
    assert "has 2 signals" in message
    message = _fails(matfile, {"x1": {"variable": "scope", "signal": 3}})
    assert "signal 3 is out of range" in message
    message = _fails(matfile, {"time": time, "x1": {"variable": "position"}})
    assert "400x3 matrix; give index" in message
    message = _fails(matfile, {"time": time, "x1": {"variable": "position", "index": 3}})
    assert "index 3 is out of range" in message
    message = _fails(matfile, {"x1": {"variable": "f"}})
    assert "needs time = { variable = ... }" in message


def test_non_numeric_and_struct_values(matfile):
    time = {"variable": "t_us", "unit": "us"}
    assert "is not numeric (text)" in _fails(matfile, {"time": time, "x1": {"variable": "name"}})
    assert "not numeric (a cell array)" in _fails(
        matfile, {"time": time, "x1": {"variable": "modules"}}
    )
    message = _fails(matfile, {"time": time, "x1": {"variable": "log.expert"}})
    assert "is a struct (fields: pos_y, time)" in message


def test_length_mismatch_and_duplicate_times(tmp_path):
    path = tmp_path / "bad.mat"
    t = np.arange(10.0)
    t[5] = t[4]
    savemat(path, {"t": t, "x": np.arange(10.0), "short": np.arange(9.0)})
    message = _fails(path, {"time": {"variable": "t"}, "x1": {"variable": "short"}})
    assert "has 9 samples but its time has 10" in message
    message = _fails(
        path,
        {
            "time": {"variable": "t"},
            "x1": {"variable": "x"},
            "f1": {"variable": "x"},
            "x2_hat": {"variable": "x"},
        },
    )
    assert "duplicate timestamp 4.0 s" in message


def test_damaged_v73_and_garbage_files(tmp_path):
    v73 = tmp_path / "v73.mat"  # a v7.3 header without the HDF5 file behind it
    header = b"MATLAB 7.3 MAT-file, Platform: GLNXA64, HDF5 schema 1.00 .".ljust(116, b" ")
    v73.write_bytes(header + b"\x00" * 8 + b"\x00\x02" + b"IM" + b"\x00" * 512)
    message = _fails(v73, {"time": {"variable": "t"}, "x1": {"variable": "x"}})
    assert "not a readable MATLAB v7.3 (HDF5) file" in message
    junk = tmp_path / "junk.mat"
    junk.write_bytes(b"\x01\x02" * 100)
    assert "not a readable MATLAB .mat file" in _fails(
        junk, {"time": {"variable": "t"}, "x1": {"variable": "x"}}
    )
    assert "no such file" in _fails(
        tmp_path / "absent.mat", {"time": {"variable": "t"}, "x1": {"variable": "x"}}
    )


def test_an_integer_variable_needs_an_explicit_scale(tmp_path):
    path = tmp_path / "counts.mat"
    counts = np.round(X * 1e5).astype(np.int32)  # encoder counts of 10 um
    savemat(path, {"t": T[:, None], "counts": counts[:, None], "f": 3 * X[:, None]})
    doc = {"time": {"variable": "t"}, "x1": {"variable": "counts"}}
    message = _fails(path, doc)
    assert (
        "mapping key source 'expert'.x1: variable 'counts' holds integers (millimetres "
        "or encoder counts, most likely), not float metres"
    ) in message
    log = read(path, _source({**doc, "x1": {"variable": "counts", "scale": 1e-5}}))
    assert log["x1"].v.dtype == np.float64 and np.allclose(log["x1"].v, 1e-5 * counts)
