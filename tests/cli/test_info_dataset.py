"""``dsest info`` on a dataset (a folder or glob of trials, results or tracks files):
the summary in text and JSON, mixed with file arguments, and a file that cannot be read."""

import json

import pytest
from click.testing import CliRunner

from dsest.cli.main import cli
from dsest.jobs.info_dataset import describe_dataset
from tests.jobs.studies import estimated_study

FILES = [
    "subject=S01/session=1/trials.parquet",
    "subject=S01/session=2/trials.parquet",
    "subject=S02/session=1/trials.parquet",
    "subject=S02/session=2/trials.parquet",
]


def run(*args):
    return CliRunner().invoke(cli, [str(a) for a in args])


@pytest.fixture(scope="module")
def study(tmp_path_factory):
    return estimated_study(tmp_path_factory.mktemp("info-dataset"), subjects=2, sessions=2, n=300)


def test_text_summary_of_a_study(study):
    root, _ = study
    r = run("info", f"{root}/")
    assert r.exit_code == 0, r.output
    lines = r.stdout.splitlines()
    assert lines[0] == f"{root}/: dataset, 4 files under {root}"
    out = r.stdout
    assert "partition keys  2" in out
    assert "subject  string  2       S01, S02" in out
    assert "session  int64   2       1, 2" in out
    assert "trials  4      8       2400" in out  # kind, files, trials, rows
    for f in FILES:
        assert f"{f}  trials  2       600" in out
    assert "problems" not in out


def test_json_and_files_mixed(study):
    root, results = study
    one = results / FILES[0]
    r = run("info", "--json", root, results, one)
    assert r.exit_code == 0, r.output
    doc = json.loads(r.stdout)
    assert [f["name"] for f in doc["files"]] == [str(one)]
    trials, res = doc["datasets"]
    assert trials["files"] == 4 and trials["problems"] == 0
    assert trials["keys"] == [
        {
            "name": "subject",
            "type": "string",
            "distinct": 2,
            "first_values": ["S01", "S02"],
            "nulls": 0,
        },
        {"name": "session", "type": "int64", "distinct": 2, "first_values": [1, 2], "nulls": 0},
    ]
    assert trials["kinds"] == [{"kind": "trials", "files": 4, "trials": 8, "rows": 2400}]
    assert [e["path"] for e in trials["entries"]] == FILES
    assert res["kinds"] == [{"kind": "results", "files": 4, "trials": 8, "rows": 24}]
    assert run("info", "--json", one).stdout.startswith('{\n "files"')  # files: unchanged
    assert "datasets" not in json.loads(run("info", "--json", one).stdout)


def test_a_glob(study):
    root, _ = study
    info = describe_dataset(f"{root}/subject=S02/**/*.parquet")
    assert info.files == 2 and [k.name for k in info.keys] == ["session"]


def test_an_unreadable_file_is_a_problem_not_an_abort(study, tmp_path):
    root, _ = study
    import shutil

    copy = tmp_path / "study"
    shutil.copytree(root, copy)
    bad = copy / "subject=S03" / "session=1"
    bad.mkdir(parents=True)
    (bad / "trials.parquet").write_bytes(b"not a table")
    r = run("info", copy)
    assert r.exit_code == 3
    assert "subject=S03/session=1/trials.parquet  unreadable  -       -" in r.stdout
    assert "problems  1 file could not be read" in r.stdout
    assert "unknown magic bytes" in r.stdout
    assert "subject=S02/session=2/trials.parquet  trials" in r.stdout  # the others listed
    assert "1 of 5 files could not be read" in r.stderr
    r = run("info", "--json", copy)
    assert r.exit_code == 3
    doc = json.loads(r.stdout)["datasets"][0]
    assert doc["problems"] == 1
    assert doc["entries"][-1]["kind"] == "unreadable" and doc["entries"][-1]["problem"]


def test_an_empty_folder_exits_3(tmp_path):
    r = run("info", tmp_path)
    assert r.exit_code == 3 and "no table files" in r.stderr


def test_counts_from_the_footer_equal_those_of_the_trial_ids(study, tmp_path):
    """A file of one trial per row group is counted from its footer; the same trials
    re-written with several per row group (no per-trial statistics to go by) are counted
    from the trial_id column: the same numbers."""
    import pyarrow.parquet as pq

    root, _ = study
    table = pq.read_table(root / FILES[0])
    flat = tmp_path / "flat"
    (flat / "a=1").mkdir(parents=True)
    (flat / "a=2").mkdir()
    pq.write_table(table, flat / "a=1" / "trials.parquet")  # one row group, two trials
    (flat / "a=2" / "trials.parquet").write_bytes((root / FILES[0]).read_bytes())
    entries = {e.path: e for e in describe_dataset(str(flat)).entries}
    assert pq.ParquetFile(flat / "a=1" / "trials.parquet").metadata.num_row_groups == 1
    assert (entries["a=1/trials.parquet"].trials, entries["a=1/trials.parquet"].rows) == (2, 600)
    assert (entries["a=2/trials.parquet"].trials, entries["a=2/trials.parquet"].rows) == (2, 600)
