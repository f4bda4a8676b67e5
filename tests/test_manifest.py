"""The record of what dsest wrote in a folder: sizes and SHA-256s, read back, checked."""

import hashlib
import json
import os
import shutil
import time

from dsest import __version__, manifest


def test_record_lists_every_regular_file_with_its_size_and_hash(tmp_path):
    (tmp_path / "sub=1").mkdir()
    (tmp_path / "index.html").write_bytes(b"<html>")
    (tmp_path / "sub=1" / "summary.md").write_bytes(b"# s")
    (tmp_path / "link").symlink_to(tmp_path / "index.html")  # not a file dsest wrote
    made = manifest.record(tmp_path)
    assert sorted(made.files) == ["index.html", "sub=1/summary.md"]
    assert made.folders == {"sub=1"}
    assert made.knows_folder("sub=1") and not made.knows_folder("sub")
    entry = made.files["index.html"]
    assert entry.size == 6 and entry.sha256 == hashlib.sha256(b"<html>").hexdigest()
    made.write(tmp_path)
    data = json.loads((tmp_path / manifest.NAME).read_text())
    assert data["format"] == "dsest-manifest" and data["version"] == manifest.VERSION
    assert data["dsest_version"] == __version__
    assert data["files"]["sub=1/summary.md"]["size"] == 3
    again = manifest.Manifest.read(tmp_path)
    assert again is not None and again.files == made.files
    assert manifest.record(tmp_path).files.keys() == made.files.keys()  # not itself


def test_unchanged_by_stamp_or_by_hash(tmp_path):
    src = tmp_path / "a"
    src.mkdir()
    (src / "f.csv").write_text("1,2\n")
    made = manifest.record(src)
    assert made.unchanged(src, "f.csv")
    assert not made.unchanged(src, "missing.csv")
    copy = tmp_path / "b"
    shutil.copytree(src, copy)  # other inodes and times, same bytes: hashed, unchanged
    assert made.unchanged(copy, "f.csv")
    st = (src / "f.csv").stat()
    time.sleep(0.05)  # (file times tick with the kernel's clock, every few ms)
    (src / "f.csv").write_text("1,3\n")  # same size, time set back
    os.utime(src / "f.csv", ns=(st.st_atime_ns, st.st_mtime_ns))
    assert not made.unchanged(src, "f.csv")
    (src / "f.csv").unlink()
    (src / "f.csv").mkdir()
    assert not made.unchanged(src, "f.csv")


def test_a_missing_damaged_or_newer_manifest_is_none(tmp_path):
    assert manifest.Manifest.read(tmp_path) is None
    (tmp_path / manifest.NAME).write_text("{")
    assert manifest.Manifest.read(tmp_path) is None
    (tmp_path / manifest.NAME).write_text(
        json.dumps({"format": "dsest-manifest", "version": 99, "files": {}})
    )
    assert manifest.Manifest.read(tmp_path) is None
    (tmp_path / manifest.NAME).write_text(
        json.dumps({"format": "dsest-manifest", "version": 1, "files": {"x": 3}})
    )
    assert manifest.Manifest.read(tmp_path) is None


def test_a_hash_started_ahead_is_the_files_and_a_file_changed_since_is_hashed_again(tmp_path):
    big = tmp_path / "trials.parquet"
    big.write_bytes(b"x" * 3_000_000)
    manifest.hash_ahead(big)
    assert (
        manifest.record(tmp_path).files["trials.parquet"].sha256
        == hashlib.sha256(b"x" * 3_000_000).hexdigest()
    )
    other = tmp_path / "other.parquet"
    other.write_bytes(b"y" * 1000)
    manifest.hash_ahead(other)
    time.sleep(0.05)  # (file times tick with the kernel's clock, every few ms)
    other.write_bytes(b"z" * 1000)  # changed after the hash began: a new version
    assert (
        manifest.record(tmp_path).files["other.parquet"].sha256
        == hashlib.sha256(b"z" * 1000).hexdigest()
    )
