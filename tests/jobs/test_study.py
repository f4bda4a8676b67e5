"""dsest.jobs.study: a study estimated into a results dataset, incrementally, on any engine."""

import json
import os
import shutil
import subprocess
import sys
import time
from pathlib import Path

import polars as pl
import pyarrow as pa
import pyarrow.dataset as pads
import pyarrow.parquet as pq
import pytest
from distributed import LocalCluster

import dsest
from dsest import provenance, publish
from dsest.engine import EngineSpec
from dsest.errors import ConfigError, InputError
from dsest.jobs.context import JobContext
from dsest.jobs.estimate import EstimateConfig, estimate_file
from dsest.jobs.study import PARTITION_KEY, estimate_study, read_record
from tests.jobs.studies import CONDITIONS, session_path, write_session, write_study

CONFIG = EstimateConfig()
COMMAND = "dsest estimate study -o results"
KEYS = ["subject", "session"]


def ipc_bytes(table: pa.Table) -> bytes:
    """The table's columns as Arrow IPC bytes, without metadata: equal bytes, equal bits."""
    table = table.replace_schema_metadata(None).combine_chunks()
    sink = pa.BufferOutputStream()
    with pa.ipc.new_stream(sink, table.schema) as writer:
        writer.write_table(table)
    return sink.getvalue().to_pybytes()


def partitions(out) -> dict[str, bytes]:
    """Every results partition under ``out`` (relative path -> its bits)."""
    return {
        p.relative_to(out).as_posix(): ipc_bytes(pq.read_table(p))
        for p in sorted(out.rglob("*.parquet"))
    }


def single_file_results(trials, tmp_path) -> pa.Table:
    """What ``dsest estimate FILE -o results.parquet`` writes for one file."""
    dest = tmp_path / f"single-{os.getpid()}-{time.monotonic_ns()}.parquet"
    estimate_file(trials, dest, CONFIG, JobContext(COMMAND))
    return pq.read_table(dest)


@pytest.fixture(scope="module")
def big_study(tmp_path_factory):
    root = tmp_path_factory.mktemp("big") / "study"
    write_study(root, subjects=20, sessions=10)
    return root


@pytest.fixture(scope="module")
def cluster():
    with LocalCluster(
        n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None
    ) as c:
        yield c


@pytest.mark.slow
def test_200_sessions_local_and_dask_are_identical_and_incremental(big_study, cluster, tmp_path):
    assert len(list(big_study.rglob("*.parquet"))) == 200
    local = estimate_study(
        big_study,
        tmp_path / "local",
        CONFIG,
        JobContext(COMMAND),
        EngineSpec(jobs=2),
    )
    assert (local.files, local.estimated, local.skipped, local.trials) == (200, 200, 0, 400)
    address = cluster.scheduler_address.replace("tcp://", "dask://")
    dask = estimate_study(
        big_study,
        tmp_path / "dask",
        CONFIG,
        JobContext(COMMAND),
        EngineSpec(scheduler=address),
    )
    assert (dask.estimated, dask.trials) == (200, 400)
    by_local, by_dask = partitions(tmp_path / "local"), partitions(tmp_path / "dask")
    assert len(by_local) == 200 and by_local == by_dask  # bit for bit
    # Each partition is what `dsest estimate FILE` gives for its file, keys in front.
    for subject, session in [(1, 1), (7, 4), (20, 10)]:
        trials = session_path(big_study, subject, session)
        rel = trials.relative_to(big_study).as_posix()
        part = pq.read_table(tmp_path / "local" / rel)
        assert part.column_names[:2] == KEYS
        assert set(part.column("subject").to_pylist()) == {f"S{subject:02d}"}
        assert set(part.column("session").to_pylist()) == {session}
        assert ipc_bytes(part.drop_columns(KEYS)) == ipc_bytes(
            single_file_results(trials, tmp_path)
        )

    # One more session: only it is estimated.
    write_session(big_study, 21, 1)
    start = time.perf_counter()
    again = estimate_study(
        big_study,
        tmp_path / "local",
        CONFIG,
        JobContext(COMMAND),
        EngineSpec(jobs=2),
    )
    seconds = time.perf_counter() - start
    assert (again.files, again.estimated, again.skipped) == (201, 1, 200)
    print(
        f"\nadding one session to 200: {seconds:.2f} s for the rerun "
        f"(first batch {local.seconds:.2f} s, dask {dask.seconds:.2f} s)"
    )
    after = partitions(tmp_path / "local")
    assert {k: v for k, v in after.items() if k in by_local} == by_local
    assert set(after) - set(by_local) == {"subject=S21/session=1/trials.parquet"}


@pytest.fixture
def study(tmp_path):
    root = tmp_path / "study"
    write_study(root, subjects=2, sessions=2)
    return root


def _run(study, out, config=CONFIG, warn=None, **kwargs):
    return estimate_study(study, out, config, JobContext(COMMAND, warn=warn), **kwargs)


def _stamps(out):
    return {
        p.relative_to(out).as_posix(): (os.stat(p).st_ino, os.stat(p).st_mtime_ns)
        for p in out.rglob("*.parquet")
    }


def test_results_dataset_layout_types_and_records(study, tmp_path):
    out = tmp_path / "results"
    summary = _run(study, out)
    assert (summary.files, summary.estimated, summary.trials) == (4, 4, 8)
    names = sorted(p.relative_to(out).as_posix() for p in out.rglob("*") if p.is_file())
    assert names == [f"subject=S0{s}/session={k}/trials.parquet" for s in (1, 2) for k in (1, 2)]
    # Readable as one dataset by pyarrow and by polars (hive), keys typed and in front.
    table = pads.dataset(out, format="parquet").to_table()
    assert table.num_rows == 4 * len(CONDITIONS) * len(CONFIG.methods)
    assert table.schema.field("subject").type == pa.string()
    assert table.schema.field("session").type == pa.int64()
    frame = pl.read_parquet(str(out / "**" / "*.parquet"), hive_partitioning=True)
    assert frame.columns[:3] == ["subject", "session", "trial_id"]
    assert frame.group_by(KEYS).len().height == 4
    # Each partition records what made it.
    trials = session_path(study, 2, 1)
    part = out / "subject=S02" / "session=1" / "trials.parquet"
    record = read_record(part)
    assert record == {
        "version": 1,
        "dsest_version": dsest.__version__,
        "trials": 2,
        "job": "estimate",
        "input": {
            "path": "subject=S02/session=1/trials.parquet",
            "sha256": provenance.sha256_file(trials),
        },
        "options": {
            "methods": list(CONFIG.methods),
            "eps_m": CONFIG.eps_m,
            "offsets": "start",
            "ci_level": CONFIG.ci_level,
        },
        "keys": [["subject", "string", "S02"], ["session", "int64", 1]],
    }
    prov = json.loads(pq.read_metadata(part).metadata[b"dsest"])
    assert prov["steps"][-1]["command"] == COMMAND
    assert prov["steps"][-1]["inputs"] == [
        {"path": str(trials), "sha256": record["input"]["sha256"]}
    ]


def test_rerun_skips_what_is_up_to_date(study, tmp_path):
    out = tmp_path / "results"
    _run(study, out)
    before = _stamps(out)
    again = _run(study, out, engine=EngineSpec(jobs=2))  # jobs is not an option of the results
    assert (again.estimated, again.skipped, again.trials) == (0, 4, 8)
    assert _stamps(out) == before  # not rewritten
    # The same bytes with a new modification time: still up to date (content hash).
    trials = session_path(study, 1, 2)
    data = trials.read_bytes()
    trials.write_bytes(data)
    assert _run(study, out).skipped == 4


def test_what_changed_is_estimated_again(study, tmp_path):
    out = tmp_path / "results"
    _run(study, out)
    bits = partitions(out)
    write_session(study, 1, 2, n=1300)  # new content for one session
    redo = _run(study, out)
    assert (redo.estimated, redo.skipped) == (1, 3)
    now = partitions(out)
    changed = {k for k in bits if now[k] != bits[k]}
    assert changed == {"subject=S01/session=2/trials.parquet"}
    # A deleted partition is made again; a damaged one (no partition record to read) is
    # refused, named, until it is removed: dsest replaces only its own results files.
    (out / "subject=S02" / "session=2" / "trials.parquet").unlink()
    damaged = out / "subject=S02" / "session=1" / "trials.parquet"
    damaged.write_bytes(damaged.read_bytes()[:100])
    with pytest.raises(ConfigError, match="no partition record") as refused:
        _run(study, out)
    assert str(damaged) in str(refused.value) and len(damaged.read_bytes()) == 100
    damaged.unlink()
    stamps = _stamps(out)
    redo = _run(study, out)
    assert (redo.estimated, redo.skipped) == (2, 2)
    assert partitions(out) == now
    assert all(
        _stamps(out)[k] == stamps[k] for k in stamps if not k.startswith("subject=S02/session=1")
    )


def test_options_force_and_version_redo_everything(study, tmp_path, monkeypatch):
    out = tmp_path / "results"
    _run(study, out)
    nwls = EstimateConfig(methods=("nwls",))
    redo = _run(study, out, config=nwls)
    assert redo.estimated == 4
    frame = pl.read_parquet(str(out / "**" / "*.parquet"))
    assert frame["method"].unique().to_list() == ["nwls"]  # no mix of the two runs
    assert all(read_record(p)["options"]["methods"] == ["nwls"] for p in out.rglob("*.parquet"))
    assert _run(study, out, config=nwls).skipped == 4
    assert _run(study, out, config=nwls, force=True).estimated == 4
    monkeypatch.setattr(dsest, "__version__", "99.0")
    assert _run(study, out, config=nwls).estimated == 4


def test_a_bad_file_is_named_and_the_others_go_on(study, tmp_path):
    out = tmp_path / "results"
    _run(study, out)
    kept = (out / "subject=S01" / "session=2" / "trials.parquet").read_bytes()
    bad = session_path(study, 1, 2)
    bad.write_bytes(b"PAR1 this is not a parquet file")
    write_session(study, 3, 1)
    errors = []
    with pytest.raises(InputError) as err:
        _run(study, out, error=errors.append)
    assert err.value.file == str(study)
    assert "1 of 5 input files failed" in err.value.problem and "other 4" in err.value.problem
    assert len(errors) == 1 and errors[0].startswith(str(bad))
    # the new session was estimated; the bad one's old results are left as they were
    assert (out / "subject=S03" / "session=1" / "trials.parquet").exists()
    assert (out / "subject=S01" / "session=2" / "trials.parquet").read_bytes() == kept


def test_a_bad_trial_names_file_and_trial(study, tmp_path):
    table = pq.read_table(session_path(study, 2, 2))
    f1 = table.column("f1").to_numpy().copy()
    f1[5] = float("nan")
    pq.write_table(
        table.set_column(table.schema.get_field_index("f1"), "f1", pa.array(f1)),
        session_path(study, 2, 2),
    )
    errors = []
    with pytest.raises(InputError):
        _run(study, tmp_path / "results", error=errors.append)
    (line,) = errors
    assert line.startswith(f"{session_path(study, 2, 2)}: trial 'c0'") and "f1" in line


def test_layout_errors_come_before_any_output(tmp_path):
    root = tmp_path / "study"
    write_session(root, 1, 1)
    clash = root / "method=ols" / "trials.parquet"
    clash.parent.mkdir()
    shutil.copy(session_path(root, 1, 1), clash)
    with pytest.raises(InputError, match="'method' is also a results column") as err:
        _run(root, tmp_path / "results")
    assert err.value.file == str(clash) and not (tmp_path / "results").exists()
    shutil.rmtree(root / "method=ols")
    shutil.copy(session_path(root, 1, 1), session_path(root, 1, 1).with_suffix(".arrow"))
    with pytest.raises(InputError, match="would both give the results file"):
        _run(root, tmp_path / "results")
    (tmp_path / "empty").mkdir()
    with pytest.raises(InputError, match="no table files"):
        _run(tmp_path / "empty", tmp_path / "results")
    assert not (tmp_path / "results").exists()


@pytest.mark.parametrize(
    "dest, problem",
    [
        ("-", "not -"),
        ("file.txt", "is a file"),
        ("results.parquet", "not one .parquet file"),
        ("missing/results", "does not exist"),
        ("study", "the study folder itself"),
    ],
)
def test_bad_outputs_are_refused(study, tmp_path, monkeypatch, dest, problem):
    monkeypatch.chdir(tmp_path)
    (tmp_path / "file.txt").write_text("x")
    with pytest.raises(ConfigError, match=problem) as err:
        _run("study", dest)
    assert err.value.key == "output"


def test_orphans_are_kept_and_named(study, tmp_path):
    out = tmp_path / "results"
    assert _run(study, out).files == 4
    session_path(study, 2, 2).unlink()
    warnings = []
    summary = _run(study, out, warn=warnings.append)
    assert summary.files == 3 and summary.orphans == ["subject=S02/session=2/trials.parquet"]
    assert any("have no input" in w and "subject=S02/session=2" in w for w in warnings)
    assert (out / "subject=S02" / "session=2" / "trials.parquet").exists()  # kept


def test_glob_study(study, tmp_path):
    out = tmp_path / "results"
    summary = _run(str(study / "subject=S02" / "*" / "*.parquet"), out)
    assert summary.files == 2
    # below the glob's root: session is the only key
    assert sorted(p.relative_to(out).as_posix() for p in out.rglob("*.parquet")) == [
        "session=1/trials.parquet",
        "session=2/trials.parquet",
    ]
    assert read_record(out / "session=1" / "trials.parquet")["keys"] == [["session", "int64", 1]]


def test_a_second_run_into_the_same_folder_is_refused(study, tmp_path):
    out = tmp_path / "results"
    with publish.FolderLock(out.resolve()):
        with pytest.raises(publish.FolderBusy):
            _run(study, out)


def test_partition_record_key_is_in_the_parquet_metadata(study, tmp_path):
    out = tmp_path / "results"
    _run(study, out)
    meta = pq.read_metadata(next(out.rglob("*.parquet"))).metadata
    assert PARTITION_KEY in meta and b"dsest" in meta


def test_a_key_that_changes_type_redoes_everything(study, tmp_path):
    out = tmp_path / "results"
    _run(study, out)
    odd = study / "subject=S01" / "session=2b" / "trials.parquet"
    odd.parent.mkdir()
    shutil.copy(session_path(study, 1, 1), odd)
    redo = _run(study, out)
    assert (redo.files, redo.estimated) == (5, 5)
    table = pads.dataset(out, format="parquet").to_table()
    assert table.schema.field("session").type == pa.string()
    assert sorted(set(table.column("session").to_pylist())) == ["1", "2", "2b"]


def test_track_a_study_like_one_file(study, tmp_path):
    from dsest.jobs.study import track_study
    from dsest.jobs.track import TrackConfig, track_file

    config = TrackConfig(tau_s=2.0, rate_hz=10.0)
    out = tmp_path / "tracks"
    summary = track_study(study, out, config, JobContext("dsest track study -o tracks"))
    assert (summary.files, summary.estimated, summary.trials) == (4, 4, 8)
    trials = session_path(study, 2, 1)
    single = tmp_path / "single.parquet"
    track_file(trials, single, config, JobContext("dsest track FILE"))
    part = pq.read_table(out / "subject=S02" / "session=1" / "trials.parquet")
    assert part.column_names[:2] == KEYS and set(part.column("session").to_pylist()) == {1}
    assert ipc_bytes(part.drop_columns(KEYS)) == ipc_bytes(pq.read_table(single))
    record = read_record(out / "subject=S02" / "session=1" / "trials.parquet")
    assert record["job"] == "track" and record["options"]["tau_s"] == 2.0
    assert "jobs" not in record["options"]
    assert track_study(study, out, config, JobContext("again")).skipped == 4
    # estimate into the tracks folder: another job, every partition is made again
    assert _run(study, out).estimated == 4
    assert read_record(out / "subject=S02" / "session=1" / "trials.parquet")["job"] == "estimate"


def _tree(root: Path) -> dict[str, bytes | None]:
    """Every path under ``root`` (hidden ones too) with a file's bytes."""
    return {
        p.relative_to(root).as_posix(): p.read_bytes() if p.is_file() else None
        for p in sorted(root.rglob("*"))
    }


def test_results_inside_the_study_or_the_study_inside_the_results_is_refused(study, tmp_path):
    """Refused before any work (exit 2): results inside the study (here S01's sessions would
    be skipped, and the results read as the study's), or the study inside the results."""
    before = _tree(tmp_path)
    cases = [
        (study, study / "subject=S01"),
        (study, study / "results"),
        (study / "subject=S01", study),
        (str(study / "**" / "*.parquet"), study / "res"),
        (str(study / "subject=S01" / "*" / "*.parquet"), study),
    ]
    for source, out in cases:
        with pytest.raises(ConfigError, match="inside") as refused:
            _run(source, out)
        assert "outside the study" in str(refused.value), (source, out)
    assert _tree(tmp_path) == before  # nothing written, no lock file


@pytest.mark.parametrize("force", [False, True])
def test_a_file_at_a_results_path_that_is_not_a_partition_is_refused(study, tmp_path, force):
    """The user's own file (here a copy of a trials file, so readable Parquet) where a
    partition would go: refused before any work, naming it, even with force; never
    replaced. So is a file where a partition's folder would go."""
    out = tmp_path / "results"
    mine = out / "subject=S01" / "session=2" / "trials.parquet"
    mine.parent.mkdir(parents=True)
    shutil.copy(session_path(study, 1, 2), mine)
    before = _tree(tmp_path)
    with pytest.raises(ConfigError, match="no partition record") as refused:
        _run(study, out, force=force)
    assert str(mine) in str(refused.value)
    assert _tree(tmp_path) == before
    mine.unlink()
    (out / "subject=S02").write_text("the user's")
    with pytest.raises(ConfigError, match="subject=S02"):
        _run(study, out, force=force)
    assert (out / "subject=S02").read_text() == "the user's"


def test_dead_runs_temporaries_beside_up_to_date_partitions_are_removed(study, tmp_path):
    out = tmp_path / "results"
    _run(study, out)
    dead = subprocess.run(
        [sys.executable, "-c", "import os; print(os.getpid())"],
        capture_output=True,
        text=True,
        check=True,
    ).stdout.strip()
    stale = out / "subject=S01" / "session=1" / f".trials.parquet.{dead}.0123abcd.tmp"
    stale.write_bytes(b"half a partition")
    again = _run(study, out)
    assert again.skipped == 4 and not stale.exists()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["results", "study"]  # no lock file
