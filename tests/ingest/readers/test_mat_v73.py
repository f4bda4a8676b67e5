"""MATLAB v7.3 (HDF5) files, written by h5py in MATLAB's layout (tests/ingest/readers/matlab73.py),
read like their v7 twins written by scipy.io.savemat: every layout, every error, and the
emitted hardware-style logs ingested to the same trials."""

import shutil
import sys

import h5py
import numpy as np
import polars as pl
import pytest
from scipy.io import loadmat, savemat

from dsest.errors import ConfigError, InputError
from dsest.ingest.emit import emit_logs
from dsest.ingest.readers import mat_v73
from dsest.ingest.readers.mat import read
from dsest.jobs.context import JobContext
from dsest.jobs.ingest_logs import IngestConfig, ingest_files
from tests.ingest.logdata import dyad_trials
from tests.ingest.readers.matlab73 import savemat73
from tests.ingest.test_readers_mat import T, _source, mat_variables


@pytest.fixture
def twins(tmp_path):
    v7, v73 = tmp_path / "v7.mat", tmp_path / "v73.mat"
    savemat(v7, mat_variables())
    savemat73(v73, mat_variables())
    return v7, v73


def test_the_twin_is_a_v73_file_in_matlab_layout(twins):
    v7, v73 = twins
    assert not mat_v73.is_v73(v7) and mat_v73.is_v73(v73)
    assert v73.read_bytes()[:19] == b"MATLAB 7.3 MAT-file"
    with pytest.raises(NotImplementedError):  # scipy refuses it: really v7.3
        loadmat(v73)
    with h5py.File(v73, "r") as f:
        assert f.userblock_size == 512
        assert f["f"].shape == (1, 400)  # 400x1, column-major
        assert f["position"].shape == (3, 400)  # 400x3
        assert f["scope"].attrs["MATLAB_class"] == b"struct"
        assert f["scope/signals/values"].dtype == h5py.ref_dtype  # a 1x2 struct array
        assert f["modules"].attrs["MATLAB_class"] == b"cell"
        assert f["name"].attrs["MATLAB_class"] == b"char"


MAPPINGS = [
    {
        "time": {"variable": "t_us", "unit": "us"},
        "x1": {"variable": "log.expert.pos_{axis}", "scale": 1000.0},
    },
    {"time": {"variable": "log.expert.time"}, "x1": {"variable": "f"}},
    {
        "time": {"variable": "t_us", "unit": "us"},
        "x1": {"variable": "position", "index": 2},
        "f1": {"variable": "position_t", "index": 1},
    },
    {
        "x1": {"variable": "ts_{axis}"},
        "f1": {"variable": "scope", "signal": "force"},
        "x2_hat": {"variable": "scope", "signal": 1},
    },
    {
        "time": {"variable": "scope.time"},
        "x1": {"variable": "scope.signals(2).values"},
        "f1": {"variable": "scope.signals[0].values"},
    },
]


@pytest.mark.parametrize("doc", MAPPINGS)
def test_every_layout_reads_like_the_v7_twin(twins, doc):
    v7, v73 = twins
    a, b = read(v7, _source(doc)), read(v73, _source(doc))
    assert set(a) == set(b) == {"x1", "f1", "x2_hat"}
    for name in a:
        assert a[name].t.shape == b[name].t.shape
        assert np.array_equal(a[name].t, b[name].t) and np.array_equal(a[name].v, b[name].v)
    assert np.allclose(b["x1"].t, T)  # and right, not only alike


BAD = [
    {"time": {"variable": "t_us", "unit": "us"}, "x1": {"variable": "log.expert.pos_x"}},
    {"x1": {"variable": "scope", "signal": "torque"}},
    {"x1": {"variable": "scope"}},
    {"time": {"variable": "t_us", "unit": "us"}, "x1": {"variable": "position"}},
    {"time": {"variable": "t_us", "unit": "us"}, "x1": {"variable": "name"}},
    {"time": {"variable": "t_us", "unit": "us"}, "x1": {"variable": "modules"}},
    {"time": {"variable": "t_us", "unit": "us"}, "x1": {"variable": "log.expert"}},
]


@pytest.mark.parametrize("doc", BAD)
def test_the_same_errors_as_the_v7_twin(twins, doc):
    messages = []
    for path in twins:
        with pytest.raises(InputError) as info:
            read(path, _source(doc))
        messages.append(info.value.one_line().replace(str(path), "FILE"))
    assert messages[0] == messages[1], messages


def test_a_missing_variable_lists_the_variables(twins):
    for path in twins:
        with pytest.raises(InputError) as info:
            read(
                path,
                _source({"time": {"variable": "t_us", "unit": "us"}, "x1": {"variable": "pos"}}),
            )
        line = info.value.one_line()
        assert str(path) in line and "x1.variable: no variable 'pos'" in line
        listed = line.split("(variables: ")[1].rstrip(")").split(", ")
        assert sorted(listed) == sorted(mat_variables())  # h5py lists them by name


def test_matlab_objects_and_a_damaged_file(tmp_path):
    path = savemat73(tmp_path / "ts.mat", {"t": np.arange(5.0)})
    with h5py.File(path, "r+") as f:  # what save -v7.3 writes for a timeseries object
        obj = f.create_dataset("ts_x", data=np.zeros((6, 1), dtype=np.uint32))
        obj.attrs["MATLAB_class"] = np.bytes_("timeseries")
        obj.attrs["MATLAB_object_decode"] = np.int32(3)
    with pytest.raises(InputError) as info:
        read(
            path,
            _source(
                {
                    "x1": {"variable": "ts_x"},
                    "f1": {"variable": "t"},
                    "x2_hat": {"variable": "t"},
                    "time": {"variable": "t"},
                }
            ),
        )
    line = info.value.one_line()
    assert str(path) in line and "'timeseries'" in line and "ts.Time and ts.Data" in line
    cut = tmp_path / "cut.mat"
    cut.write_bytes(path.read_bytes()[:1000])
    with pytest.raises(InputError, match="not a readable MATLAB v7.3"):
        read(cut, _source({"time": {"variable": "t"}, "x1": {"variable": "t"}}))


def test_without_h5py_the_install_line(twins, monkeypatch):
    monkeypatch.setitem(sys.modules, "h5py", None)  # import h5py raises ImportError
    with pytest.raises(ConfigError) as info:
        read(twins[1], _source(MAPPINGS[0]))
    assert "pip install 'dsest[mat73]'" in str(info.value)
    assert read(twins[0], _source(MAPPINGS[0]))["x1"].v.size == 400  # v7 needs no h5py


def _twin_folder(logs, folder):
    """The emitted v5 logs re-saved as v7.3, with the same manifest and mapping."""
    folder.mkdir()
    for path in logs.iterdir():
        if path.suffix == ".mat":
            variables = {
                k: v for k, v in loadmat(path, squeeze_me=False).items() if not k.startswith("__")
            }
            savemat73(folder / path.name, variables)
        else:
            shutil.copy(path, folder / path.name)
    return folder / "manifest.csv"


def test_emitted_logs_and_their_v73_twins_ingest_to_the_same_trials(tmp_path):
    trials = dyad_trials([("x", 60.0, 0.08), ("y", 120.0, 0.32)], duration_s=4.0)
    manifest = emit_logs(trials, tmp_path / "v7", "mat", seed=3)
    twin = _twin_folder(tmp_path / "v7", tmp_path / "v73")
    assert all(mat_v73.is_v73(p) for p in (tmp_path / "v73").glob("*.mat"))
    out = []
    for name, m in (("v7", manifest), ("v73", twin)):
        dest = tmp_path / f"{name}.parquet"
        ingest_files(
            m.parent / "mapping.toml",
            dest,
            IngestConfig("mat"),
            JobContext("test"),
            manifest=m,
        )
        out.append(pl.read_parquet(dest))
    a, b = out
    assert a.height == b.height > 2 * 4.0 * 400 and a.columns == b.columns
    for column in ("t", "x1", "f1", "x2_hat", "x1_tilde", "x2", "f2"):
        assert np.max(np.abs(a[column].to_numpy() - b[column].to_numpy())) <= 1e-12
    assert a["trial_id"].to_list() == b["trial_id"].to_list()
