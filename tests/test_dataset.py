"""dsest.dataset: finding a study's files under a folder or a glob, and their hive keys."""

from pathlib import Path, PurePosixPath

import pyarrow as pa
import pyarrow.dataset as pads
import pyarrow.parquet as pq
import pytest

from dsest import dataset
from dsest.errors import InputError


def _touch_table(path: Path, rows: int = 1) -> Path:
    path.parent.mkdir(parents=True, exist_ok=True)
    pq.write_table(pa.table({"x": pa.array(range(rows), pa.int64())}), path)
    return path


@pytest.fixture
def study(tmp_path):
    root = tmp_path / "study"
    for site, subject, session in [
        ("A", "S01", "1"),
        ("A", "S01", "2"),
        ("A", "S02", "10"),
        ("B", "S03", "1"),
    ]:
        _touch_table(
            root / f"site={site}" / f"subject={subject}" / f"session={session}" / "trials.parquet"
        )
    # Skipped: hidden and underscore files and folders, and files that are not tables.
    _touch_table(root / "site=A" / ".staging" / "trials.parquet")
    _touch_table(root / "_tmp" / "trials.parquet")
    _touch_table(root / "site=A" / "subject=S01" / "session=1" / ".trials.parquet.1.ab.tmp")
    (root / "site=A" / "notes.txt").write_text("not a table")
    (root / "site=A" / "subject=S01" / "_SUCCESS").write_text("")
    return root


def test_folder_files_sorted_with_typed_keys(study):
    ds = dataset.discover(study)
    rel = [f.relative.as_posix() for f in ds.files]
    assert rel == sorted(rel) and len(rel) == 4
    assert rel[0] == "site=A/subject=S01/session=1/trials.parquet"
    assert ds.keys == {"site": "string", "subject": "string", "session": "int64"}
    assert [ds.values(f) for f in ds.files][2] == {"site": "A", "subject": "S02", "session": 10}
    assert ds.key_fields() == [
        pa.field("site", pa.string()),
        pa.field("subject", pa.string()),
        pa.field("session", pa.int64()),
    ]
    assert ds.root == study and all(f.path.is_file() for f in ds.files)


def test_keys_agree_with_pyarrow_hive_partitioning(study):
    # pyarrow's own reading of the same paths (it types integers as int32).
    ours = dataset.discover(study)
    theirs = pads.dataset(
        [str(f.path) for f in ours.files],
        format="parquet",
        partitioning="hive",
        partition_base_dir=str(study),
    )
    got = {}
    for fragment in theirs.get_fragments():
        rel = PurePosixPath(Path(fragment.path).relative_to(study).as_posix())
        got[rel] = pads.get_partition_keys(fragment.partition_expression)
    assert {f.relative: ours.values(f) for f in ours.files} == got


def test_types_over_the_whole_dataset(tmp_path):
    root = tmp_path / "s"
    for level in ["delay=0.08/k=1", "delay=0.16/k=2", "delay=1/k=x"]:
        _touch_table(root / level / "t.parquet")
    ds = dataset.discover(root)
    # one non-integer makes the key float64; one non-number makes it a string
    assert ds.keys == {"delay": "float64", "k": "string"}
    assert [ds.values(f) for f in ds.files] == [
        {"delay": 0.08, "k": "1"},
        {"delay": 0.16, "k": "2"},
        {"delay": 1.0, "k": "x"},
    ]


def test_infer_type():
    assert dataset.infer_type(["1", "-2", "+30", "007"]) == "int64"
    assert dataset.infer_type(["1", "2.5", "1e3"]) == "float64"
    assert dataset.infer_type(["1", "nan"]) == "string"  # not a finite number
    assert dataset.infer_type(["1", "inf"]) == "string"
    assert dataset.infer_type([str(2**63)]) == "float64"  # beyond int64
    assert dataset.infer_type(["S01"]) == "string"
    assert dataset.infer_type([]) == "string"


def test_missing_and_null_keys_and_url_decoding(tmp_path):
    root = tmp_path / "s"
    _touch_table(root / "site=A" / "subject=S%2001" / "t.parquet")
    _touch_table(root / "site=__HIVE_DEFAULT_PARTITION__" / "subject=S02" / "t.parquet")
    _touch_table(root / "site=B" / "t.parquet")  # no subject level
    _touch_table(root / "2024" / "site=C" / "t.parquet")  # a plain folder level
    ds = dataset.discover(root)
    values = {f.relative.as_posix(): ds.values(f) for f in ds.files}
    assert values == {
        "2024/site=C/t.parquet": {"site": "C", "subject": None},
        "site=A/subject=S%2001/t.parquet": {"site": "A", "subject": "S 01"},
        "site=B/t.parquet": {"site": "B", "subject": None},
        "site=__HIVE_DEFAULT_PARTITION__/subject=S02/t.parquet": {"site": None, "subject": "S02"},
    }


def test_glob_root_and_keys(study):
    ds = dataset.discover(str(study / "site=A" / "**" / "*.parquet"))
    assert ds.root == study / "site=A"
    assert [f.relative.as_posix() for f in ds.files] == [
        "subject=S01/session=1/trials.parquet",
        "subject=S01/session=2/trials.parquet",
        "subject=S02/session=10/trials.parquet",
    ]
    # keys are read below the root: site=A is above it
    assert ds.keys == {"subject": "string", "session": "int64"}
    one = dataset.discover(str(study / "site=*" / "subject=S03" / "session=1" / "trials.*"))
    assert ds.root != one.root and one.root == study
    assert [one.values(f) for f in one.files] == [{"site": "B", "subject": "S03", "session": 1}]


def test_exclude_a_results_folder_inside_the_study(study):
    _touch_table(study / "results" / "site=A" / "trials.parquet")
    assert len(dataset.discover(study).files) == 5
    assert len(dataset.discover(study, exclude=[study / "results"]).files) == 4


@pytest.mark.parametrize(
    "layout, problem",
    [
        ("a=1/a=2/t.parquet", "the partition key 'a' appears twice"),
        ("=1/t.parquet", "empty key name"),
    ],
)
def test_bad_layouts_name_the_file(tmp_path, layout, problem):
    path = _touch_table(tmp_path / "s" / layout)
    with pytest.raises(InputError) as err:
        dataset.discover(tmp_path / "s")
    assert problem in str(err.value) and err.value.file == str(path)


def test_nothing_to_read(tmp_path):
    (tmp_path / "empty").mkdir()
    (tmp_path / "empty" / "notes.txt").write_text("x")
    with pytest.raises(InputError, match="no table files") as err:
        dataset.discover(tmp_path / "empty")
    assert err.value.file == str(tmp_path / "empty")
    with pytest.raises(InputError, match="no files match this pattern"):
        dataset.discover(str(tmp_path / "empty" / "*.parquet"))
    with pytest.raises(InputError, match="no such folder"):
        dataset.discover(tmp_path / "missing")


def test_is_dataset(study, tmp_path):
    file = next(study.rglob("trials.parquet"))
    assert dataset.is_dataset(study) and dataset.is_dataset(f"{tmp_path}/missing/")
    assert dataset.is_dataset(str(study / "**" / "*.parquet"))
    assert not dataset.is_dataset(file) and not dataset.is_dataset("-")
    assert not dataset.is_dataset(tmp_path / "missing.parquet")
    odd = _touch_table(tmp_path / "odd[1].parquet")  # an existing file is a file
    assert not dataset.is_dataset(odd)


def test_with_keys_puts_typed_constant_columns_in_front():
    table = pa.table({"k_hat": [1.0, 2.0, 3.0]}).replace_schema_metadata({"dsest": "{}"})
    fields = [
        dataset.key_field("subject", "string"),
        dataset.key_field("session", "int64"),
        dataset.key_field("delay", "float64"),
    ]
    keyed = dataset.with_keys(table, fields, {"subject": "S01", "session": None, "delay": 0.5})
    assert keyed.column_names == ["subject", "session", "delay", "k_hat"]
    assert keyed.schema.field("session").type == pa.int64()
    assert keyed.to_pydict() == {
        "subject": ["S01"] * 3,
        "session": [None] * 3,
        "delay": [0.5] * 3,
        "k_hat": [1.0, 2.0, 3.0],
    }
    assert keyed.schema.metadata == {b"dsest": b"{}"}


@pytest.mark.parametrize(
    ("value", "kind"),
    [
        (None, "string"),
        ("S01", "string"),
        (3, "int64"),
        (-2, "int64"),
        (0.1, "float64"),
        (1e-07, "float64"),
        (2.0, "float64"),
    ],
)
def test_value_text_is_what_typed_value_reads_back(value, kind):
    from dsest.dataset import typed_value, value_text

    assert typed_value(value_text(value), kind) == value
