"""``dsest report`` on the command line: files, exit codes, one-line errors, stdin."""

import shutil
import subprocess
import sys
from pathlib import Path

import pytest
from click.testing import CliRunner

from dsest import manifest
from dsest.cli.main import cli
from dsest.jobs.context import JobContext
from dsest.jobs.estimate import EstimateConfig, estimate_file
from tests.reports import fake

DSEST = shutil.which("dsest") or str(Path(sys.executable).parent / "dsest")


@pytest.fixture(scope="module")
def files(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("cli-report")
    trials = fake.write(tmp / "trials.parquet", fake.trials(repeats=3, n=500, axes=("x",)))
    results = tmp / "results.parquet"
    estimate_file(trials, results, EstimateConfig(), JobContext("dsest estimate"))
    return trials, results


def invoke(*args):
    return CliRunner().invoke(cli, [str(a) for a in args])


def test_report_with_samples(files, tmp_path):
    trials, results = files
    out = tmp_path / "rep"
    r = invoke("report", results, "--samples", trials, "-o", out, "--dpi", 60)
    assert r.exit_code == 0, r.output
    assert {
        "ape_boxplot.png",
        "ape_boxplot.pdf",
        "signed_error.png",
        "signed_error.pdf",
        "regression.png",
        "regression.pdf",
        "estimates.png",
        "estimates.pdf",
        "estimates.csv",
        "summary.csv",
        "wilcoxon_methods.csv",
        "wilcoxon_delays.csv",
        "trials.csv",
        "summary.md",
        "index.html",
        manifest.NAME,
    } == {p.name for p in out.iterdir()}
    assert "index.html" in r.stderr


def test_report_without_samples_warns_and_quiet_is_silent(files, tmp_path):
    _, results = files
    r = invoke("report", results, "-o", tmp_path / "rep", "--dpi", 60, "--vector", "svg")
    assert r.exit_code == 0
    assert "warning: Regression figure skipped" in r.stderr
    assert (tmp_path / "rep" / "ape_boxplot.svg").exists()
    r = invoke("report", results, "-o", tmp_path / "rep2", "--dpi", 60, "-q")
    assert r.exit_code == 0 and r.stderr == ""


def test_bad_input_exits_3_with_one_line(files, tmp_path):
    trials, _ = files
    r = invoke("report", trials, "-o", tmp_path / "rep")
    assert r.exit_code == 3
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and "trials file, not a results file" in lines[0]
    assert str(trials) in lines[0] and "Traceback" not in r.stderr
    assert not (tmp_path / "rep").exists()
    (tmp_path / "junk").write_bytes(b"not a table at all")
    r = invoke("report", tmp_path / "junk", "-o", tmp_path / "rep")
    assert r.exit_code == 3 and "unknown magic bytes" in r.stderr


def test_usage_errors_exit_2(files, tmp_path):
    _, results = files
    assert invoke("report", results, "-o", tmp_path / "r", "--test", "t-test").exit_code == 2
    assert invoke("report", results, "-o", tmp_path / "r", "--alpha", "1").exit_code == 2
    assert invoke("report", results).exit_code == 2  # -o is required
    (tmp_path / "f").write_text("")
    r = invoke("report", results, "-o", tmp_path / "f")
    assert r.exit_code == 2 and "not a folder" in r.stderr and "-o" in r.stderr
    r = invoke("report", results, "-o", tmp_path / "no" / "such" / "dir")
    assert r.exit_code == 2 and "does not exist" in r.stderr
    r = invoke("report", results, "-o", "-")
    assert r.exit_code == 2 and "not -" in r.stderr
    r = invoke("report", results, "-o", tmp_path / "r", "--p-adjust", "bonferroni")
    assert r.exit_code == 2


def test_p_adjust_holm_is_said_in_the_page(files, tmp_path):
    _, results = files
    r = invoke(
        "report",
        results,
        "-o",
        tmp_path / "rep",
        "--dpi",
        60,
        "--p-adjust",
        "holm",
        "--free-y",
        "-q",
    )
    assert r.exit_code == 0, r.output
    page = (tmp_path / "rep" / "index.html").read_text()
    assert "Holm-adjusted p (over the methods table)" in page


def test_results_from_stdin_in_a_real_pipe(files, tmp_path):
    trials, _ = files
    out = tmp_path / "rep"
    estimate = subprocess.Popen(
        [DSEST, "estimate", str(trials), "-o", "-", "-q"], stdout=subprocess.PIPE
    )
    report = subprocess.run(
        [DSEST, "report", "-", "--samples", str(trials), "-o", str(out), "--dpi", "60", "-q"],
        stdin=estimate.stdout,
        capture_output=True,
    )
    estimate.stdout.close()
    assert estimate.wait() == 0
    assert report.returncode == 0, report.stderr
    assert "&lt;stdin&gt;" in (out / "index.html").read_text()  # provenance names the pipe


@pytest.fixture(scope="module")
def step_files(tmp_path_factory):
    """Two dyad trials whose k0 steps 60 -> 120 N/m at 5 s, their results and their tracks."""
    import numpy as np

    from tests.builders import write_trials
    from tests.estimators.dyad import dyad_trial, step_k0

    tmp = tmp_path_factory.mktemp("cli-report-tracks")
    t = np.arange(5000) / 500.0
    trials = write_trials(
        tmp / "trials.parquet",
        [
            dyad_trial(f"s{i}", delay_s=d, k0=step_k0(t, at_s=5.0), duration_s=10.0, rate_hz=500.0)
            for i, d in enumerate((0.0, 0.08))
        ],
    )
    results = tmp / "results.parquet"
    estimate_file(trials, results, EstimateConfig(), JobContext("dsest estimate"))
    tracks = tmp / "tracks.parquet"
    assert invoke("track", trials, "-o", tracks, "--tau", "1", "-q").exit_code == 0
    return trials, results, tracks


def test_report_with_tracks(step_files, tmp_path):
    trials, results, tracks = step_files
    out = tmp_path / "rep"
    r = invoke(
        "report",
        results,
        "--samples",
        trials,
        "--tracks",
        tracks,
        "-o",
        out,
        "--dpi",
        60,
        "--vector",
        "svg",
    )
    assert r.exit_code == 0, r.output
    assert {"tracking.png", "tracking.svg", "tracking_metrics.csv", "regression.png"} <= {
        p.name for p in out.iterdir()
    }
    assert "warning" not in r.stderr and "18 files" in r.stderr
    r = invoke("report", results, "--samples", trials, "-o", tmp_path / "plain", "--dpi", 60)
    assert r.exit_code == 0 and "15 files" in r.stderr
    assert not (tmp_path / "plain" / "tracking.png").exists()


def test_tracks_from_stdin_in_a_real_pipe(step_files, tmp_path):
    trials, results, _ = step_files
    out = tmp_path / "rep"
    track = subprocess.Popen(
        [DSEST, "track", str(trials), "-o", "-", "--tau", "1", "-q"], stdout=subprocess.PIPE
    )
    report = subprocess.run(
        [DSEST, "report", str(results), "--tracks", "-", "-o", str(out), "--dpi", "60", "-q"],
        stdin=track.stdout,
        capture_output=True,
    )
    track.stdout.close()
    assert track.wait() == 0
    assert report.returncode == 0, report.stderr
    assert report.stderr == b""
    page = (out / "index.html").read_text()
    assert '<h2 id="tracking">' in page
    assert '<h3 id="prov-tracks">Tracks: <code>&lt;stdin&gt;' in page
    import polars as pl

    assert pl.read_csv(out / "tracking_metrics.csv").height == 2 * 3


def test_bad_tracks_exit_3_and_stdin_twice_exits_2(step_files, tmp_path):
    trials, results, _ = step_files
    r = invoke("report", results, "--tracks", trials, "-o", tmp_path / "rep")
    assert r.exit_code == 3
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and "trials file, not a tracks file" in lines[0]
    assert str(trials) in lines[0] and "Traceback" not in r.stderr
    assert not (tmp_path / "rep").exists()
    r = invoke("report", "-", "--tracks", "-", "-o", tmp_path / "rep")
    assert r.exit_code == 2 and "only one of RESULTS and --tracks" in r.stderr
    r = invoke("report", "--help")
    assert "--tracks" in r.output and "tracking_metrics.csv" in r.output


def test_the_report_names_the_intervals_level_the_results_were_made_with(tmp_path):
    import html
    import re

    trials, results, out = tmp_path / "t.parquet", tmp_path / "r.parquet", tmp_path / "rep"
    for args in (
        [
            "ingest",
            "synth",
            "--axes",
            "x",
            "--k0",
            "60",
            "--delays",
            "0,0.16",
            "--repeats",
            "2",
            "-o",
            str(trials),
        ],
        ["estimate", str(trials), "--ci-level", "0.9", "-o", str(results)],
        ["report", str(results), "--samples", str(trials), "--dpi", "50", "-o", str(out)],
    ):
        proc = subprocess.run([DSEST, "-q", *args], capture_output=True, text=True)
        assert proc.returncode == 0, proc.stderr
    page = html.unescape(re.sub(r"data:image[^\"]+", "", (out / "index.html").read_text()))
    assert "[90 % CI]" in page and "upper 90 % confidence bound" in page
    assert "95 %" not in page


def test_samples_with_an_integer_position_column_exit_3_naming_trial_and_column(files, tmp_path):
    import numpy as np
    import pyarrow as pa
    import pyarrow.parquet as pq

    trials, results = files
    table = pq.read_table(trials)
    i = table.schema.get_field_index("x2")
    mm = np.round(table.column("x2").to_numpy() * 1000).astype(np.int32)  # millimetres
    bad = tmp_path / "mm.parquet"
    pq.write_table(table.set_column(i, pa.field("x2", pa.int32()), pa.array(mm)), bad)
    out = tmp_path / "rep"
    r = invoke("report", results, "--samples", bad, "-o", out)
    assert r.exit_code == 3, r.output
    lines = [x for x in r.stderr.strip().splitlines() if not x.startswith("report: ")]
    first = table.column("trial_id")[0].as_py()
    assert len(lines) == 1 and lines[0].startswith(
        f"error: {bad}: trial '{first}': column 'x2': has type int32: positions are float metres"
    ), lines
    assert not out.exists()


def test_the_samples_progress_counts_trials_not_row_groups(files, tmp_path):
    import pyarrow.parquet as pq

    trials, results = files
    one_group = tmp_path / "one_group.parquet"  # every trial in one row group
    table = pq.read_table(trials)
    pq.write_table(table, one_group)
    n = len(set(table.column("trial_id").to_pylist()))
    r = invoke("report", results, "--samples", one_group, "-o", tmp_path / "rep", "--dpi", 60)
    assert r.exit_code == 0, r.output
    lines = [x for x in r.stderr.splitlines() if x.startswith("report: ") and "trials" in x]
    assert lines and lines[-1].startswith(f"report: {n}/{n} trials"), lines
    for line in lines:
        done, total = line.split()[1].split("/")
        assert int(done) <= int(total), lines
