"""``dsest ingest rosbag`` on bags written by rosbags' writers (tests/ingest/readers/bags.py):
rosbag2 folders and ROS 1 bags as FILES and through a manifest, a damaged .db3, the help,
and the one line that says how to install a missing optional reader (rosbag, mat v7.3)."""

import shutil
import sys
from pathlib import Path

import polars as pl
import pyarrow.parquet as pq
import pytest
from click.testing import CliRunner

from dsest import provenance
from dsest.cli.main import cli
from dsest.ingest.emit import emit_logs
from tests.ingest.logdata import dyad_trials
from tests.ingest.readers.bags import bag_logs
from tests.ingest.readers.matlab73 import savemat73


def _invoke(*args):
    return CliRunner().invoke(cli, ["-q", *map(str, args)], catch_exceptions=False)


@pytest.fixture(scope="module")
def logs(tmp_path_factory):
    root = tmp_path_factory.mktemp("cli_rosbag")
    trials = dyad_trials([("y", 120.0, 0.16)], duration_s=6.0)
    manifest = emit_logs(trials, root / "mcap", "mcap", seed=2)
    return {
        "root": root,
        "mcap": manifest,
        **bag_logs(manifest.parent, root / "bags", ("db3", "ros1"), seed=5),
    }


def _files(manifest):
    """The bags of the manifest's first trial, its row, and a mapping with its novice clock
    offset (for FILES, which have no manifest column to give it)."""
    row = pl.read_csv(manifest).row(0, named=True)
    folder = manifest.parent
    text = (folder / "mapping.toml").read_text()
    expert, novice = text.split("[[source]]")[1:]
    offset = f'time = {{ field = "header.stamp", offset_s = {row["novice_offset_s"]!r} }}'
    novice = novice.replace('time = { field = "header.stamp" }', offset)
    mapping = folder / "files.toml"
    mapping.write_text(f"[[source]]{expert}[[source]]{novice}")
    return [folder / row[r] for r in ("expert", "novice")], row, mapping


@pytest.mark.parametrize("kind", ["db3", "ros1"])
def test_bags_as_files_and_through_a_manifest(logs, kind, tmp_path):
    files, row, with_offset = _files(logs[kind])
    assert files[0].is_dir() == (kind == "db3")
    one = tmp_path / "one.parquet"
    result = _invoke(
        "ingest",
        "rosbag",
        *files,
        "--mapping",
        with_offset,
        "--axis",
        row["axis"],
        "--delay",
        row["delay_s"],
        "--k0",
        120,
        "-o",
        one,
    )
    assert result.exit_code == 0, result.output
    many = tmp_path / "many.parquet"
    result = _invoke(
        "ingest",
        "rosbag",
        "--manifest",
        logs[kind],
        "--mapping",
        logs[kind].parent / "mapping.toml",
        "-o",
        many,
    )
    assert result.exit_code == 0, result.output
    mcap = tmp_path / "mcap.parquet"
    result = _invoke(
        "ingest",
        "mcap",
        "--manifest",
        logs["mcap"],
        "--mapping",
        logs["mcap"].parent / "mapping.toml",
        "-o",
        mcap,
    )
    assert result.exit_code == 0, result.output
    # the provenance holds each bag (a rosbag2 folder: a hash of its files) with its SHA-256
    inputs = provenance.decode(pq.ParquetFile(many).schema_arrow.metadata)["steps"][0]["inputs"]
    hashes = {Path(i["path"]).name: i["sha256"] for i in inputs}
    assert {f.name for f in files} <= set(hashes)
    assert all(len(hashes[f.name]) == 64 for f in files)
    assert hashes[files[0].name] != hashes[files[1].name]
    a, b, c = (pl.read_parquet(p) for p in (many, mcap, one))
    assert a.height == b.height == c.height > 500
    for column in ("t", "x1", "f1", "x2_hat", "x2", "f2"):
        assert (a[column] - b[column]).abs().max() < 1e-12
        assert (c[column] - b[column]).abs().max() < 1e-12


def test_a_damaged_db3_exits_3_naming_it(logs, tmp_path):
    files, row, mapping = _files(logs["db3"])
    bad = tmp_path / "expert_bag"
    shutil.copytree(files[0], bad)
    storage = next(bad.glob("*.db3"))
    storage.write_bytes(storage.read_bytes()[:4096])
    out = tmp_path / "out.parquet"
    result = _invoke(
        "ingest",
        "rosbag",
        bad,
        files[1],
        "--mapping",
        mapping,
        "--axis",
        "y",
        "--delay",
        "0.16",
        "-o",
        out,
    )
    assert result.exit_code == 3, result.output
    lines = result.output.strip().splitlines()
    assert len(lines) == 1 and "Traceback" not in result.output
    assert str(storage) in lines[0] and "not a readable rosbag2 bag" in lines[0]
    assert not out.exists()


def test_help_teaches_the_inputs_and_the_install():
    result = _invoke("ingest", "rosbag", "--help")
    assert result.exit_code == 0
    text = " ".join(result.output.split())
    for part in (
        "rosbag2 folders (metadata.yaml + .db3 or .mcap storage)",
        "ROS 1 .bag",
        "pip install 'dsest[rosbag]'",
        "header.stamp",
        "dsest ingest rosbag expert.bag novice.bag",
    ):
        assert part in text, part
    assert "rosbag" in _invoke("ingest", "--help").output


def test_without_the_extras_exit_2_with_the_install_line(logs, tmp_path, monkeypatch):
    files, row, mapping = _files(logs["db3"])
    out = tmp_path / "out.parquet"
    monkeypatch.setitem(sys.modules, "rosbags", None)  # as if rosbags were not installed
    result = _invoke(
        "ingest",
        "rosbag",
        *files,
        "--mapping",
        mapping,
        "--axis",
        "y",
        "--delay",
        "0.16",
        "-o",
        out,
    )
    assert result.exit_code == 2, result.output
    assert result.output.strip().splitlines() == [
        "error: reading ROS bags needs the rosbags library: pip install 'dsest[rosbag]'"
    ]
    assert not out.exists()
    mat = savemat73(tmp_path / "log.mat", {"t": [0.0, 0.01, 0.02], "x": [0.0, 1.0, 2.0]})
    monkeypatch.setitem(sys.modules, "h5py", None)
    mapping = tmp_path / "map.toml"
    mapping.write_text(
        '[[source]]\nrole = "expert"\ntime = { variable = "t" }\n'
        'x1 = { variable = "x" }\nf1 = { variable = "x" }\n'
        'x2_hat = { variable = "x" }\n'
    )
    result = _invoke(
        "ingest", "mat", mat, "--mapping", mapping, "--axis", "x", "--delay", 0, "-o", out
    )
    assert result.exit_code == 2, result.output
    assert result.output.strip().splitlines() == [
        "error: reading MATLAB v7.3 (HDF5) files needs the h5py library: pip install 'dsest[mat73]'"
    ]
    assert not out.exists()
