"""dsest.jobs.study: a big file split into tasks of groups of trials gives the partition
of the file estimated (tracked) as one task, on every engine; the rule, the hash, and
what a changed file, a bad trial or a stopped batch do to a split file."""

import json
import os

import pyarrow as pa
import pyarrow.parquet as pq
import pytest
from distributed import LocalCluster

from dsest import pinnedfile
from dsest.engine import EngineSpec
from dsest.errors import ConfigError, InputError
from dsest.jobs import study as study_mod
from dsest.jobs import study_worker
from dsest.jobs.context import JobContext
from dsest.jobs.estimate import EstimateConfig
from dsest.jobs.study import GroupTask, estimate_study, read_record, track_study, trial_groups
from dsest.jobs.track import TrackConfig
from tests.builders import write_trials
from tests.jobs.studies import long_session_trials, write_long_session, write_session
from tests.jobs.test_study import ipc_bytes

CONFIG = EstimateConfig()
COMMAND = "dsest estimate study -o results"
BIG = "subject=S01/session=1/trials.parquet"
SMALL = "subject=S01/session=2/trials.parquet"


@pytest.fixture
def study(tmp_path):
    """One file of 20 trials (an outlier among them) and one of 2 (kept whole)."""
    root = tmp_path / "study"
    write_long_session(root / BIG, 20, outlier=13)
    write_session(root, 1, 2)
    return root


def contents(path) -> dict:
    """A Parquet file's contents, timestamps aside: the columns' bits, the rows of each
    row group, the schema, and the key-value metadata with ``created_utc`` blanked (and
    without ``ARROW:schema``, the schema again with that same metadata)."""
    meta = pq.read_metadata(path)
    kv = dict(meta.metadata)
    del kv[b"ARROW:schema"]
    prov = json.loads(kv[b"dsest"])
    for step in prov["steps"]:
        step["created_utc"] = "-"
    kv[b"dsest"] = json.dumps(prov, sort_keys=True).encode()
    return {
        "table": ipc_bytes(pq.read_table(path)),
        "metadata": kv,
        "row_groups": [meta.row_group(i).num_rows for i in range(meta.num_row_groups)],
        "schema": pq.read_schema(path).remove_metadata(),
    }


def outputs(out) -> dict[str, dict]:
    return {p.relative_to(out).as_posix(): contents(p) for p in sorted(out.rglob("*.parquet"))}


def test_the_rule_whole_trials_in_groups_of_about_equal_size(tmp_path):
    def groups(trials, per_task, row_group_trials=1):
        path = tmp_path / f"f{trials}-{row_group_trials}.parquet"
        tables = long_session_trials(trials, n=20)
        if row_group_trials > 1:  # several trials in a row group: kept whole
            tables = [
                pa.concat_tables(tables[i : i + row_group_trials])
                for i in range(0, trials, row_group_trials)
            ]
        write_trials(path, tables)
        got = trial_groups(path, per_task)
        return None if got is None else [(g.start, g.stop) for g in got]

    assert groups(16, 16) is None  # not more than 16 trials: one task
    assert groups(17, 16) == [(0, 9), (9, 17)]
    assert groups(40, 16) == [(0, 14), (14, 27), (27, 40)]
    assert groups(160, 16) == [(i, i + 16) for i in range(0, 160, 16)]
    assert groups(5, 1) == [(i, i + 1) for i in range(5)]
    assert groups(40, None) is None
    assert groups(40, 16, row_group_trials=2) is None
    # a trial in two consecutive row groups is one trial: no cut between them
    path = tmp_path / "spanning.parquet"
    tables = long_session_trials(4, n=20)
    write_trials(path, [tables[0], tables[1].slice(0, 10), tables[1].slice(10), *tables[2:]])
    assert [(g.start, g.stop) for g in trial_groups(path, 2)] == [(0, 3), (3, 5)]
    # a trial in two places, an Arrow file, a file that is not a table: one task
    write_trials(tmp_path / "twice.parquet", [tables[0], tables[1], tables[0]])
    assert trial_groups(tmp_path / "twice.parquet", 1) is None
    arrow = tmp_path / "trials.arrow"
    write_trials(arrow, tables)
    assert trial_groups(arrow, 1) is None
    (tmp_path / "junk.parquet").write_bytes(b"PAR1 junk")
    assert trial_groups(tmp_path / "junk.parquet", 1) is None


def test_the_default_rule_splits_by_samples(tmp_path, monkeypatch):
    """``"auto"``: a file of more than SAMPLES_PER_TASK samples, in groups of about that
    many samples (whole trials); a smaller file, or one of a single trial, is one task."""
    path = tmp_path / "f.parquet"
    write_trials(path, long_session_trials(10, n=20))  # 200 samples
    monkeypatch.setattr("dsest.jobs.study_split.SAMPLES_PER_TASK", 200)
    assert trial_groups(path) is None
    monkeypatch.setattr("dsest.jobs.study_split.SAMPLES_PER_TASK", 199)
    assert [(g.start, g.stop) for g in trial_groups(path)] == [(0, 5), (5, 10)]
    monkeypatch.setattr("dsest.jobs.study_split.SAMPLES_PER_TASK", 60)  # 4 groups of 2-3 trials
    assert [(g.start, g.stop) for g in trial_groups(path)] == [(0, 3), (3, 6), (6, 8), (8, 10)]
    monkeypatch.setattr("dsest.jobs.study_split.SAMPLES_PER_TASK", 1)  # never below one trial
    assert len(trial_groups(path)) == 10
    single = tmp_path / "one.parquet"
    write_trials(single, long_session_trials(1, n=20))
    assert trial_groups(single) is None


@pytest.fixture(scope="module")
def cluster():
    with LocalCluster(
        n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None
    ) as c:
        yield c


def test_split_is_the_unsplit_partition_on_every_engine(study, tmp_path, cluster):
    whole = estimate_study(
        study,
        tmp_path / "whole",
        CONFIG,
        JobContext(COMMAND),
        trials_per_task=None,
    )
    reference = outputs(tmp_path / "whole")
    flags = pq.read_table(tmp_path / "whole" / BIG).column("flags").to_pylist()
    assert any("outlier" in f for f in flags)  # flagged over the whole file, not a group
    assert reference[BIG]["row_groups"] == [len(CONFIG.methods) * 20]
    address = cluster.scheduler_address.replace("tcp://", "dask://")
    for name, spec in [
        ("inline", EngineSpec()),
        ("jobs2", EngineSpec(jobs=2)),
        ("dask", EngineSpec(scheduler=address)),
    ]:
        summary = estimate_study(
            study,
            tmp_path / name,
            CONFIG,
            JobContext(COMMAND),
            spec,
            trials_per_task=6,
        )
        assert (summary.files, summary.estimated, summary.trials) == (2, 2, whole.trials)
        assert outputs(tmp_path / name) == reference, name
    assert read_record(tmp_path / "dask" / BIG)["trials"] == 20


def test_track_split_is_the_unsplit_partition(study, tmp_path, cluster):
    config = TrackConfig(tau_s=2.0, rate_hz=5.0)
    track_study(study, tmp_path / "whole", config, JobContext("dsest track"), trials_per_task=None)
    address = cluster.scheduler_address.replace("tcp://", "dask://")
    for name, spec in [("inline", EngineSpec()), ("dask", EngineSpec(scheduler=address))]:
        track_study(
            study,
            tmp_path / name,
            config,
            JobContext("dsest track"),
            spec,
            trials_per_task=3,
        )
        assert outputs(tmp_path / name) == outputs(tmp_path / "whole"), name
    assert len(outputs(tmp_path / "whole")[BIG]["row_groups"]) == 20  # one per trial


def test_a_split_file_is_hashed_once(study, tmp_path, monkeypatch):
    calls = []
    real = pinnedfile.PinnedFile._hash

    def counted(self):
        calls.append(self.name)
        real(self)

    monkeypatch.setattr(pinnedfile.PinnedFile, "_hash", counted)
    monkeypatch.setattr(pinnedfile, "_DIGESTS", {})
    groups = []
    real_group = study_worker.estimate_group
    monkeypatch.setattr(
        study_worker, "estimate_group", lambda g: groups.append(g.part) or real_group(g)
    )
    estimate_study(study, tmp_path / "results", CONFIG, JobContext(COMMAND), trials_per_task=4)
    assert groups == [0, 1, 2, 3, 4]  # the big file in 5 tasks, the small one whole
    assert sorted(os.path.basename(os.path.dirname(c)) for c in calls) == [
        "session=1",
        "session=2",
    ]  # one SHA-256 per file
    record = read_record(tmp_path / "results" / BIG)
    from dsest import provenance

    assert record["input"]["sha256"] == provenance.sha256_file(study / BIG)


def _rewrite_after(monkeypatch, study, part):
    """Replace the big file by another version once its group ``part`` has been read
    (-1: once it has been cut into groups, before any is read)."""
    real_group, real_split = study_worker.estimate_group, study_mod.split

    def split(task, per_task):
        tasks = real_split(task, per_task)
        if part == -1 and len(tasks) > 1:
            write_long_session(study / BIG, 20, seed=99)
        return tasks

    def group(g: GroupTask):
        outcome = real_group(g)
        if g.part == part:
            write_long_session(study / BIG, 20, seed=99)
        return outcome

    monkeypatch.setattr(study_worker, "estimate_group", group)
    monkeypatch.setattr(study_mod, "split", split)


# before the first group, between two groups, after the last
@pytest.mark.parametrize("part", [-1, 0, 4])
def test_a_file_changed_between_groups_fails_alone(study, tmp_path, monkeypatch, part):
    out = tmp_path / "results"
    estimate_study(study, out, CONFIG, JobContext(COMMAND), trials_per_task=None)
    kept = (out / BIG).read_bytes()
    _rewrite_after(monkeypatch, study, part)
    errors = []
    with pytest.raises(InputError, match="1 of 2 input files failed"):
        estimate_study(
            study,
            out,
            CONFIG,
            JobContext(COMMAND),
            force=True,
            error=errors.append,
            trials_per_task=4,
        )
    (line,) = errors
    assert line.startswith(f"{study / BIG}: the file was modified while dsest was reading it")
    assert (out / BIG).read_bytes() == kept  # the old partition, of the old version, stays
    assert read_record(out / SMALL)["trials"] == 2  # the other file was estimated
    monkeypatch.undo()
    redo = estimate_study(study, out, CONFIG, JobContext(COMMAND), trials_per_task=4)
    assert (redo.estimated, redo.skipped) == (1, 1)  # the changed file, as a whole


def test_a_bad_trial_in_one_group_fails_the_file_only(study, tmp_path):
    tables = long_session_trials(20)
    f1 = tables[17].column("f1").to_numpy().copy()
    f1[3] = float("nan")
    tables[17] = tables[17].set_column(tables[17].schema.get_field_index("f1"), "f1", pa.array(f1))
    write_trials(study / BIG, tables)
    errors = []
    out = tmp_path / "results"
    with pytest.raises(InputError, match="1 of 2 input files failed"):
        estimate_study(
            study,
            out,
            CONFIG,
            JobContext(COMMAND),
            error=errors.append,
            trials_per_task=4,
        )
    # the line the file estimated whole gives
    whole = []
    with pytest.raises(InputError):
        estimate_study(
            study,
            tmp_path / "whole",
            CONFIG,
            JobContext(COMMAND),
            error=whole.append,
            trials_per_task=None,
        )
    assert errors == whole and errors[0].startswith(f"{study / BIG}: trial 't017'")
    assert not (out / BIG).exists() and (out / SMALL).exists()


def test_a_batch_stopped_mid_file_leaves_no_partition_of_it(study, tmp_path, monkeypatch):
    out = tmp_path / "results"
    real_group = study_worker.estimate_group

    def group(g: GroupTask):
        if g.part == 3:
            raise KeyboardInterrupt
        return real_group(g)

    monkeypatch.setattr(study_worker, "estimate_group", group)
    with pytest.raises(KeyboardInterrupt):
        estimate_study(study, out, CONFIG, JobContext(COMMAND), trials_per_task=4)
    assert [p.name for p in out.rglob("*") if p.is_file()] == []  # nothing, not a part
    monkeypatch.undo()
    redo = estimate_study(study, out, CONFIG, JobContext(COMMAND), trials_per_task=4)
    assert redo.estimated == 2
    again = estimate_study(study, out, CONFIG, JobContext(COMMAND), trials_per_task=4)
    assert (again.estimated, again.skipped) == (0, 2)  # up to date as a whole
    assert outputs(out)[BIG] == contents(tmp_path / "results" / BIG)


@pytest.mark.parametrize("bad", [0, "sometimes"])
def test_a_bad_trials_per_task_is_refused_before_any_work(study, tmp_path, bad):
    with pytest.raises(ConfigError, match=">= 1") as err:
        estimate_study(
            study,
            tmp_path / "results",
            CONFIG,
            JobContext(COMMAND),
            trials_per_task=bad,
        )
    assert err.value.key == "trials_per_task" and not (tmp_path / "results").exists()
