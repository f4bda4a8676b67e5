"""``dsest.ingest.readers``: the registry of format -> reader factory."""

import subprocess
import sys

import pytest

from dsest.ingest.mapping import FORMATS
from dsest.ingest.readers.registry import READERS, reader_for


def test_every_mapping_format_has_a_registered_reader():
    assert tuple(READERS) == FORMATS
    for fmt in FORMATS:
        reader = reader_for(fmt)
        assert callable(reader)
        assert reader.__module__ == f"dsest.ingest.readers.{fmt}"
        assert reader.__name__ == "read"


def test_an_unknown_format_names_the_known_ones():
    with pytest.raises(
        ValueError, match=r"no reader for format 'hdf'; known: csv, mcap, mat, rosbag"
    ):
        reader_for("hdf")


def test_a_reader_is_imported_only_when_its_format_is_asked_for():
    code = (
        "import sys\n"
        "from dsest.ingest.readers.registry import reader_for\n"
        "reader_for('csv')\n"
        "print(*(f'dsest.ingest.readers.{m}' in sys.modules for m in ('mcap', 'mat', 'rosbag')))\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.split() == ["False", "False", "False"]
