"""Format sniffing, trial-by-trial reading and atomic writing (dsest.tableio)."""

import io

import pyarrow as pa
import pyarrow.ipc as ipc
import pyarrow.parquet as pq
import pytest

from dsest import provenance, tableio, tableread
from dsest.errors import ConfigError, InputError
from tests.builders import trial, tries_to_import_pandas, write_trials


@pytest.fixture
def trials_file(tmp_path):
    return write_trials(
        tmp_path / "trials.parquet", [trial(f"t{i}", delay_s=0.08 * i, n=300) for i in range(3)]
    )


def _stream_bytes(table: pa.Table, max_chunksize=None) -> bytes:
    sink = io.BytesIO()
    with ipc.new_stream(sink, table.schema) as writer:
        writer.write_table(table, max_chunksize=max_chunksize)
    return sink.getvalue()


def test_sniff_magic_bytes(trials_file, tmp_path):
    table = pq.read_table(trials_file)
    arrow_file = tmp_path / "t.arrow"
    with ipc.new_file(arrow_file, table.schema) as w:
        w.write_table(table)
    assert tableio.sniff(trials_file.read_bytes()[:8]) == "parquet"
    assert tableio.sniff(arrow_file.read_bytes()[:8]) == "arrow_file"
    assert tableio.sniff(_stream_bytes(table)[:8]) == "arrow_stream"
    assert tableio.sniff(b"time,x1\n") is None


def test_one_row_group_per_trial_with_provenance(trials_file):
    pf = pq.ParquetFile(trials_file)
    assert pf.num_row_groups == 3
    for i in range(3):
        ids = pf.read_row_group(i, columns=["trial_id"]).column(0).unique().to_pylist()
        assert ids == [f"t{i}"]
    prov = provenance.decode(pf.metadata.metadata)
    assert prov["schema"] == "trials" and prov["steps"][0]["step"] == "test"


@pytest.mark.parametrize("jobs", [1, 3])
def test_iter_trials_parquet(trials_file, jobs):
    source = tableio.open_source(trials_file)
    tables = list(source.iter_trials(["t", "x1"], jobs=jobs))
    assert [t.column("trial_id")[0].as_py() for t in tables] == ["t0", "t1", "t2"]
    assert all(t.num_rows == 300 and t.column_names == ["trial_id", "t", "x1"] for t in tables)


def test_iter_trials_stream_regroups_batches_across_trials(trials_file):
    table = pq.read_table(trials_file)
    data = _stream_bytes(table, max_chunksize=170)  # batches straddle trial boundaries
    source = tableio.open_source("-", stdin=io.BytesIO(data))
    assert source.format == "arrow_stream"
    tables = list(source.iter_trials())
    assert [t.num_rows for t in tables] == [300, 300, 300]
    assert source.provenance["schema"] == "trials"
    import hashlib

    assert source.sha256() == hashlib.sha256(data).hexdigest()


def test_parquet_on_stdin(trials_file):
    source = tableio.open_source("-", stdin=io.BytesIO(trials_file.read_bytes()))
    assert source.format == "parquet" and len(list(source.iter_trials())) == 3


def test_noncontiguous_trial_is_an_error(tmp_path):
    path = write_trials(
        tmp_path / "x.parquet", [trial("a", n=10), trial("b", n=10), trial("a", n=10)]
    )
    with pytest.raises(InputError, match="not contiguous"):
        list(tableio.open_source(path).iter_trials())


@pytest.mark.parametrize(
    ("content", "fragment"),
    [(b"", "empty"), (b"time,x\n1,2\n", "not a Parquet"), (b"PAR1garbage", "not a readable")],
)
def test_bad_inputs(tmp_path, content, fragment):
    path = tmp_path / "bad.parquet"
    path.write_bytes(content)
    with pytest.raises(InputError, match=fragment) as info:
        tableio.open_source(path)
    assert info.value.file == str(path)


def test_missing_file(tmp_path):
    with pytest.raises(InputError, match="no such file"):
        tableio.open_source(tmp_path / "nope.parquet")


def test_failed_write_leaves_no_file_and_keeps_good_one(tmp_path):
    dest = tmp_path / "out.parquet"
    table = trial(n=5)
    tableio.write_table(dest, table)
    good = dest.read_bytes()
    with pytest.raises(RuntimeError), tableio.TableSink(dest, table.schema) as sink:
        sink.write(table)
        raise RuntimeError("killed half way")
    assert dest.read_bytes() == good
    assert [p.name for p in tmp_path.iterdir()] == ["out.parquet"]


def test_refuses_terminal():
    class Tty(io.BytesIO):
        def isatty(self):
            return True

    with pytest.raises(ConfigError, match="terminal"):
        tableio.write_table("-", trial(n=3), stdout=Tty())


def test_stream_to_stdout_round_trips():
    out = io.BytesIO()
    table = trial(n=7)
    tableio.write_table("-", table, provenance.encode({"schema": "x"}), stdout=out)
    back = ipc.open_stream(out.getvalue()).read_all()
    assert back.num_rows == 7 and provenance.decode(back.schema.metadata) == {"schema": "x"}


def test_parquet_dictionary_columns_keep_the_declared_schema(tmp_path):
    """String columns go to the writer as dictionary arrays, but the file says string: its
    ARROW:schema is the bytes pyarrow stores for the declared schema itself."""
    schema = pa.schema(
        [
            pa.field("trial_id", pa.string(), nullable=False),
            pa.field("method", pa.string()),
            pa.field("k", pa.float64()),
        ]
    )
    table = pa.table(
        {"trial_id": ["a"] * 4, "method": ["naive", "ols", None, "ols"], "k": [1.0, 2.0, 3.0, 4.0]},
        schema=schema,
    )
    out = tmp_path / "t.parquet"
    with tableio.TableSink(out, schema, {"dsest": "{}"}) as sink:
        sink.write(table)
        sink.write(table.slice(1, 2))
    ref = tmp_path / "ref.parquet"
    pq.write_table(table.replace_schema_metadata({"dsest": "{}"}), ref)
    got, want = pq.ParquetFile(out), pq.ParquetFile(ref)
    assert got.metadata.metadata == want.metadata.metadata  # dsest and ARROW:schema
    assert got.schema_arrow.equals(schema.with_metadata({"dsest": "{}"}), check_metadata=True)
    assert got.read().equals(
        pa.concat_tables([table, table.slice(1, 2)]).replace_schema_metadata({"dsest": "{}"})
    )
    chunk = got.metadata.row_group(0).column(0)
    assert "RLE_DICTIONARY" in chunk.encodings and chunk.statistics.min == "a"


@pytest.mark.parametrize(
    ("statistics", "as_dictionary"),
    [
        (True, {"trial_id": True, "observer": True, "note": False}),
        (False, {"trial_id": True, "observer": False, "note": False}),  # the named keys only
    ],
)
def test_string_constants_of_every_row_group_are_read_as_dictionaries(
    tmp_path, statistics, as_dictionary
):
    """A string column that the statistics show is one value in each row group (a per-trial
    constant such as observer) is read as a dictionary; one that varies in some row group,
    or a file without statistics, is read as strings. The values are the same either way."""
    out = tmp_path / "t.parquet"
    rows = [("a", "echo", "x"), ("a", "echo", "x"), ("b", "shift", "x"), ("b", "shift", "y")]
    table = pa.table(
        {name: [r[i] for r in rows] for i, name in enumerate(("trial_id", "observer", "note"))}
    )
    with pq.ParquetWriter(out, table.schema, write_statistics=statistics) as writer:
        writer.write_table(table.slice(0, 2))
        writer.write_table(table.slice(2, 2))
    with tableio.open_source(out) as source:
        got = [t for t in source.iter_trials(["observer", "note"])]
    assert {
        name: pa.types.is_dictionary(got[0].column(name).type) for name in as_dictionary
    } == as_dictionary
    assert [v for t in got for v in t.column("observer").to_pylist()] == [r[1] for r in rows]
    assert [v for t in got for v in t.column("note").to_pylist()] == [r[2] for r in rows]


def test_reading_row_groups_of_several_trials_does_not_import_pandas(tmp_path):
    """A file rewritten by another tool holds several trials per row group: they are split
    and validated on integer codes, without pyarrow's to_numpy (which imports pandas)."""
    out = tmp_path / "several.parquet"
    tables = [trial(f"t{i}", n=50) for i in range(4)]
    pq.write_table(pa.concat_tables(tables), out, row_group_size=120)
    code = (
        "from dsest import tableio\n"
        "from dsest.ingest import schema\n"
        f"with tableio.open_source({str(out)!r}) as source:\n"
        "    for table in source.iter_trials():\n"
        "        schema.validate_trial(table, 'f')\n"
    )
    assert pq.ParquetFile(out).metadata.num_row_groups == 2
    assert not tries_to_import_pandas(code)


def test_read_all_gives_the_constant_string_columns_back_as_strings(tmp_path):
    """A whole table (results, a small file) keeps the file's string columns as strings,
    as polars and the report's joins expect; only the named keys stay dictionaries."""
    out = tmp_path / "r.parquet"
    table = pa.table({"trial_id": ["a", "a"], "observer": ["echo", "echo"], "k": [1.0, 2.0]})
    pq.write_table(table, out)
    with tableio.open_source(out) as source:
        assert (
            next(source.iter_trials(["observer"]))
            .column("observer")
            .type.equals(pa.dictionary(pa.int32(), pa.string()))
        )
    with tableio.open_source(out) as source:
        whole = source.read_all()
    assert whole.column("observer").type == pa.string()
    assert whole.schema.field("observer").type == pa.string()
    assert whole.column("observer").to_pylist() == ["echo", "echo"]


# ------------------------------------------------------------- a file rewritten in place


def _rewrite_in_place(path, data: bytes) -> None:
    """What a logger that rewrites its file does: same inode, new bytes."""
    with open(path, "r+b") as fh:
        fh.truncate(0)
        fh.write(data)


@pytest.mark.parametrize("cut", [0.5, 0.9, 1.0])
def test_a_file_rewritten_in_place_while_read_is_reported_as_modified(trials_file, tmp_path, cut):
    """#22: the decoding error of the new bytes (``Couldn't deserialize thrift``, ``File
    too short``) is reported as what happened: the file changed while it was read."""
    other = write_trials(
        tmp_path / "other.parquet", [trial(f"o{i}", n=500) for i in range(4)]
    ).read_bytes()
    source = tableio.open_source(trials_file)
    _rewrite_in_place(trials_file, other[: int(len(other) * cut)])
    with pytest.raises(InputError) as info:
        for _ in source.iter_trials():
            pass
    assert "modified while dsest was reading it" in str(info.value)
    assert info.value.file == str(trials_file)
    source.close()


def test_a_file_rewritten_before_its_footer_is_read_is_reported_as_modified(
    trials_file, tmp_path, monkeypatch
):
    other = write_trials(tmp_path / "other.parquet", [trial("o", n=400)]).read_bytes()
    real = tableread._parquet_file

    def rewritten_first(source):
        _rewrite_in_place(trials_file, other[: len(other) // 2])
        return real(source)

    monkeypatch.setattr(tableread, "_parquet_file", rewritten_first)
    with pytest.raises(InputError, match="modified while dsest was reading it"):
        tableio.open_source(trials_file)


def test_a_corrupt_file_that_did_not_change_is_still_a_decoding_error(tmp_path):
    bad = tmp_path / "bad.parquet"
    bad.write_bytes(b"PAR1" + b"\x00" * 64 + b"PAR1")
    with pytest.raises(InputError) as info:
        tableio.open_source(bad)
    assert "modified" not in str(info.value) and "not a readable parquet file" in str(info.value)


# ------------------------------------------------------------------- output checks


def test_check_writable_refuses_names_the_file_system_cannot_hold(tmp_path):
    from dsest.errors import name_limits

    name_max, _ = name_limits(tmp_path)
    fits = tmp_path / ("a" * (name_max - 40) + ".parquet")
    tableio.check_writable(fits)  # its temporary .NAME.PID.HEX.staging fits too
    for name in ("b" * (name_max - 12) + ".parquet", "c" * 600 + ".parquet"):
        with pytest.raises(ConfigError) as info:
            tableio.check_writable(tmp_path / name)
        assert info.value.key == "output" and "name is too long" in info.value.problem
        assert "…" in info.value.problem and len(info.value.problem) < 250
    deep = tmp_path / "/".join(["d" * 200] * 25) / "x.parquet"
    with pytest.raises(ConfigError, match="path is too long"):
        tableio.check_writable(deep)
    assert list(tmp_path.iterdir()) == []  # the probe is gone


def test_check_writable_tries_a_real_file_and_leaves_nothing(tmp_path, monkeypatch):
    import errno
    import os

    tableio.check_writable(tmp_path / "out.parquet")
    assert list(tmp_path.iterdir()) == []
    real = os.open

    def denied(path, flags, *args):
        if os.path.dirname(os.fspath(path)) == str(tmp_path) and flags & os.O_CREAT:
            raise PermissionError(errno.EACCES, "Permission denied", os.fspath(path))
        return real(path, flags, *args)

    monkeypatch.setattr(os, "open", denied)  # root's chmod 0555 would not stop root
    with pytest.raises(ConfigError) as info:
        tableio.check_output(tmp_path / "out.parquet")
    assert info.value.problem == (
        f"{tmp_path / 'out.parquet'}: permission denied; check its "
        "permissions, or choose another folder"
    )


def test_check_writable_refuses_a_full_file_system(tmp_path, monkeypatch):
    import os

    class Full:
        f_bavail = f_bfree = 1
        f_frsize = 4096
        f_blocks = 1000

    monkeypatch.setattr(os, "statvfs", lambda path: Full())
    with pytest.raises(ConfigError, match="the file system is full .4 KiB free."):
        tableio.check_writable(tmp_path / "r.parquet")
    Full.f_blocks = 0  # a file system that does not report its size: not refused
    tableio.check_writable(tmp_path / "r.parquet")


def test_a_failed_write_names_the_output_not_its_temporary(tmp_path, monkeypatch):
    import errno

    dest = tmp_path / "out.parquet"

    def full(self, *args, **kwargs):
        raise OSError(
            errno.ENOSPC, "Error writing bytes to file. Detail: [errno 28] No space left on device"
        )

    monkeypatch.setattr(pq.ParquetWriter, "write_table", full)
    table = pa.table({"trial_id": ["a"], "x": [1.0]})
    with pytest.raises(OSError) as info:
        tableio.write_table(dest, table)
    assert info.value.filename == str(dest)
    assert list(tmp_path.iterdir()) == []  # the temporary is removed
