"""``dsest report`` on a results dataset (``dsest estimate STUDY/ -o RESULTS/``): pooled,
``--by`` a partition key, ``--samples STUDY/``, and what is refused."""

import shutil

import numpy as np
import polars as pl
import pyarrow.parquet as pq
import pytest
from click.testing import CliRunner
from scipy import stats as sps

from dsest.cli.main import cli
from dsest.errors import ConfigError, InputError
from dsest.jobs.context import JobContext
from dsest.jobs.estimate import EstimateConfig, estimate_file
from dsest.jobs.report import ReportConfig, report_dir
from dsest.jobs.study import estimate_study
from tests.jobs.studies import estimated_study, session_path

CONFIG = ReportConfig(dpi=50)
SUMMARY = "summary.csv"


@pytest.fixture(scope="module")
def study(tmp_path_factory):
    """2 subjects x 3 sessions, each session the trials c0 and c1 (the same ids in every
    session), estimated into a results dataset."""
    return estimated_study(tmp_path_factory.mktemp("report-dataset"), subjects=2, sessions=3, n=600)


def invoke(*args):
    return CliRunner().invoke(cli, [str(a) for a in args])


def concatenated(results, dest):
    """The partitions of ``results`` as one file, each trial id made unique by its keys."""
    frames = []
    for path in sorted(results.rglob("*.parquet")):
        frame = pl.read_parquet(path)
        frames.append(
            frame.with_columns(
                (
                    pl.col("subject")
                    + "/"
                    + pl.col("session").cast(pl.String)
                    + "/"
                    + pl.col("trial_id")
                ).alias("trial_id")
            )
        )
    pl.concat(frames).write_parquet(dest)
    return dest


def test_pooled_folder_equals_the_concatenated_file(study, tmp_path):
    _, results = study
    pooled = report_dir(results, tmp_path / "pooled", CONFIG, JobContext("t"))
    single = report_dir(
        concatenated(results, tmp_path / "all.parquet"),
        tmp_path / "single",
        CONFIG,
        JobContext("t"),
    )
    a = pl.read_csv(tmp_path / "pooled" / SUMMARY)
    b = pl.read_csv(tmp_path / "single" / SUMMARY)
    assert a.equals(b)
    assert a["n"].to_list() == [6] * a.height  # 2 subjects x 3 sessions per condition
    assert pooled.verdicts == single.verdicts
    trials = pl.read_csv(tmp_path / "pooled" / "trials.csv")
    assert trials.columns[:3] == ["subject", "session", "trial_id"]
    # the same trial ids in every session: neither merged nor collapsed
    assert trials.height == 12
    assert sorted(set(trials["trial_id"].to_list())) == ["c0", "c1"]
    assert trials.select("subject", "session", "trial_id").unique().height == 12
    md = (tmp_path / "pooled" / "summary.md").read_text()
    assert "Pooled over 6 partitions (12 trials)" in md
    assert "subject (2 values; trials per value: S01: 6, S02: 6)" in md
    assert "session (3 values; trials per value: 1: 4, 2: 4, 3: 4)" in md
    assert "Pooled over 6 partitions" in (tmp_path / "pooled" / "index.html").read_text()


def test_a_glob_is_a_dataset_too(study, tmp_path):
    _, results = study
    report_dir(f"{results}/**/*.parquet", tmp_path / "glob", CONFIG, JobContext("t"))
    report_dir(results, tmp_path / "dir", CONFIG, JobContext("t"))
    assert pl.read_csv(tmp_path / "glob" / SUMMARY).equals(pl.read_csv(tmp_path / "dir" / SUMMARY))


def test_by_subject_gives_the_report_of_each_subject_alone(study, tmp_path):
    root, results = study
    out = tmp_path / "by"
    outcome = report_dir(
        results,
        out,
        ReportConfig(dpi=50, by=("subject",)),
        JobContext("t"),
        samples=root,
    )
    assert outcome.trials == {"subject=S01": 6, "subject=S02": 6}
    for subject in ("S01", "S02"):
        sub = out / f"subject={subject}"
        assert (sub / "index.html").exists() and (sub / "regression.png").exists()
        alone = tmp_path / f"alone_{subject}"
        report_dir(f"{results}/subject={subject}/**/*.parquet", alone, CONFIG, JobContext("t"))
        assert pl.read_csv(sub / SUMMARY).equals(pl.read_csv(alone / SUMMARY))
        assert pl.read_csv(sub / "trials.csv")["subject"].to_list() == [subject] * 6
    # the groups side by side, and the rank test between them (scipy's)
    groups = pl.read_csv(out / "groups.csv")
    frame = pl.read_parquet(sorted(results.rglob("*.parquet")))
    frame = frame.with_columns(
        ((pl.col("k_hat") - pl.col("k_ref")).abs() / pl.col("k_ref").abs() * 100).alias("ape")
    )
    row = groups.filter((pl.col("k0_nominal") == 120.0) & (pl.col("method") == "nwls")).row(
        0, named=True
    )
    sel = frame.filter((pl.col("k0_nominal") == 120.0) & (pl.col("method") == "nwls"))
    a = sel.filter(pl.col("subject") == "S01")["ape"].to_numpy()
    b = sel.filter(pl.col("subject") == "S02")["ape"].to_numpy()
    assert row["n[subject=S01]"] == 3 and row["n[subject=S02]"] == 3
    assert row["ape_median[subject=S01]"] == pytest.approx(np.median(a))
    assert row["ape_median[subject=S02]"] == pytest.approx(np.median(b))
    expected = sps.mannwhitneyu(a, b, alternative="two-sided")
    assert row["test"] == "rank-sum"
    assert row["statistic"] == pytest.approx(expected.statistic)
    assert row["p_value"] == pytest.approx(expected.pvalue)
    assert {"groups.png", "groups.pdf"} <= set(outcome.files)
    assert (out / "groups.png").read_bytes().startswith(b"\x89PNG")
    page = (out / "index.html").read_text()
    assert "Median APE per group" in page and "data:image/png;base64" in page
    assert "Groups compared" in page and 'href="subject=S01/index.html"' in page
    assert "subject=S01: median APE % (n)" in page
    assert "../index.html" in (out / "subject=S01" / "index.html").read_text()
    assert "## Groups compared" in (out / "summary.md").read_text()


def test_by_two_keys_nests_the_folders(study, tmp_path):
    _, results = study
    out = tmp_path / "by2"
    outcome = report_dir(
        results,
        out,
        ReportConfig(dpi=50, vector="svg", by=("subject", "session")),
        JobContext("t"),
    )
    assert len(outcome.trials) == 6
    assert (out / "subject=S02" / "session=3" / SUMMARY).exists()
    head = pl.read_csv(out / "groups.csv").columns
    assert "ape_median[subject=S02, session=3]" in head
    # a rerun into the same folder with one key drops the old nested groups, but not the
    # user's own file in one of them
    (out / "subject=S02" / "session=3" / "notes.txt").write_text("mine")
    report_dir(results, out, ReportConfig(dpi=50, vector="svg", by=("session",)), JobContext("t"))
    assert sorted(p.name for p in out.iterdir() if p.is_dir()) == [
        "session=1",
        "session=2",
        "session=3",
        "subject=S02",
    ]
    kept = [p.relative_to(out).as_posix() for p in (out / "subject=S02").rglob("*") if p.is_file()]
    assert kept == ["subject=S02/session=3/notes.txt"]


def test_by_an_unknown_key_exits_2_listing_the_keys(study, tmp_path):
    _, results = study
    r = invoke("report", results, "-o", tmp_path / "r", "--by", "site")
    assert r.exit_code == 2
    assert "--by" in r.stderr and "'site'" in r.stderr and "subject, session" in r.stderr
    assert not (tmp_path / "r").exists()
    one = next(results.rglob("*.parquet"))
    with pytest.raises(ConfigError, match="a file, not a dataset"):
        report_dir(one, tmp_path / "r", ReportConfig(by=("subject",)), JobContext("t"))


def test_results_of_different_options_are_refused(study, tmp_path):
    root, results = study
    mixed = tmp_path / "mixed"
    shutil.copytree(results, mixed)
    target = mixed / "subject=S02" / "session=2" / "trials.parquet"
    estimate_file(session_path(root, 2, 2), target, EstimateConfig(eps_m=2e-4), JobContext("t"))
    r = invoke("report", mixed, "-o", tmp_path / "r")
    assert r.exit_code == 3, r.output
    line = r.stderr.strip()
    assert len(line.splitlines()) == 1
    assert "subject=S01/session=1/trials.parquet" in line and str(target) in line
    assert "eps_m" in line and "different estimate options" in line
    assert not (tmp_path / "r").exists()


def test_the_same_trial_ids_in_one_partition_are_refused(study, tmp_path):
    _, results = study
    dup = tmp_path / "dup"
    shutil.copytree(results, dup)
    part = dup / "subject=S01" / "session=1"
    shutil.copy(part / "trials.parquet", part / "again.parquet")
    with pytest.raises(InputError, match="same partition keys"):
        report_dir(dup, tmp_path / "r", CONFIG, JobContext("t"))


def test_samples_study_matched_by_keys(study, tmp_path):
    root, results = study
    out = tmp_path / "rep"
    outcome = report_dir(results, out, CONFIG, JobContext("t"), samples=root)
    assert "regression.png" in outcome.files
    assert not any("not in the results" in n or "not in the samples" in n for n in outcome.notes)
    # a results partition whose trials file is missing
    partial = tmp_path / "partial"
    shutil.copytree(root, partial)
    shutil.rmtree(partial / "subject=S02" / "session=3")
    r = invoke("report", results, "--samples", partial, "-o", tmp_path / "r2")
    assert r.exit_code == 3
    assert "subject=S02/session=3" in r.stderr and "no samples file" in r.stderr
    # one trials file with results of a dataset: which trials would it be?
    r = invoke("report", results, "--samples", session_path(root, 1, 1), "-o", tmp_path / "r3")
    assert r.exit_code == 2 and "--samples" in r.stderr


def test_an_output_folder_that_is_an_input_is_refused(study, tmp_path):
    root, results = study
    before = sorted(p.relative_to(results) for p in results.rglob("*"))
    r = invoke("report", results, "-o", results)
    assert r.exit_code == 2 and "-o" in r.stderr
    r = invoke("report", results, "--samples", root, "-o", root)
    assert r.exit_code == 2
    assert sorted(p.relative_to(results) for p in results.rglob("*")) == before


def test_results_partitions_keep_their_records(study):
    """The records the options check reads are those dsest estimate writes."""
    _, results = study
    meta = pq.read_metadata(next(results.rglob("*.parquet"))).metadata
    assert b"dsest" in meta and b"dsest_partition" in meta


def test_tracks_dataset_of_dsest_track(study, tmp_path):
    root, results = study
    tracks = tmp_path / "tracks"
    r = invoke("track", root, "-o", tracks, "-q")
    assert r.exit_code == 0, r.output
    out = tmp_path / "rep"
    outcome = report_dir(
        results,
        out,
        ReportConfig(dpi=50, by=("subject",)),
        JobContext("t"),
        tracks=tracks,
    )
    assert "tracking_metrics.csv" in outcome.files
    metrics = pl.read_csv(out / "tracking_metrics.csv")
    # every trial of every session, told apart by its keys
    assert metrics["trial_id"].n_unique() == 12
    assert "subject=S02/session=3/c1" in set(metrics["trial_id"].to_list())


def test_a_partition_made_alone_with_the_same_options_mixes(study, tmp_path):
    """What may differ between results files: how they were made (a study run or one
    file's estimate, the command line) and their keys' columns; the keys then come from
    the path."""
    root, results = study
    mixed = tmp_path / "mixed"
    shutil.copytree(results, mixed)
    target = mixed / "subject=S02" / "session=2" / "trials.parquet"
    estimate_file(
        session_path(root, 2, 2),
        target,
        EstimateConfig(),
        JobContext("dsest estimate one"),
    )
    assert "subject" not in pq.read_schema(target).names
    report_dir(mixed, tmp_path / "a", CONFIG, JobContext("t"))
    report_dir(results, tmp_path / "b", CONFIG, JobContext("t"))
    assert pl.read_csv(tmp_path / "a" / SUMMARY).equals(pl.read_csv(tmp_path / "b" / SUMMARY))
    trials = pl.read_csv(tmp_path / "a" / "trials.csv")
    assert trials.filter((pl.col("subject") == "S02") & (pl.col("session") == 2)).height == 2


def test_limb_separation_pairs_limbs_within_a_session(tmp_path):
    """The velocity section pairs the two limbs' trials by repeat: repeat 0 of one
    session is not repeat 0 of another, so each pair stays within its partition."""
    study = tmp_path / "study"
    for subject in (1, 2):
        out = study / f"subject=S0{subject}" / "trials.parquet"
        out.parent.mkdir(parents=True)
        r = invoke(
            "ingest",
            "synth",
            "--protocol",
            "limb",
            "--delays",
            "0",
            "--repeats",
            2,
            "--duration",
            8,
            "--rate",
            100,
            "--seed",
            subject,
            "-q",
            "-o",
            out,
        )
        assert r.exit_code == 0, r.output
    results = tmp_path / "results"
    estimate_study(study, results, EstimateConfig(), JobContext("t"))
    report_dir(results, tmp_path / "rep", CONFIG, JobContext("t"), samples=study)
    sep = pl.read_csv(tmp_path / "rep" / "velocity_separation.csv")
    assert sep.height and sep["n_pairs"].to_list() == [4] * sep.height  # 2 subjects x 2
    index = pl.read_csv(tmp_path / "rep" / "velocity_index.csv")
    assert sorted(set(index["repeat"].to_list())) == [0, 1]  # as the trials have them
