"""dsest report --tracks: the tracking figure, tracking_metrics.csv, summary.md and the page."""

import base64
import json
import math

import numpy as np
import polars as pl
import pyarrow as pa
import pytest
from click.testing import CliRunner

from dsest import manifest, provenance, tableio
from dsest.cli.main import cli
from dsest.errors import ConfigError, InputError
from dsest.jobs.context import JobContext
from dsest.jobs.estimate import EstimateConfig, estimate_file
from dsest.jobs.report import ReportConfig, report_dir
from dsest.reports import tables
from dsest.reports.figures_tracking import (
    tracking_metrics_table,
    tracking_summary,
)
from dsest.reports.k0_labels import schedule_label
from tests.builders import write_trials
from tests.estimators.dyad import dyad_trial, step_k0

FAST = ReportConfig(dpi=60)
TAU = 1.0
DURATION, RATE = 12.0, 500.0
DELAYS = (0.0, 0.16)
METRIC_COLUMNS = (
    "trial_id,axis,delay_s,k0_nominal,repeat,k0_schedule,k0_label,method,estimator,horizon_s,"
    "truth,steady_after_s,n_changes,change_t_s,k_before,k_after,settling_s,settled,converge_s,"
    "ss_ape_pct,ss_bias_pct,lag_s"
)
TRACKING_FILES = {"tracking.png", "tracking.pdf", "tracking_metrics.csv"}


def _step_trials(with_truth: bool = True) -> list[pa.Table]:
    """Quasi-static dyad trials, k0 60 -> 120 N/m at 6 s, 2 delays x 2 repeats, axis x."""
    t = np.arange(int(DURATION * RATE)) / RATE
    out = []
    for delay in DELAYS:
        for r in range(2):
            table = dyad_trial(
                f"x-d{delay * 1000:03.0f}-r{r}",
                axis="x",
                delay_s=delay,
                k0=step_k0(t, at_s=DURATION / 2),
                k0_nominal=60.0,
                repeat=r,
                duration_s=DURATION,
                rate_hz=RATE,
                noise_m=1e-5,
                noise_n=0.01,
                seed=r + int(delay * 100),
            )
            if with_truth:
                table = table.append_column(
                    "k0_schedule", pa.array(["60>120@6"] * table.num_rows, pa.string())
                )
            else:
                table = table.drop_columns(["k0_true"])
            out.append(table)
    return out


def _track(trials, tracks, *extra):
    r = CliRunner().invoke(
        cli, ["track", str(trials), "-o", str(tracks), "--tau", str(TAU), "-q", *extra]
    )
    assert r.exit_code == 0, r.output
    return tracks


@pytest.fixture(scope="module")
def step(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("tracks")
    trials = write_trials(tmp / "trials.parquet", _step_trials())
    results = tmp / "results.parquet"
    estimate_file(trials, results, EstimateConfig(), JobContext("dsest estimate trials.parquet"))
    return trials, results, _track(trials, tmp / "tracks.parquet")


def test_report_with_tracks(step, tmp_path):
    trials, results, tracks = step
    rep = tmp_path / "rep"
    out = report_dir(
        results,
        rep,
        FAST,
        JobContext("dsest report r --tracks t"),
        samples=trials,
        tracks=tracks,
    )
    names = {p.name for p in rep.iterdir()} - {manifest.NAME}
    assert TRACKING_FILES <= names and TRACKING_FILES <= set(out.files)
    assert names == set(out.files) == set(manifest.Manifest.read(rep).files)

    # The metrics CSV: one row per trial x method, exactly what the metrics module computes.
    csv_text = (rep / "tracking_metrics.csv").read_text()
    assert csv_text.splitlines()[0] == METRIC_COLUMNS
    got = pl.read_csv(rep / "tracking_metrics.csv")
    frame = pl.from_arrow(tableio.open_source(tracks).read_all())
    expected = tracking_metrics_table(frame)
    assert got.height == 4 * 3 == expected.height
    assert got["trial_id"].to_list() == expected["trial_id"].to_list()
    for col in ("settling_s", "ss_ape_pct", "ss_bias_pct", "lag_s", "converge_s"):
        a, b = got[col].to_numpy(), expected[col].to_numpy()
        assert np.allclose(a, b, rtol=0, atol=0, equal_nan=True), col
    assert set(got["truth"]) == {"k0_true"} and (got["n_changes"] == 1).all()
    assert set(got["k0_label"]) == {"60→120 N/m at 6 s"}
    # The science: OLS and NWLS follow the step within 3 tau + 2 delay and lag it by less than
    # 3 tau; naive under delay is biased low and stays so.
    good = got.filter(pl.col("method") != "naive")
    assert good["settled"].all()
    assert (good["settling_s"] <= 3 * TAU + 2 * good["delay_s"]).all()
    assert ((good["lag_s"] > 0) & (good["lag_s"] < 3 * TAU)).all()
    naive = got.filter((pl.col("method") == "naive") & (pl.col("delay_s") > 0))
    assert (naive["ss_bias_pct"] < -5).all()

    md = (rep / "summary.md").read_text()
    assert "## Tracking" in md
    section = md.split("## Tracking")[1]
    assert "| X | 60→120 N/m at 6 s | 0.16 | NWLS | 2 | 2 / 2 |" in section
    assert "| X | 60→120 N/m at 6 s | 0.16 | Naive | 2 | 0 / 2 | – |" in section
    assert "τ = 1 s" in section and "one estimate every 20 ms" in section

    page = (rep / "index.html").read_text()
    assert page.count("data:image/png;base64,") == 5  # APE, signed, regression, estimates, tracks
    png = base64.b64encode((rep / "tracking.png").read_bytes()).decode("ascii")
    assert png in page  # the tracking figure itself is embedded
    tracking = page.split('<h2 id="tracking">Tracking</h2>')[1].split("<h2>")[0]
    assert png in tracking and "tracking_metrics.csv" in tracking
    assert "<details><summary>Show the 12 rows</summary>" in tracking
    assert tracking.count("<tr>") >= 1 + 6 + 1 + 12  # both tables with their headers
    # The tracks' provenance: a summary in the section and the full steps below.
    sha = provenance.sha256_file(tracks)
    assert sha in page and 'href="#prov-tracks"' in tracking
    assert "dsest track" in tracking and provenance.sha256_file(trials) in tracking
    assert '<h3 id="prov-tracks">Tracks: ' in page
    # ... and the report's own step records the tracks file.
    step_json = page.split("This report")[1]
    assert str(tracks) in step_json and sha in step_json


def test_figure_is_drawn_from_the_tracks(step, tmp_path):
    _, results, tracks = step
    rep = tmp_path / "rep"
    report_dir(results, rep, ReportConfig(dpi=60, vector="svg"), JobContext("x"), tracks=tracks)
    names = {p.name for p in rep.iterdir()}
    assert {"tracking.png", "tracking.svg"} <= names and "tracking.pdf" not in names
    assert b"<svg" in (rep / "tracking.svg").read_bytes()[:500]
    svg = (rep / "tracking.svg").read_text()
    assert "δ = 0 ms" in svg and "δ = 160 ms" in svg and "true k0(t)" in svg
    assert "60→120 N/m" in svg and "120@6" not in svg  # the schedule in words, not its code


def test_without_tracks_nothing_changes_and_stale_tracking_files_go(step, tmp_path):
    _, results, tracks = step
    rep = tmp_path / "rep"
    report_dir(results, rep, FAST, JobContext("x"), tracks=tracks)
    assert TRACKING_FILES <= {p.name for p in rep.iterdir()}
    out = report_dir(results, rep, FAST, JobContext("x"))
    names = {p.name for p in rep.iterdir()}
    assert not names & TRACKING_FILES and not set(out.files) & TRACKING_FILES
    assert "Tracking" not in (rep / "summary.md").read_text()
    page = (rep / "index.html").read_text()
    assert 'id="tracking"' not in page and "Tracks" not in page
    assert page.count("data:image/png;base64,") == 3  # boxplot, signed error and the estimates


def test_hardware_tracks_are_scored_against_the_reference(tmp_path):
    trials = write_trials(tmp_path / "hw.parquet", _step_trials(with_truth=False))
    results = tmp_path / "results.parquet"
    estimate_file(trials, results, EstimateConfig(), JobContext("e"))
    tracks = _track(trials, tmp_path / "tracks.parquet")
    out = report_dir(results, tmp_path / "rep", FAST, JobContext("x"), tracks=tracks)
    metrics = pl.read_csv(tmp_path / "rep" / "tracking_metrics.csv")
    assert set(metrics["truth"]) == {"k_ref"} and metrics["settling_s"].null_count() == 12
    assert any("scored against the novice-side reference" in n for n in out.notes)
    page = (tmp_path / "rep" / "index.html").read_text()
    assert "reference track on the novice" in page


def test_tracks_of_other_trials_get_a_note(step, tmp_path):
    _, _, tracks = step
    from tests.reports import fake

    other = fake.write(
        tmp_path / "o.parquet",
        fake.trials(repeats=2, n=400, axes=("x",), k0s=(60.0,), delays=(0.0, 0.16)),
    )
    results = tmp_path / "o-results.parquet"
    estimate_file(other, results, EstimateConfig(), JobContext("e"))
    out = report_dir(results, tmp_path / "rep", FAST, JobContext("x"), tracks=tracks)
    assert any("none of the 4 tracked trial(s) is in the results" in n for n in out.notes)
    assert (tmp_path / "rep" / "tracking.png").exists()


def test_tracks_without_any_estimate_skip_the_figure(step, tmp_path):
    _, results, tracks = step
    table = tableio.open_source(tracks).read_all()
    blank = table.set_column(
        table.schema.get_field_index("k_hat"), "k_hat", pa.nulls(table.num_rows, pa.float64())
    )
    path = tmp_path / "blank.parquet"
    tableio.write_table(path, blank, dict(table.schema.metadata or {}))
    warnings = []
    out = report_dir(
        results,
        tmp_path / "rep",
        FAST,
        JobContext("x", warn=warnings.append),
        tracks=path,
    )
    assert "tracking_metrics.csv" in out.files and "tracking.png" not in out.files
    assert any("Tracking figure skipped" in w for w in warnings)
    assert pl.read_csv(tmp_path / "rep" / "tracking_metrics.csv")["ss_ape_pct"].null_count() == 12


def _edited(tracks, tmp_path, edit):
    frame = pl.from_arrow(tableio.open_source(tracks).read_all())
    path = tmp_path / "bad.parquet"
    edit(frame).write_parquet(path)
    return path


def _set_at(frame, col, index, value):
    values = frame[col].to_list()
    values[index] = value
    return frame.with_columns(pl.Series(col, values, dtype=frame.schema[col]))


BAD = {
    "missing k_hat": (lambda f: f.drop("k_hat"), "missing column", "k_hat"),
    "unknown method": (lambda f: f.with_columns(pl.lit("rls").alias("method")), "'rls'", "method"),
    "unknown estimator": (
        lambda f: f.with_columns(pl.lit("kalman").alias("estimator")),
        "'kalman'",
        "estimator",
    ),
    "infinite k_hat": (lambda f: _set_at(f, "k_hat", 500, math.inf), "non-finite", "k_hat"),
    "nan k0_true": (lambda f: _set_at(f, "k0_true", 7, math.nan), "non-finite", "k0_true"),
    "gap in k_hat": (lambda f: _set_at(f, "k_hat", 600, None), "no estimate at t", "k_hat"),
    "duplicated rows": (lambda f: pl.concat([f, f.head(3)]), "two rows at t", "t"),
    "non-uniform grid": (
        lambda f: _set_at(f, "t", 300, f["t"][300] + 0.003),
        "not on a uniform grid",
        "t",
    ),
    "delay differs from the results": (
        lambda f: f.with_columns(
            pl.when(pl.col("trial_id") == "x-d160-r0")
            .then(0.08)
            .otherwise(pl.col("delay_s"))
            .alias("delay_s")
        ),
        "0.16 in the results",
        "delay_s",
    ),
    "axis changes within a trial": (
        lambda f: _set_at(f, "axis", 10, "y"),
        "changes within the trial",
        "axis",
    ),
    "zero horizon": (
        lambda f: f.with_columns(pl.lit(0.0).alias("horizon_s")),
        "must be > 0",
        "horizon_s",
    ),
    "no rows": (lambda f: f.head(0), "no rows", None),
    "text k_hat": (
        lambda f: f.with_columns(pl.col("k_hat").cast(pl.String)),
        "expected a number",
        "k_hat",
    ),
}


@pytest.mark.parametrize("case", list(BAD))
def test_bad_tracks_are_refused_and_leave_the_report_as_it_was(step, tmp_path, case):
    _, results, tracks = step
    rep = tmp_path / "rep"
    report_dir(results, rep, FAST, JobContext("first"))
    before = {p.name: p.read_bytes() for p in rep.iterdir()}
    edit, message, column = BAD[case]
    path = _edited(tracks, tmp_path, edit)
    with pytest.raises(InputError) as err:
        report_dir(results, rep, FAST, JobContext("second"), tracks=path)
    text = str(err.value)
    assert message in text and str(path) in text, text
    if column:
        assert f"column '{column}'" in text or f"column {column}" in text, text
    assert {p.name: p.read_bytes() for p in rep.iterdir()} == before
    assert [p.name for p in tmp_path.iterdir() if p.name.startswith(".")] == []


def test_wrong_kind_of_file_as_tracks(step, tmp_path):
    trials, results, _ = step
    with pytest.raises(InputError, match="results file, not a tracks file"):
        report_dir(results, tmp_path / "rep", FAST, JobContext("x"), tracks=results)
    with pytest.raises(InputError, match="trials file, not a tracks file"):
        report_dir(results, tmp_path / "rep", FAST, JobContext("x"), tracks=trials)
    assert not (tmp_path / "rep").exists()


def test_only_one_input_from_stdin(step, tmp_path):
    _, results, _ = step
    with pytest.raises(ConfigError, match="RESULTS and --tracks"):
        report_dir("-", tmp_path / "rep", FAST, JobContext("x"), tracks="-")
    with pytest.raises(ConfigError, match="--samples and --tracks"):
        report_dir(results, tmp_path / "rep", FAST, JobContext("x"), samples="-", tracks="-")


def test_schedule_labels():
    assert schedule_label("60>120@30") == "60→120 N/m at 30 s"
    assert schedule_label("60>120@20:40") == "60→120 N/m at 20–40 s"
    assert schedule_label("60>120@30>60@45:50") == "60→120→60 N/m at 30 s, 45–50 s"
    assert schedule_label("60") == "60 N/m"
    assert schedule_label("ramp up") == "ramp up"


def test_tracking_rows_for_people():
    metrics = pl.DataFrame(
        {
            "trial_id": ["a", "b", "c"],
            "axis": ["x", "x", "y"],
            "delay_s": [0.16, 0.16, 0.0],
            "k0_label": ["60→120 N/m at 30 s"] * 2 + ["60 N/m"],
            "method": ["nwls", "naive", "ols"],
            "truth": ["k0_true", "k0_true", "k_ref"],
            "n_changes": [2, 1, None],
            "change_t_s": [30.0, 30.0, None],
            "k_before": [60.0, 60.33385, None],
            "k_after": [120.0, 120.0, None],
            "settling_s": [8.74, None, None],
            "settled": [True, False, None],
            "converge_s": [4.0, 9.0, None],
            "ss_ape_pct": [6.66, 13.7, 3.0],
            "ss_bias_pct": [6.3, -12.1, None],
            "lag_s": [3.42, 8.5, 0.2],
        }
    )
    head, rows = tables.tracking_metric_rows(metrics)
    assert len(head) == len(rows[0]) == 12
    assert rows[0][6:] == ["60→120 N/m at 30 s (+1 more)", "8.7", "4.0", "6.7", "+6.3", "3.4"]
    assert rows[1][7] == "not settled" and rows[1][10] == "-12.1"
    assert rows[1][6] == "60.33→120 N/m at 30 s"  # 4 significant digits
    assert rows[2][5] == "reference" and rows[2][6] == "–" and rows[2][7] == "–"
    summary = tracking_summary(metrics.with_columns(pl.lit("ew").alias("estimator")))
    head, rows = tables.tracking_summary_rows(summary)
    by_method = {r[3]: r for r in rows}
    assert by_method["NWLS"][5:7] == ["1 / 1", "8.7 / 8.7"]
    assert by_method["Naive"][5:7] == ["0 / 1", "–"]
    assert by_method["OLS"][5] == "–"  # no change of k0: nothing to settle
    json.dumps(rows)  # plain strings only


def test_thin_keeps_every_condition_the_ends_and_few_points():
    from dsest.reports.figures_tracking import thin

    t = np.arange(3000) / 50.0
    stats = pl.DataFrame(
        {
            "axis": ["x"] * 6000,
            "k0_label": ["60 N/m"] * 6000,
            "delay_s": [0.0] * 6000,
            "method": ["nwls"] * 3000 + ["ols"] * 3000,
            "t": np.concatenate([t, t]),
            "mid": np.concatenate([t, -t]),
        }
    )
    out = thin(stats, max_points=600)
    for method, sign in (("nwls", 1), ("ols", -1)):
        part = out.filter(pl.col("method") == method)
        assert 500 <= part.height <= 601
        assert part["t"][0] == 0.0 and part["t"][-1] == t[-1]
        assert (part["mid"].to_numpy() == sign * part["t"].to_numpy()).all()
    assert thin(stats.head(100), max_points=600).height == 100


def test_report_with_kb_tracks_and_the_damping_rows_of_the_figure(step, tmp_path):
    """kb tracks (b_hat, b_ref, b_true) are accepted by dsest report; the figure drawn from
    them directly gets a row of b̂(t) panels under each row of k̂(t)."""
    from matplotlib.image import imread

    from dsest.reports.figures_tracking import tracking_figure

    trials, results, _ = step
    kb = _track(trials, tmp_path / "kb.parquet", "--model", "kb")
    rep = tmp_path / "rep"
    out = report_dir(results, rep, FAST, JobContext("x"), tracks=kb)
    assert TRACKING_FILES <= set(out.files)
    frame = pl.from_arrow(tableio.open_source(kb).read_all())
    assert isinstance(frame, pl.DataFrame)
    k_png = tracking_figure(
        frame.drop("b_hat", "b_ref", "b_true"), tmp_path / "k", vector=None, dpi=60
    )[0]
    (kb_png, kb_svg) = tracking_figure(frame, tmp_path / "kb", vector="svg", dpi=60)
    assert imread(kb_png).shape[0] > 1.6 * imread(k_png).shape[0]  # one row becomes two
    svg = kb_svg.read_text()
    assert "(N·s/m)" in svg and "b̂(t)" in svg and "true k0(t), b(t)" in svg
    # b_hat null everywhere: the stiffness rows only
    nulls = frame.with_columns(pl.lit(None, pl.Float64).alias("b_hat"))
    png = tracking_figure(nulls, tmp_path / "nulls", vector=None, dpi=60)[0]
    assert imread(png).shape == imread(k_png).shape
    # ... and the report's own figure is the kb one: the report keeps the damping columns.
    k_rep = report_dir(results, tmp_path / "rep_k", FAST, JobContext("x"), tracks=step[2])
    assert TRACKING_FILES <= set(k_rep.files)
    assert (
        imread(rep / "tracking.png").shape[0]
        > 1.6 * imread(tmp_path / "rep_k" / "tracking.png").shape[0]
    )
