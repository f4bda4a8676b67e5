"""File digests of dsest.provenance: sha256_file and the shared background start_sha256."""

import hashlib
import os

import pytest

from dsest import provenance


@pytest.fixture
def data_file(tmp_path):
    path = tmp_path / "data.bin"
    path.write_bytes(os.urandom(300_000))
    return path


def _sha(path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


@pytest.mark.parametrize("size", [0, 1, 6, 7, 8, 70, 71])
def test_sha256_file_across_chunk_boundaries(tmp_path, size):
    path = tmp_path / "f"
    path.write_bytes(bytes(range(size)))
    assert provenance.sha256_file(path, chunk=7) == hashlib.sha256(bytes(range(size))).hexdigest()


def test_sha256_file_default_chunk(data_file):
    assert provenance.sha256_file(data_file) == _sha(data_file)
    assert provenance.sha256_file(str(data_file)) == _sha(data_file)


def test_start_sha256_is_the_file_digest(data_file):
    wait = provenance.start_sha256(data_file)
    assert wait() == _sha(data_file)
    assert wait() == _sha(data_file)  # may be called again


def test_start_sha256_of_an_empty_file(tmp_path):
    path = tmp_path / "empty"
    path.write_bytes(b"")
    assert provenance.start_sha256(path)() == hashlib.sha256(b"").hexdigest()


def test_calls_for_the_same_unchanged_file_share_one_computation(data_file, monkeypatch):
    first = provenance.start_sha256(data_file)
    again = provenance.start_sha256(str(data_file))
    via_dots = provenance.start_sha256(data_file.parent / "." / data_file.name)
    assert first.__self__ is again.__self__ is via_dots.__self__
    assert first() == _sha(data_file)
    calls = []
    monkeypatch.setattr(provenance, "sha256_file", lambda *a, **k: calls.append(a) or "x")
    assert provenance.start_sha256(data_file)() == _sha(data_file)  # not recomputed
    assert calls == []


def test_a_symlink_shares_the_computation_of_its_target(data_file):
    link = data_file.parent / "link.bin"
    link.symlink_to(data_file)
    assert provenance.start_sha256(link).__self__ is provenance.start_sha256(data_file).__self__


def test_a_modified_file_gets_a_new_digest(data_file):
    first = provenance.start_sha256(data_file)
    assert first() == _sha(data_file)
    data_file.write_bytes(data_file.read_bytes() + b"more")  # new size
    second = provenance.start_sha256(data_file)
    assert second.__self__ is not first.__self__
    assert second() == _sha(data_file) != first()


def test_same_size_new_mtime_gets_a_new_digest(data_file):
    st = os.stat(data_file)
    first = provenance.start_sha256(data_file)()
    head = data_file.read_bytes()[:16]
    with open(data_file, "r+b") as fh:  # same size, same inode
        fh.write(bytes(b ^ 0xFF for b in head))
    os.utime(data_file, ns=(st.st_atime_ns, st.st_mtime_ns + 1_000_000_000))
    second = provenance.start_sha256(data_file)()
    assert second == _sha(data_file) != first


def test_a_replaced_file_gets_a_new_digest(data_file, tmp_path):
    st = os.stat(data_file)
    first = provenance.start_sha256(data_file)()
    other = tmp_path / "other.bin"
    other.write_bytes(os.urandom(st.st_size))
    os.utime(other, ns=(st.st_atime_ns, st.st_mtime_ns))  # same size and mtime, new inode
    os.replace(other, data_file)
    second = provenance.start_sha256(data_file)()
    assert second == _sha(data_file) != first


def test_missing_file_raises_from_start_sha256(tmp_path):
    with pytest.raises(FileNotFoundError):
        provenance.start_sha256(tmp_path / "missing.bin")


def test_an_unreadable_path_raises_from_the_wait(tmp_path):
    wait = provenance.start_sha256(tmp_path)  # a directory: stat works, reading does not
    with pytest.raises(IsADirectoryError):
        wait()


def test_input_record_uses_a_given_digest_or_hashes(data_file):
    assert provenance.input_record(data_file, "abc") == {"path": str(data_file),
                                                         "sha256": "abc"}
    assert provenance.input_record(data_file) == {"path": str(data_file),
                                                  "sha256": _sha(data_file)}
