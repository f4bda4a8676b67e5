"""The fast reader of uncompressed Parquet (dsest.plainparquet) against pyarrow, and
tableio's fallback to pyarrow for everything outside its subset."""

import dataclasses
import decimal
import os
import tempfile
from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from dsest import plainparquet, provenance, tableio
from dsest.errors import InputError
from dsest.ingest import schema
from dsest.jobs.estimate import EstimateConfig, estimate_file
from dsest.thrift_compact import read_struct, read_varint
from tests.builders import spring_signals

PYARROW_MAJOR = int(pa.__version__.split(".")[0])
STRINGS = ("trial_id", "axis")  # the dictionary-read string columns of a trials file

EXTRA = pa.schema([pa.field("k0_true", pa.float64()), pa.field("count32", pa.int32()),
                   pa.field("level32", pa.float32()), pa.field("tick", pa.int64())])


# -- helpers ----------------------------------------------------------------------------------

def _trial(trial_id, n, seed=0, axis="x", delay_s=0.08, k0=60.0, repeat=1, reference=True):
    """A trials-schema table with noisy signals and the EXTRA columns."""
    rng = np.random.default_rng(seed)
    signals = spring_signals(k0=k0 or 60.0, delay_s=delay_s, n=n, rate_hz=1000.0)
    signals = {k: v if k == "t" else v + rng.normal(scale=1e-4, size=n)
               for k, v in signals.items()}
    if not reference:
        signals["x2"] = signals["f2"] = None
    return schema.trial_table(
        trial_id=trial_id, axis=axis, delay_s=delay_s, k0_nominal=k0, repeat=repeat,
        signals=signals,
        extra={"k0_true": np.where(np.arange(n) < n // 2, 60.0, 120.0),
               "count32": np.arange(n) % 1000 - 500,
               "level32": rng.normal(size=n),
               "tick": np.arange(n, dtype=np.int64) * -7})


def _write_trials(path: Path, tables: list[pa.Table],
                  options: tableio.ParquetOptions = schema.TRIALS_PARQUET) -> Path:
    """A trials file as dsest writes it (schema.TRIALS_PARQUET), one row group per table."""
    prov = provenance.build("trials", [provenance.step("test", "pytest", {})])
    table_schema = schema.output_schema(tables[0].schema)
    for i, name in enumerate(EXTRA.names):
        if name in table_schema.names:
            table_schema = table_schema.set(table_schema.get_field_index(name), EXTRA.field(i))
    with tableio.TableSink(path, table_schema, provenance.encode(prov),
                           options=options) as sink:
        for table in tables:
            sink.write(table)
    return path


def _strings(path) -> list[str]:
    names = pq.ParquetFile(path).schema_arrow.names
    return [c for c in STRINGS if c in names]


def _fast_row_groups(path, columns=None, dictionary=None):
    """Every row group read by plainparquet (fails if any is outside its subset)."""
    dictionary = _strings(path) if dictionary is None else dictionary
    pf = pq.ParquetFile(path, read_dictionary=dictionary)
    columns = pf.schema_arrow.names if columns is None else columns
    plan = plainparquet.plan(pf, columns, tuple(dictionary))
    assert plan is not None
    fd = os.open(path, os.O_RDONLY)
    try:
        return [plainparquet.read_row_group(fd, pf.metadata.row_group(i), plan)
                for i in range(pf.num_row_groups)]
    finally:
        os.close(fd)


def _pyarrow_row_groups(path, columns=None, dictionary=None):
    dictionary = _strings(path) if dictionary is None else dictionary
    pf = pq.ParquetFile(path, read_dictionary=dictionary)
    columns = pf.schema_arrow.names if columns is None else columns
    return [pf.read_row_group(i, columns=columns) for i in range(pf.num_row_groups)]


def _assert_tables_equal(got: pa.Table, expected: pa.Table) -> None:
    assert got.schema.equals(expected.schema, check_metadata=True), (got.schema, expected.schema)
    assert got.equals(expected)


def _assert_fast_equals_pyarrow(path, columns=None, dictionary=None) -> list[pa.Table]:
    got = _fast_row_groups(path, columns, dictionary)
    expected = _pyarrow_row_groups(path, columns, dictionary)
    assert len(got) == len(expected)
    for g, e in zip(got, expected, strict=True):
        _assert_tables_equal(g, e)
    return got


def _decoded(table: pa.Table) -> pa.Table:
    """``table`` with its dictionary columns cast to their value type."""
    fields = [f.with_type(f.type.value_type) if pa.types.is_dictionary(f.type) else f
              for f in table.schema]
    return table.cast(pa.schema(fields, metadata=table.schema.metadata))


def _pages(path, row_group: int, column: int) -> list[dict]:
    """The page headers of one column chunk (parsed independently of plainparquet)."""
    meta = pq.ParquetFile(path).metadata.row_group(row_group).column(column)
    start = meta.dictionary_page_offset if meta.has_dictionary_page else meta.data_page_offset
    data = Path(path).read_bytes()[start:start + meta.total_compressed_size]
    headers, pos = [], 0
    while pos < len(data):
        header, pos = read_struct(data, pos)
        header["body"] = data[pos:pos + header[3]]
        headers.append(header)
        pos += header[3]
    return headers


def _column_index(path, name) -> int:
    pf = pq.ParquetFile(path)
    return [pf.schema.column(i).path for i in range(len(pf.schema))].index(name)


class _Spy:
    """Counts plainparquet.read_row_group calls that returned and that raised NotPlain."""

    def __init__(self, monkeypatch):
        self.fast = self.not_plain = 0
        real = plainparquet.read_row_group

        def read_row_group(*args, **kwargs):
            try:
                table = real(*args, **kwargs)
            except plainparquet.NotPlain:
                self.not_plain += 1
                raise
            self.fast += 1
            return table

        monkeypatch.setattr(plainparquet, "read_row_group", read_row_group)


@pytest.fixture
def spy(monkeypatch):
    return _Spy(monkeypatch)


def _assert_iter_trials_equal_pyarrow(path, columns=None):
    """open_source().iter_trials() yields one table per trial that together equal pyarrow's
    reading of the file, row group by row group with the same dictionary columns, and
    (dictionaries decoded) pyarrow's plain reading of the whole file."""
    source = tableio.open_source(path)
    tables = list(source.iter_trials(columns))
    pf = pq.ParquetFile(path, read_dictionary=_strings(path) or None)
    names = pf.schema_arrow.names if columns is None else columns
    expected = pa.concat_tables(pf.read_row_group(i, columns=names)
                                for i in range(pf.num_row_groups))
    assert _decoded(pa.concat_tables(tables)).equals(pq.read_table(path, columns=names))
    assert tables, "no trials"
    ids = []
    for table in tables:
        assert table.schema.equals(expected.schema, check_metadata=True)
        trial_ids = table.column("trial_id").to_pylist()
        assert len(set(trial_ids)) == 1
        ids.append(trial_ids[0])
    assert len(ids) == len(set(ids))
    assert pa.concat_tables(tables).equals(expected)
    return tables


# -- the fast path equals pyarrow -------------------------------------------------------------

@pytest.fixture(scope="module")
def trials_path(tmp_path_factory):
    """Three row groups: a 50 000-sample trial (several pages per column: pages of 64 kB
    instead of TRIALS_PARQUET's 8 MB), a trial without reference
    signals nor k0_nominal / repeat (entirely null), and one row group mixing three trials
    with empty and non-ASCII ids."""
    mixed = pa.concat_tables([
        _trial("", 700, seed=2, axis="y"),
        _trial("é-😀-ü", 500, seed=3, axis="x", delay_s=0.32, k0=120.0, repeat=7),
        _trial("t3", 300, seed=4, axis="", delay_s=0.16, repeat=3),
    ])
    return _write_trials(tmp_path_factory.mktemp("trials") / "trials.parquet", [
        _trial("t0", 50_000, seed=1),
        _trial("t1", 2000, seed=5, k0=None, repeat=None, reference=False),
        mixed,
    ], options=dataclasses.replace(schema.TRIALS_PARQUET, data_page_size=64 << 10,
                                   write_batch_size=4096, max_rows_per_page=None))


def test_trials_file_fixture_covers_the_cases(trials_path):
    pf = pq.ParquetFile(trials_path)
    assert pf.num_row_groups == 3
    x1 = _column_index(trials_path, "x1")
    assert len(_pages(trials_path, 0, x1)) > 1                         # multi-page chunk
    assert pf.metadata.row_group(0).column(x1).compression == "UNCOMPRESSED"
    ids = _pages(trials_path, 2, _column_index(trials_path, "trial_id"))
    assert ids[0][1] == 2 and ids[0][7][1] == 3                        # 3-entry dictionary
    assert pf.read_row_group(1, columns=["x2"]).column(0).null_count == 2000


def test_trials_file_every_column_equals_pyarrow(trials_path):
    got = _assert_fast_equals_pyarrow(trials_path)
    assert [t.num_rows for t in got] == [50_000, 2000, 1500]
    assert got[1].column("x2").null_count == got[1].column("k0_nominal").null_count == 2000
    assert got[1].column("repeat").null_count == 2000
    assert got[2].column("trial_id").chunk(0).dictionary.to_pylist() == ["", "é-😀-ü", "t3"]
    assert got[0].column("tick").to_pylist()[-1] == -7 * 49_999
    assert got[0].schema.field("count32").type == pa.int32()
    assert got[0].schema.field("level32").type == pa.float32()


def test_trials_file_column_subset_in_any_order(trials_path):
    _assert_fast_equals_pyarrow(trials_path, ["x1", "trial_id", "repeat", "level32", "f2"])


def test_iter_trials_uses_the_fast_path(trials_path, spy):
    tables = _assert_iter_trials_equal_pyarrow(trials_path)
    assert [t.num_rows for t in tables] == [50_000, 2000, 700, 500, 300]
    assert (spy.fast, spy.not_plain) == (3, 0)


def test_empty_and_unicode_strings_in_a_plain_file(tmp_path):
    path = tmp_path / "s.parquet"
    words = ["", "naïve", "日本語", "", "🙂🙃", "a" * 300, "x"]
    table = pa.table({"trial_id": pa.array(words * 100), "axis": pa.array(["é", ""] * 350)})
    pq.write_table(table, path, compression="none", row_group_size=250)
    got = _assert_fast_equals_pyarrow(path)
    assert pa.concat_tables(got).column("trial_id").to_pylist() == words * 100


def test_numeric_and_string_dictionaries_with_bit_packed_indices(tmp_path):
    path = tmp_path / "d.parquet"
    rng = np.random.default_rng(7)
    n = 12_000
    codes = rng.integers(0, 300, n)
    table = pa.table({
        "trial_id": pa.array([f"id-{c % 37}-é" for c in codes]),
        "k": pa.array(codes * 0.25 - 10.0),
        "i": pa.array(codes * -1000),
        "j": pa.array(codes.astype(np.int32)),
        "g": pa.array(codes.astype(np.float32) / 3),
        "runs": pa.array(np.repeat(np.arange(n // 16), 16) * 1.5),  # RLE runs, 9-bit values
    })
    pq.write_table(table, path, compression="none", use_dictionary=True, row_group_size=5000)
    for name, distinct in (("k", 300), ("trial_id", 37)):
        pages = _pages(path, 0, _column_index(path, name))
        assert pages[0][1] == 2 and pages[0][7][1] == distinct
        data = pages[1]["body"]            # first data page: def levels, width, runs
        levels = 4 + int.from_bytes(data[:4], "little")
        assert data[levels] == int(np.ceil(np.log2(distinct)))
        run, _ = read_varint(data, levels + 1)
        assert run & 1                     # a bit-packed run
    data = _pages(path, 0, _column_index(path, "runs"))[1]["body"]
    levels = 4 + int.from_bytes(data[:4], "little")
    assert data[levels] == 9
    assert read_varint(data, levels + 1)[0] == 16 << 1  # an RLE run of 16 two-byte values
    _assert_fast_equals_pyarrow(path, dictionary=["trial_id"])


def test_numeric_dictionary_falling_back_to_plain_within_a_chunk(tmp_path):
    path = tmp_path / "fallback.parquet"
    values = np.random.default_rng(3).normal(size=20_000)
    values[:5000] = np.round(values[:5000])  # few distinct values first, then many
    pq.write_table(pa.table({"v": values}), path, compression="none", use_dictionary=True,
                   dictionary_pagesize_limit=2048, data_page_size=4096, write_batch_size=512)
    encodings = {p[5][2] for p in _pages(path, 0, 0) if p[1] == 0}
    assert encodings >= {0} and encodings & {2, 8}  # PLAIN and dictionary data pages
    got = _assert_fast_equals_pyarrow(path, dictionary=[])
    np.testing.assert_array_equal(got[0].column("v").to_numpy(), values)


def test_one_repeated_dictionary_index_then_plain_pages(tmp_path):
    # The dictionary overflows (limit 1 byte) right after the first page, whose 100 values
    # are all the one dictionary entry: the rest of the chunk is PLAIN.
    path = tmp_path / "constant_then_plain.parquet"
    values = np.random.default_rng(4).normal(size=5000)
    values[:100] = 1.0
    pq.write_table(pa.table({"v": values}), path, compression="none", use_dictionary=True,
                   dictionary_pagesize_limit=1, write_batch_size=100)
    pages = [(p[1], p.get(5, p.get(7))[1], p.get(5, p.get(7))[2]) for p in _pages(path, 0, 0)]
    assert pages[:2] == [(2, 1, 0), (0, 100, 8)] and {p[2] for p in pages[2:]} == {0}
    got = _assert_fast_equals_pyarrow(path, dictionary=[])
    np.testing.assert_array_equal(got[0].column("v").to_numpy(), values)


def test_constant_dictionary_columns_keep_their_exact_bits(tmp_path):
    # Row groups of equal length, each one repeated dictionary value: 0.0, -0.0, NaNs with
    # different payloads. 0.0 == -0.0 in Python, but the bits (the sign) differ.
    n = 1000
    constants = [0x0, 0x8000000000000000, 0x0, 0x7FF8000000000001, 0xFFF8000000000000,
                 0x8000000000000000]
    bits = np.repeat(np.array(constants, np.uint64), n)
    table = pa.table({"trial_id": np.repeat(np.arange(len(constants)), n).astype(str),
                      "delay_s": pa.Array.from_buffers(pa.float64(), bits.size,
                                                       [None, pa.py_buffer(bits)])})
    path = tmp_path / "zeros.parquet"
    pq.write_table(table, path, compression="none", use_dictionary=True, row_group_size=n)
    for i, expected in enumerate(_pyarrow_row_groups(path)):
        assert np.frombuffer(expected.column("delay_s").chunk(0).buffers()[1], np.uint64,
                             n)[0] == constants[i]  # pyarrow keeps the bits
    for i, got in enumerate(_fast_row_groups(path)):
        column = got.column("delay_s").combine_chunks()
        read = np.frombuffer(column.buffers()[1], np.uint64, n, column.offset)
        assert [hex(v) for v in np.unique(read)] == [hex(constants[i])], f"row group {i}"


@pytest.mark.parametrize("nullable", [False, True])
def test_page_headers_longer_than_the_first_read(tmp_path, spy, nullable):
    # Page statistics of long strings make a page header longer than the 512 bytes
    # plainparquet reads first.
    path = tmp_path / "long.parquet"
    ids = ["a" * 700 + "0"] * 100 + ["b" * 900 + "1"] * 100
    fields = [pa.field("trial_id", pa.string(), nullable=nullable),
              pa.field("v", pa.float64(), nullable=False)]
    pq.write_table(pa.table({"trial_id": ids, "v": np.arange(200.0)}, pa.schema(fields)),
                   path, compression="none", row_group_size=100)
    offset = pq.ParquetFile(path).metadata.row_group(0).column(0).data_page_offset
    _, end = read_struct(path.read_bytes(), offset)
    assert end - offset > 512
    _assert_iter_trials_equal_pyarrow(path)
    if not nullable:  # (nullable: the definition levels are looked for in the first read's
        # bytes, which are all header; plainparquet currently falls back - slower, correct)
        assert (spy.fast, spy.not_plain) == (2, 0)
        _assert_fast_equals_pyarrow(path)


def test_page_checksums_are_ignored(tmp_path):
    path = tmp_path / "crc.parquet"
    pq.write_table(pa.table({"trial_id": ["a"] * 3000, "v": np.arange(3000.0)}), path,
                   compression="none", write_page_checksum=True, data_page_size=1024)
    assert 4 in _pages(path, 0, 1)[0]  # the header carries a crc
    _assert_fast_equals_pyarrow(path)


# -- outside the subset: NotPlain / no plan, and tableio falls back to pyarrow ----------------

def _small_trials_table(n=3000, seed=0, x2=None) -> pa.Table:
    tables = [_trial(f"t{i}", n, seed=seed + i) for i in range(2)]
    table = pa.concat_tables(tables)
    if x2 is not None:
        table = table.set_column(table.schema.get_field_index("x2"), "x2", x2)
    return table


def _write_with(path, table, **options):
    options = {"compression": "none", "use_dictionary": list(schema.PER_TRIAL),
               "row_group_size": 3000, **options}
    pq.write_table(table, path, **options)
    return path


def _partial_nulls(n=6000):
    values = np.arange(n, dtype=np.float64)
    return pa.array(values, mask=np.arange(n) % 5 == 0)


@pytest.mark.parametrize(("case", "options"), [
    ("zstd", {"compression": "zstd"}),
    ("snappy", {"compression": "snappy"}),
    ("page_v2", {"data_page_version": "2.0"}),
    ("page_v2_plain", {"data_page_version": "2.0", "use_dictionary": False}),
    ("strings_plain", {"use_dictionary": False}),
    ("partial_nulls", {}),
])
def test_not_plain_falls_back_to_pyarrow(tmp_path, spy, case, options):
    table = _small_trials_table(x2=_partial_nulls() if case == "partial_nulls" else None)
    path = _write_with(tmp_path / f"{case}.parquet", table, **options)
    pf = pq.ParquetFile(path, read_dictionary=list(STRINGS))
    plan = plainparquet.plan(pf, pf.schema_arrow.names, STRINGS)
    assert plan is not None  # the types are in the subset; the encoding is not
    fd = os.open(path, os.O_RDONLY)
    try:
        with pytest.raises(plainparquet.NotPlain):
            plainparquet.read_row_group(fd, pf.metadata.row_group(0), plan)
    finally:
        os.close(fd)
    spy.not_plain = 0
    _assert_iter_trials_equal_pyarrow(path)
    _assert_iter_trials_equal_pyarrow(path, ["trial_id", "x2", "t"])
    assert spy.fast == 0 and spy.not_plain == 4


@pytest.mark.parametrize("null_first", [False, True])
def test_pages_entirely_null_and_pages_entirely_present_in_one_chunk(tmp_path, spy,
                                                                      null_first):
    # x2 of row group 0 has 100-value pages, the first 25 present and the last 5 null (or
    # the reverse): every page is all-or-none, the chunk is not. Row group 1 is all null.
    n = 6000
    rows = np.arange(n)
    x2 = pa.array(rows.astype(np.float64), mask=(rows < 2500) if null_first else rows >= 2500)
    if PYARROW_MAJOR >= 20:  # max_rows_per_page: pages of exactly 100 rows
        path = _write_with(tmp_path / "p.parquet", _small_trials_table(x2=x2),
                           max_rows_per_page=100)
        pages = _pages(path, 0, _column_index(path, "x2"))
        assert [p[5][1] for p in pages if p[1] == 0] == [100] * 30
    else:  # older pyarrow cuts a page after a write batch once it holds data_page_size bytes
        path = _write_with(tmp_path / "p.parquet", _small_trials_table(x2=x2),
                           write_batch_size=100, data_page_size=1)
        assert len(_pages(path, 0, _column_index(path, "x2"))) > 1
    _assert_iter_trials_equal_pyarrow(path)
    assert (spy.fast, spy.not_plain) == (1, 1)


@pytest.mark.parametrize(("name", "column"), [
    ("timestamp", pa.array(np.arange(6000) * 10**6, pa.timestamp("us"))),
    ("timestamp_tz", pa.array(np.arange(6000) * 10**6, pa.timestamp("ms", tz="UTC"))),
    ("date", pa.array(np.arange(6000, dtype=np.int32), pa.date32())),
    ("duration", pa.array(np.arange(6000), pa.duration("s"))),
    ("int16", pa.array(np.arange(6000, dtype=np.int16))),
    ("uint32", pa.array(np.arange(6000, dtype=np.uint32))),
    ("bool", pa.array(np.arange(6000) % 2 == 0)),
    ("string_not_dictionary_read", pa.array(["é"] * 6000)),
    ("binary", pa.array([b"\x00\xff"] * 6000)),
    ("decimal", pa.array([decimal.Decimal("1.25")] * 6000, pa.decimal128(10, 2))),
    ("list", pa.array([[1.0, 2.0]] * 6000)),
    ("struct", pa.array([{"a": 1.0}] * 6000)),
])
def test_types_outside_the_subset_have_no_plan(tmp_path, spy, name, column):
    table = _small_trials_table().append_column("extra", column)
    path = _write_with(tmp_path / f"{name}.parquet", table)
    pf = pq.ParquetFile(path, read_dictionary=list(STRINGS))
    assert plainparquet.plan(pf, pf.schema_arrow.names, STRINGS) is None
    assert plainparquet.plan(pf, ["trial_id", "extra"], STRINGS) is None
    assert plainparquet.plan(pf, ["trial_id", "x1"], STRINGS) is not None
    _assert_iter_trials_equal_pyarrow(path)
    assert spy.fast == spy.not_plain == 0
    _assert_iter_trials_equal_pyarrow(path, ["trial_id", "x1"])
    assert spy.fast == 2


def test_plan_of_a_missing_column_is_none(trials_path):
    pf = pq.ParquetFile(trials_path, read_dictionary=list(STRINGS))
    assert plainparquet.plan(pf, ["trial_id", "nope"], STRINGS) is None


def test_non_utf8_string_dictionary_falls_back(tmp_path, spy):
    path = tmp_path / "latin1.parquet"
    axis = pa.StringArray.from_buffers(  # not validated: "\xe9" alone is not UTF-8
        2, pa.py_buffer(np.array([0, 1, 2], np.int32)), pa.py_buffer(b"\xe9x"))
    table = pa.table({"trial_id": ["a", "a"], "axis": axis, "v": [1.0, 2.0]})
    pq.write_table(table, path, compression="none")
    with pytest.raises(plainparquet.NotPlain):
        _fast_row_groups(path)
    source = tableio.open_source(path)
    (got,) = source.iter_trials()
    assert got.equals(pq.ParquetFile(path, read_dictionary=list(STRINGS)).read())
    assert spy.not_plain == 2  # _fast_row_groups, then iter_trials


def test_string_dictionary_too_large_falls_back(tmp_path, spy):
    path = tmp_path / "big.parquet"
    n = 6000
    table = pa.table({"trial_id": ["a"] * n, "axis": [f"{i:05d}" for i in range(n)],
                      "v": np.arange(n, dtype=np.float64)})
    pq.write_table(table, path, compression="none", dictionary_pagesize_limit=1 << 20)
    assert _pages(path, 0, 1)[0][7][1] == n  # one dictionary of 6000 strings
    _assert_iter_trials_equal_pyarrow(path)
    assert spy.not_plain == 1


def test_one_trial_across_fast_and_fallback_row_groups(tmp_path, spy):
    # Row group 0 is read by plainparquet, row group 1 (x2 partly null) by pyarrow; the
    # two halves of the trial must concatenate into one table.
    n = 3000
    first = _trial("same", n, seed=1)
    second = _trial("same", n, seed=2)
    x2 = second.column("x2").combine_chunks()
    second = second.set_column(second.schema.get_field_index("x2"), "x2",
                               pa.array(x2.to_numpy(), mask=np.arange(n) == 17))
    path = _write_trials(tmp_path / "split.parquet", [first, second])
    (table,) = _assert_iter_trials_equal_pyarrow(path)
    assert table.num_rows == 2 * n
    assert (spy.fast, spy.not_plain) == (1, 1)


def test_corrupt_page_header_is_an_input_error(tmp_path):
    # A page header damaged into deeply nested structs: pyarrow reports "Couldn't
    # deserialize thrift" (OSError -> InputError); the fast path must fall back to it.
    path = _write_with(tmp_path / "corrupt.parquet", _small_trials_table())
    meta = pq.ParquetFile(path).metadata.row_group(0).column(_column_index(path, "x1"))
    with open(path, "r+b") as fh:
        fh.seek(meta.data_page_offset)
        fh.write(b"\x1c" * 600)
    with pytest.raises(InputError):
        list(tableio.open_source(path).iter_trials(["trial_id", "x1"]))


# -- property: random floats, pages and row groups --------------------------------------------

_SPECIAL_BITS = [0x7FF8000000000000, 0xFFF8000000000000, 0x7FF0000000000001,  # NaNs (quiet,
                 0x7FF4000000000000, 0xFFFFFFFFFFFFFFFF, 0x7FF0000000000000,  # signalling,
                 0xFFF0000000000000, 0x8000000000000000, 0x0000000000000001,  # payloads),
                 0x7FEFFFFFFFFFFFFF]                                          # inf, -0, ...

_bits = st.one_of(
    st.floats(allow_nan=True, allow_infinity=True).map(
        lambda x: int(np.array(x, np.float64).view(np.uint64))),
    st.integers(0, 2**64 - 1),
    st.sampled_from(_SPECIAL_BITS),
)
_mode = st.sampled_from(["required", "present", "null"])


def _bit_pattern(seed: int, kind: str, n: int, specials: list[tuple[int, int]]) -> np.ndarray:
    """``n`` float64 bit patterns: uniformly random bits (NaNs with payloads included),
    normal floats, or a few values (so that a dictionary holds); then ``specials``."""
    rng = np.random.default_rng(seed)
    if kind == "bits":
        bits = rng.integers(0, 2**64, n, dtype=np.uint64)
    elif kind == "normal":
        bits = rng.normal(size=n).view(np.uint64)
    else:
        bits = rng.choice(np.array(_SPECIAL_BITS + [0, 0x3FF0000000000000], np.uint64), n)
    for i, value in specials:
        bits[i % n] = value
    return bits


def _same_bits(got: pa.ChunkedArray, expected: pa.ChunkedArray) -> bool:
    if got.type != expected.type or got.null_count != expected.null_count:
        return False
    if len(got) != len(expected):
        return False
    if got.null_count:
        return got.null_count == len(got)
    a, b = got.combine_chunks(), expected.combine_chunks()
    bits = [np.frombuffer(x.buffers()[1], np.uint64, len(x), x.offset) for x in (a, b)]
    return np.array_equal(bits[0], bits[1])


@settings(max_examples=30, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(
    n=st.integers(1, 2000),
    columns=st.lists(st.tuples(st.integers(0, 2**32 - 1),
                               st.sampled_from(["bits", "normal", "few"]),
                               _mode, st.booleans()), min_size=1, max_size=3),
    specials=st.lists(st.tuples(st.integers(0, 2999), _bits), max_size=20),
    row_group_size=st.integers(1, 2000),
    page_size=st.integers(64, 4096),
    batch_size=st.integers(4, 512),
)
def test_property_random_floats_read_bit_for_bit(n, columns, specials, row_group_size,
                                                 page_size, batch_size):
    fields, arrays, dictionary, written = [], [], [], []
    for j, (seed, kind, mode, use_dictionary) in enumerate(columns):
        bits = _bit_pattern(seed, kind, n, specials)
        written.append(bits)
        name = f"c{j}"
        if mode == "null":
            fields.append(pa.field(name, pa.float64()))
            arrays.append(pa.nulls(n, pa.float64()))
        else:
            fields.append(pa.field(name, pa.float64(), nullable=mode == "present"))
            arrays.append(pa.Array.from_buffers(pa.float64(), n, [None, pa.py_buffer(bits)]))
        if use_dictionary:
            dictionary.append(name)
    table = pa.Table.from_arrays(arrays, schema=pa.schema(fields))
    with tempfile.TemporaryDirectory() as folder:
        path = Path(folder) / "p.parquet"
        pq.write_table(table, path, compression="none", use_dictionary=dictionary or False,
                       row_group_size=row_group_size, data_page_size=page_size,
                       write_batch_size=batch_size, dictionary_pagesize_limit=page_size)
        got = _fast_row_groups(path, dictionary=[])
        expected = _pyarrow_row_groups(path, dictionary=[])
    assert len(got) == len(expected) == -(-n // row_group_size)
    for g, e in zip(got, expected, strict=True):
        assert g.schema.equals(e.schema, check_metadata=True)
        for name in g.column_names:
            assert _same_bits(g.column(name), e.column(name)), name
    whole = pa.concat_tables(got)
    for j, (_, _, mode, use_dictionary) in enumerate(columns):
        column = whole.column(j).combine_chunks()
        if mode == "null":
            assert column.null_count == n
        elif not use_dictionary:  # PLAIN pages hold the very bits written
            read = np.frombuffer(column.buffers()[1], np.uint64, n, column.offset)
            np.testing.assert_array_equal(read, written[j])


# -- end to end: dsest estimate with and without the fast path --------------------------------

def _estimate(src, dest):
    count = estimate_file(src, dest, EstimateConfig(), "dsest estimate test")
    table = pq.read_table(dest)
    prov = provenance.decode(table.schema.metadata)
    for step in prov["steps"]:
        step.pop("created_utc")
    return count, table.replace_schema_metadata(None), prov


def test_estimate_same_results_with_and_without_the_fast_path(tmp_path, monkeypatch):
    trials = [
        _trial("a", 4000, seed=1),
        _trial("b", 4000, seed=2, axis="y", delay_s=0.16, k0=120.0, repeat=2),
        _trial("c", 3000, seed=3, k0=None, repeat=None, reference=False),
        _trial("d", 2500, seed=4, delay_s=0.0),
    ]
    src = _write_trials(tmp_path / "trials.parquet", trials)
    spy = _Spy(monkeypatch)
    fast = _estimate(src, tmp_path / "fast.parquet")
    assert (spy.fast, spy.not_plain) == (4, 0)

    monkeypatch.setattr(plainparquet, "plan", lambda *args, **kwargs: None)
    slow = _estimate(src, tmp_path / "slow.parquet")
    assert (spy.fast, spy.not_plain) == (4, 0)  # no fast-path read the second time

    assert fast[0] == slow[0] == 4
    assert fast[1].num_rows >= 4 * 3
    assert fast[1].schema.equals(slow[1].schema)
    assert fast[1].to_pylist() == slow[1].to_pylist()
    assert fast[2] == slow[2]
