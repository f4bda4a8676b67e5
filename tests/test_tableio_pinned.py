"""An input is opened once: samples, metadata and SHA-256 come from the same bytes."""

import hashlib
import os

import pyarrow as pa
import pyarrow.parquet as pq
import pytest

from dsest import pinnedfile, tableio
from dsest.errors import InputError


def _write(path, value: float, note: str) -> bytes:
    table = pa.table({"trial_id": ["a"] * 5, "t": [0.0, 1, 2, 3, 4], "x1": [value] * 5})
    pq.write_table(table.replace_schema_metadata({"note": note}), path)
    return path.read_bytes()


def test_a_file_replaced_between_open_and_read_is_read_whole_from_the_old_bytes(tmp_path):
    path = tmp_path / "trials.parquet"
    old = _write(path, 1.0, "old")
    source = tableio.open_source(path)
    # Another process replaces the file by a rename (as every atomic writer does).
    _write(tmp_path / "new.parquet", 2.0, "new")
    os.replace(tmp_path / "new.parquet", path)
    (trial,) = list(source.iter_trials())
    assert trial.column("x1").to_pylist() == [1.0] * 5
    assert source.metadata[b"note"] == b"old"
    assert source.sha256() == hashlib.sha256(old).hexdigest()
    assert source.input_record()["sha256"] == hashlib.sha256(old).hexdigest()


def test_a_file_rewritten_in_place_while_read_is_refused(tmp_path):
    path = tmp_path / "trials.parquet"
    _write(path, 1.0, "old")
    source = tableio.open_source(path)
    with open(path, "ab") as fh:  # same inode, new size and mtime
        fh.write(b"appended")
    with pytest.raises(InputError, match="modified while dsest was reading"):
        list(source.iter_trials())
    with pytest.raises(InputError, match="modified while"):
        source.sha256()


def test_a_named_pipe_is_read_as_a_stream(tmp_path):
    table = pa.table({"trial_id": ["a", "a"], "t": [0.0, 1.0]})
    fifo = tmp_path / "pipe"
    os.mkfifo(fifo)
    pid = os.fork()
    if pid == 0:  # the writer end
        with open(fifo, "wb") as fh, pa.ipc.new_stream(fh, table.schema) as w:
            w.write_table(table)
        os._exit(0)
    source = tableio.open_source(fifo)
    assert source.read_all().equals(table)
    os.waitpid(pid, 0)


def test_a_file_read_twice_is_hashed_once_and_a_rewrite_is_hashed_again(tmp_path, monkeypatch):
    monkeypatch.setattr(pinnedfile, "_DIGESTS", {})
    path = tmp_path / "trials.parquet"
    old = _write(path, 1.0, "old")
    hashed = []
    real = pinnedfile.PinnedFile._hash
    monkeypatch.setattr(pinnedfile.PinnedFile, "_hash", lambda self: (hashed.append(1), real(self)))
    for _ in range(2):  # estimate, then report, in one ``dsest run``
        source = tableio.open_source(path)
        assert source.sha256() == hashlib.sha256(old).hexdigest()
        source.close()
    assert len(hashed) == 1
    # Rewritten in place with the same size and modification time: the change time moves.
    st = os.stat(path)
    new = old.replace(b"old", b"new")
    assert len(new) == len(old)
    path.write_bytes(new)
    os.utime(path, ns=(st.st_atime_ns, st.st_mtime_ns))
    source = tableio.open_source(path)
    assert source.sha256() == hashlib.sha256(new).hexdigest()
    source.close()
    assert len(hashed) == 2


def test_a_version_key_moves_with_a_rewrite_and_is_the_manifests_too(tmp_path):
    path = tmp_path / "f.bin"
    path.write_bytes(b"one")
    before = pinnedfile.version_key(os.stat(path))
    st = os.stat(path)
    assert before == (st.st_dev, st.st_ino, st.st_size, st.st_mtime_ns, st.st_ctime_ns)
    path.write_bytes(b"three")
    assert pinnedfile.version_key(os.stat(path)) != before
