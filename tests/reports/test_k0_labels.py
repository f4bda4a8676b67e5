"""Trials whose stiffness changes within them (the results flag ``k0_varies``): the report names
their K0 by their schedule, as the tracking figure does, and says what their APE is against."""

import numpy as np
import polars as pl
import pyarrow as pa
import pytest
from click.testing import CliRunner

from dsest.cli.main import cli
from dsest.jobs.context import JobContext
from dsest.jobs.estimate import EstimateConfig, estimate_file
from dsest.jobs.report import ReportConfig, report_dir
from dsest.reports import tables
from dsest.reports.figures_ape import ape_boxplot, signed_error_boxplot
from dsest.reports.k0_labels import K0Labels, k0_labels, schedule_label, varying_trials
from dsest.stats.compare import method_tests
from tests.builders import write_trials
from tests.estimators.dyad import dyad_trial, step_k0

FAST = ReportConfig(dpi=60)
DURATION, RATE = 12.0, 500.0


def _frame(rows):
    return pl.DataFrame(
        rows,
        schema={
            "trial_id": pl.String,
            "axis": pl.String,
            "k0_nominal": pl.Float64,
            "delay_s": pl.Float64,
            "method": pl.String,
            "flags": pl.String,
            "ape_pct": pl.Float64,
        },
    )


def _rows(tid, k0, flags="", axis="x", delay=0.16, ape=5.0):
    return [
        {
            "trial_id": tid,
            "axis": axis,
            "k0_nominal": k0,
            "delay_s": delay,
            "method": m,
            "flags": flags,
            "ape_pct": ape + i,
        }
        for i, m in enumerate(("naive", "ols", "nwls"))
    ]


def test_conditions_with_varying_trials_are_named_by_their_schedule():
    frame = _frame(
        _rows("s1", 60.0, "k0_varies")
        + _rows("s2", 60.0, "low_excitation,k0_varies")
        + _rows("c1", 120.0, "low_excitation")
        + _rows("m1", 60.0, axis="y")
        + _rows("m2", 60.0, "k0_varies", axis="y")
    )
    assert varying_trials(frame) == {"s1", "s2", "m2"}
    labels = k0_labels(
        frame.with_columns(
            pl.col("trial_id")
            .replace_strict(
                {"s1": "60>120@30", "s2": "60>120@30", "m2": "60>120@20:40"}, default=None
            )
            .alias("k0_schedule")
        )
    )
    assert labels and labels.trials == {
        "s1": "60→120 N/m at 30 s",
        "s2": "60→120 N/m at 30 s",
        "m2": "60→120 N/m at 20–40 s",
    }
    assert labels.title("x", 60.0) == "X axis, K0 = 60→120 N/m at 30 s"
    assert labels.title("x", 60.0, 0.16) == "X axis, K0 = 60→120 N/m at 30 s, δ = 160 ms"
    assert labels.title("x", 120.0) == "X axis, K0 = 120 N/m"  # untouched
    # A condition that pools both says so.
    assert labels.k0("y", 60.0) == "60 N/m + 60→120 N/m at 20–40 s"
    assert labels.cell("x", 120.0) == "120" and labels.cell("x", 60.0) == "60→120 N/m at 30 s"
    assert labels.trial_cell("m1", 60.0) == "60" and labels.trial_cell("m2", 60.0) != "60"
    note = labels.note()
    assert note.startswith(
        "3 trial(s) have a stiffness that changes within the trial (flag "
        "k0_varies: 60→120 N/m at 20–40 s; 60→120 N/m at 30 s)"
    )
    assert "against the whole-trial reference fit k_ref" in note
    assert "pooled in the statistics with trials of constant stiffness" in note
    assert "Y axis, K0 = 60 N/m (1 constant)" in note and "X axis, K0 = 60 N/m (" not in note
    assert labels.relabel("X axis, K0 = 60 N/m, δ = 160 ms: ols vs naive") == (
        "X axis, K0 = 60→120 N/m at 30 s, δ = 160 ms: ols vs naive"
    )
    # Without the schedules (results alone; the tracks' when given).
    alone = k0_labels(frame)
    assert alone.title("x", 60.0) == "X axis, K0 = varying from 60 N/m"
    assert k0_labels(frame, {"s1": "60>120@30"}).trials["s1"] == "60→120 N/m at 30 s"
    # No varying trial: nothing changes.
    plain = k0_labels(_frame(_rows("c", 60.0)))
    assert not plain and plain.note() is None and plain.title("x", 60.0) == "X axis, K0 = 60 N/m"


def test_schedule_label_is_the_tracking_figures():
    assert schedule_label("60>120@30") == "60→120 N/m at 30 s"
    assert schedule_label("60") == "60 N/m" and schedule_label("ramp up") == "ramp up"


def test_the_boxplots_title_a_varying_condition_with_its_schedule(tmp_path):
    frame = _frame(
        _rows("s1", 60.0, "k0_varies")
        + _rows("s2", 60.0, "k0_varies")
        + _rows("c1", 120.0)
        + _rows("c2", 120.0)
    ).with_columns(pl.lit("60>120@30").alias("k0_schedule"), pl.col("ape_pct").alias("signed_pct"))
    labels = k0_labels(frame)
    meth = method_tests(frame)
    info = ape_boxplot(frame, meth.table, tmp_path / "a.png", None, dpi=40, k0_labels=labels)
    assert info.titles[("x", 60.0)] == "X axis, K0 = 60→120 N/m at 30 s"
    assert info.titles[("x", 120.0)] == "X axis, K0 = 120 N/m"
    info = signed_error_boxplot(frame, tmp_path / "s.png", None, dpi=40, k0_labels=labels)
    assert info.titles[("x", 60.0)] == "X axis, K0 = 60→120 N/m at 30 s"
    # The tables for people: the same names.
    head, rows = tables.summary_rows(
        frame.group_by("axis", "k0_nominal", "delay_s", "method").agg(
            pl.len().alias("n"),
            *[
                pl.col("ape_pct").median().alias(c)
                for c in ("ape_median", "ape_q1", "ape_q3", "signed_median")
            ],
            pl.lit(70.0).alias("mean_k_ref"),
        ),
        labels,
    )
    assert sorted(r[1] for r in rows) == ["120", "60→120 N/m at 30 s"]
    assert "K0 60→120 N/m at 30 s, 120 N/m" in tables.condition_count_text(
        frame.select("axis", "k0_nominal", "delay_s").unique(), labels
    )
    assert "K0 60, 120 N/m" in tables.condition_count_text(
        frame.select("axis", "k0_nominal", "delay_s").unique(), K0Labels()
    )


def _step_trials(schedule=True):
    """Quasi-static dyad trials, k0 60 -> 120 N/m at 6 s, 2 delays x 2 repeats, axis x, and
    2 constant 120 N/m trials."""
    t = np.arange(int(DURATION * RATE)) / RATE
    out = []
    for delay in (0.0, 0.16):
        for r in range(2):
            table = dyad_trial(
                f"x-step-d{delay * 1000:03.0f}-r{r}",
                delay_s=delay,
                k0=step_k0(t, at_s=6.0),
                k0_nominal=60.0,
                repeat=r,
                duration_s=DURATION,
                rate_hz=RATE,
                noise_m=1e-5,
                noise_n=0.01,
                seed=r + int(delay * 100),
            )
            if schedule:
                table = table.append_column(
                    "k0_schedule", pa.array(["60>120@6"] * table.num_rows, pa.string())
                )
            out.append(table)
    for r in range(2):
        table = dyad_trial(
            f"x-k120-r{r}",
            delay_s=0.16,
            k0=120.0,
            k0_nominal=120.0,
            repeat=r,
            duration_s=DURATION,
            rate_hz=RATE,
            noise_m=1e-5,
            noise_n=0.01,
            seed=10 + r,
        )
        if schedule:
            table = table.append_column("k0_schedule", pa.nulls(table.num_rows, pa.string()))
        out.append(table)
    return out


@pytest.fixture(scope="module")
def step(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("k0_varies")
    trials = write_trials(tmp / "trials.parquet", _step_trials())
    results = tmp / "results.parquet"
    estimate_file(trials, results, EstimateConfig(), JobContext("dsest estimate trials.parquet"))
    return tmp, trials, results


def test_a_report_names_step_trials_by_their_schedule_and_says_what_their_ape_is(step, tmp_path):
    _, trials, results = step
    rep = tmp_path / "rep"
    report_dir(results, rep, FAST, JobContext("dsest report"), samples=trials)
    md = (rep / "summary.md").read_text()
    assert "in 3 conditions (X axis; K0 60→120 N/m at 6 s, 120 N/m;" in md
    assert "| X | 60→120 N/m at 6 s | 0.16 |" in md  # the error table and the tests
    assert "| X | 60→120 N/m at 6 s | 0.16 | OLS vs Naive |" in md
    assert "| x-step-d160-r0 | X, K0 60→120 N/m at 6 s, δ 0.16 s |" in md  # flagged trials
    assert (
        "4 trial(s) have a stiffness that changes within the trial (flag k0_varies: "
        "60→120 N/m at 6 s)" in md
    )
    assert "against the whole-trial reference fit k_ref" in md
    assert "X axis, K0 = 60 N/m" not in md and "| X | 60 |" not in md
    page = (rep / "index.html").read_text()
    assert "60→120 N/m at 6 s" in page and "whole-trial reference fit k_ref" in page
    assert "X axis, K0 = 60 N/m" not in page
    # The trials' CSV keeps the data: k0_nominal and the flag.
    per = pl.read_csv(rep / "trials.csv").filter(pl.col("trial_id") == "x-step-d160-r0")
    assert per["k0_nominal"].to_list() == [60.0] and "k0_varies" in per["flags_nwls"][0]


def test_without_samples_the_results_flag_still_names_them(step, tmp_path):
    _, _, results = step
    rep = tmp_path / "rep"
    report_dir(results, rep, FAST, JobContext("dsest report"))
    md = (rep / "summary.md").read_text()
    assert "| X | varying from 60 N/m | 0.16 |" in md and "X axis, K0 = 60 N/m" not in md
    assert "4 trial(s) have a stiffness that changes within the trial" in md


def test_the_tracks_give_the_schedule_when_the_samples_are_not_given(step, tmp_path):
    tmp, trials, results = step
    tracks = tmp_path / "tracks.parquet"
    r = CliRunner().invoke(cli, ["track", str(trials), "-o", str(tracks), "-q"])
    assert r.exit_code == 0, r.output
    rep = tmp_path / "rep"
    report_dir(results, rep, FAST, JobContext("dsest report --tracks"), tracks=tracks)
    md = (rep / "summary.md").read_text()
    errors = md.split("## Error by condition")[1].split("## Tracking")[0]  # not the tracking's
    assert "| X | 60→120 N/m at 6 s | 0.16 |" in errors and "varying from" not in md
    assert "X axis, K0 = 60 N/m" not in md


def test_a_step_protocol_from_the_simulator_end_to_end(tmp_path):
    """The issue's case: ``ingest synth --k0 '60>120@30' --delays 0.16``, estimate, report."""
    trials, results, rep = tmp_path / "t.parquet", tmp_path / "r.parquet", tmp_path / "rep"
    for args in (
        [
            "ingest",
            "synth",
            "--k0",
            "60>120@5",
            "--delays",
            "0.16",
            "--axes",
            "x",
            "--repeats",
            "2",
            "--duration",
            "10",
            "-o",
            trials,
        ],
        ["estimate", trials, "-o", results],
        ["report", results, "--samples", trials, "-o", rep, "--dpi", "60"],
    ):
        r = CliRunner().invoke(cli, ["-q", *map(str, args)])
        assert r.exit_code == 0, r.output
    flags = pl.read_parquet(results)["flags"].to_list()
    assert flags and all("k0_varies" in f for f in flags)
    md = (rep / "summary.md").read_text()
    assert "K0 60→120 N/m at 5 s" in md and "X axis, K0 = 60 N/m" not in md
    assert "whole-trial reference fit k_ref" in md
