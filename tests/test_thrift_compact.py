"""The Thrift compact-protocol decoder (dsest.thrift_compact) on hand-built bytes and on
real Parquet page headers."""

import struct

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq
import pytest

from dsest.thrift_compact import ThriftError, read_struct, read_varint

# A struct holding every compact type, byte by byte (field header = delta << 4 | type).
STRUCT = b"".join([
    b"\x15\x05",                          # 1: i32 -3 (zigzag 5)
    b"\x16\xff\xff\xff\xff\xff\x3f",      # 2: i64 -2**40 (zigzag 2**41 - 1, six varint bytes)
    b"\x1c",                              # 3: struct {
    b"\x15\x0e",                          #      1: i32 7
    b"\x48\x02hi",                        #      5: binary b"hi" (delta 4)
    b"\x00",                              #    }
    b"\x18\x03\xff\x00\x80",              # 4: binary b"\xff\x00\x80"
    b"\x11",                              # 5: bool true (value in the type nibble)
    b"\x12",                              # 6: bool false
    b"\x19\x35\x02\x01\x04",              # 7: list<i32> [1, -1, 2] (short form: size 3)
    b"\x19\xf4\x14" + bytes(range(0, 40, 2)),  # 8: list<i16> of 20 (long form: size varint)
    b"\x1b\x02\x85\x01a\x02\x01b\x01",    # 9: map<binary, i32> {b"a": 1, b"b": -1}
    b"\x05\xc8\x01\x0a",                  # 100: i32 5 (long-form field id: zigzag 200)
    b"\x13\xff",                          # 101: byte -1 (delta 1 from the long-form id)
    b"\x17" + struct.pack("<d", -1.5),    # 102: double -1.5
    b"\x19\x31\x01\x02\x01",              # 103: list<bool> [True, False, True]
    b"\x1b\x00",                          # 104: empty map (no key/value type byte)
    b"\x1a\x24\x02\x04",                  # 105: set<i16> [1, 2]
    b"\x04\x01\x7f",                      # -1: i16 -64 (long-form negative field id)
    b"\x00",                              # stop
])

EXPECTED = {
    1: -3,
    2: -2**40,
    3: {1: 7, 5: b"hi"},
    4: b"\xff\x00\x80",
    5: True,
    6: False,
    7: [1, -1, 2],
    8: list(range(20)),
    9: {b"a": 1, b"b": -1},
    100: 5,
    101: -1,
    102: -1.5,
    103: [True, False, True],
    104: {},
    105: [1, 2],
    -1: -64,
}


def test_struct_with_every_type():
    fields, end = read_struct(STRUCT)
    assert fields == EXPECTED
    assert end == len(STRUCT)
    assert type(fields[5]) is bool and type(fields[103][0]) is bool


def test_struct_at_an_offset_and_followed_by_other_bytes():
    fields, end = read_struct(b"junk" + STRUCT + b"trailing", 4)
    assert fields == EXPECTED and end == 4 + len(STRUCT)


def test_empty_struct():
    assert read_struct(b"\x00") == ({}, 1)


def test_field_ids_after_a_nested_struct_continue_from_the_outer_struct():
    # outer field 2 (struct with field 10), then delta 1 -> outer field 3, not 11
    fields, _ = read_struct(b"\x2c\xa5\x02\x00\x15\x04\x00")
    assert fields == {2: {10: 1}, 3: 2}


@pytest.mark.parametrize(("data", "value"), [
    (b"\x00", 0), (b"\x7f", 127), (b"\x96\x01", 150), (b"\xff\xff\xff\xff\x0f", 2**32 - 1),
    (b"\xff" * 9 + b"\x01", 2**64 - 1),
])
def test_read_varint(data, value):
    assert read_varint(data + b"\xaa", 0) == (value, len(data))


def test_varint_too_long():
    with pytest.raises(ThriftError):
        read_varint(b"\x80" * 11 + b"\x01", 0)


@pytest.mark.parametrize("cut", range(len(STRUCT)))
def test_every_truncation_raises_thrift_error(cut):
    with pytest.raises(ThriftError):
        read_struct(STRUCT[:cut])


@pytest.mark.parametrize("data", [
    b"\x1d\x00",              # field type 13 does not exist
    b"\x19\x3d\x00\x00\x00",  # list of type 13
    b"\x1b\x01\xd5\x00\x00",  # map with key type 13
    b"\x19\x20\x00",          # list of STOP elements
])
def test_unknown_types_raise_thrift_error(data):
    with pytest.raises(ThriftError):
        read_struct(data)


@pytest.mark.parametrize("data", [
    b"\x19\xf5\xff\xff\xff\xff\x0f",  # list claiming 2**32 - 1 i32s, none present
    b"\x1b\xff\xff\xff\x7f\x55",      # map claiming 2**28 - 1 entries, none present
])
def test_huge_declared_sizes_fail_fast(data):
    with pytest.raises(ThriftError):
        read_struct(data)


@pytest.mark.parametrize("data", [
    b"\x1c" * 5000,                    # struct in struct in struct ...
    b"\x19" + b"\x19" * 5000,          # list of one list of one list ...
    b"\x1a" + b"\x1a" * 5000,          # set of one set ...
    b"\x1b" + b"\x01\xbb" * 3000,      # map whose one key is a map whose one key ...
    b"\x19" + b"\x1c\x1c" * 3000,      # list of structs of structs ...
], ids=["struct", "list", "set", "map", "list_of_structs"])
def test_deeply_nested_garbage_raises_thrift_error(data):
    # Bytes like a corrupted page header can nest without end. The docstring promises
    # ThriftError for malformed input (plainparquet relies on it to fall back to pyarrow);
    # a RecursionError escapes every caller's handler.
    with pytest.raises(ThriftError):
        read_struct(data)


def test_moderate_nesting_is_fine():
    data = b"\x1c" * 20 + b"\x00" * 21
    fields, end = read_struct(data)
    assert end == len(data)
    for _ in range(20):
        (fields,) = fields.values()
    assert fields == {}


# -- real Parquet page headers (parquet.thrift: PageHeader, DataPageHeader, ...) -------------

def _file(tmp_path, **options):
    path = tmp_path / "f.parquet"
    values = np.arange(1000, dtype=np.float64) * 0.5
    table = pa.table({
        "v": pa.array(values),
        "s": pa.array(["a", "bb", "a", "ccc"] * 250),
    }, schema=pa.schema([pa.field("v", pa.float64(), nullable=False),
                         pa.field("s", pa.string(), nullable=False)]))
    pq.write_table(table, path, compression="none", use_dictionary=["s"], **options)
    return path, values


def test_real_plain_data_page_header(tmp_path):
    path, values = _file(tmp_path)
    meta = pq.ParquetFile(path).metadata.row_group(0).column(0)
    data = path.read_bytes()
    header, size = read_struct(data, meta.data_page_offset)
    assert header[1] == 0                       # type DATA_PAGE
    assert header[2] == header[3] == 8000       # uncompressed == compressed page size
    page = header[5]                            # DataPageHeader
    assert page[1] == 1000                      # num_values
    assert page[2] == 0                         # encoding PLAIN
    assert page[3] == 3 and page[4] == 3        # definition / repetition levels RLE
    body = np.frombuffer(data, np.float64, 1000, size)
    np.testing.assert_array_equal(body, values)  # the page's values follow the header
    assert size + 8000 == meta.data_page_offset + meta.total_compressed_size


def test_real_dictionary_page_headers(tmp_path):
    path, _ = _file(tmp_path)
    meta = pq.ParquetFile(path).metadata.row_group(0).column(1)
    data = path.read_bytes()
    header, size = read_struct(data, meta.dictionary_page_offset)
    assert header[1] == 2                       # DICTIONARY_PAGE
    assert header[7][1] == 3                    # 3 distinct strings
    assert header[7][2] in (0, 2)               # PLAIN / PLAIN_DICTIONARY
    assert data[size:size + header[3]] == b"\x01\x00\x00\x00a\x02\x00\x00\x00bb" \
        b"\x03\x00\x00\x00ccc"
    assert size + header[3] == meta.data_page_offset
    header, _ = read_struct(data, meta.data_page_offset)
    assert header[1] == 0 and header[5][1] == 1000 and header[5][2] in (2, 8)


def test_real_data_page_v2_header(tmp_path):
    path, _ = _file(tmp_path, data_page_version="2.0")
    meta = pq.ParquetFile(path).metadata.row_group(0).column(0)
    header, _ = read_struct(path.read_bytes(), meta.data_page_offset)
    assert header[1] == 3                       # DATA_PAGE_V2
    page = header[8]                            # DataPageHeaderV2
    assert (page[1], page[2], page[3], page[4]) == (1000, 0, 1000, 0)
