"""File digests of dsest.provenance (sha256_file, input records)."""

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


def test_input_record_uses_a_given_digest_or_hashes(data_file):
    assert provenance.input_record(data_file, "abc") == {"path": str(data_file), "sha256": "abc"}
    assert provenance.input_record(data_file) == {"path": str(data_file), "sha256": _sha(data_file)}
