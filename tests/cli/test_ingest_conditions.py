"""A manifest's conditions and a trial's several windows, through ``dsest ingest csv`` and
``dsest estimate`` (#24, What 5 and 2): the extra columns are per-trial keys carried into
the trials and the results; repeated ``trial_id`` rows are one trial fitted on the union
of its windows."""

from __future__ import annotations

from pathlib import Path

import polars as pl
import pyarrow.parquet as pq
import pytest
from click.testing import CliRunner

from dsest import provenance
from dsest.cli.main import cli
from dsest.estimators.schema import RESULT_NAMES
from dsest.ingest import schema
from dsest.ingest.conditions import CONDITIONS_KEY, conditions_of
from dsest.jobs.context import JobContext
from dsest.jobs.estimate import EstimateConfig, estimate_file, fit_row_groups
from tests.cli.test_ingest_logs import CSV_MAPPING, _write_csv_logs
from tests.ingest.logdata import dyad_trials

IDS = ("x-k060-d080-r00", "y-k120-d160-r01")


def _invoke(*args: object) -> object:
    return CliRunner().invoke(cli, ["-q", *(str(a) for a in args)], catch_exceptions=False)


@pytest.fixture(scope="module")
def logs(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """Two trials' CSV logs (20 s of 1 Hz movement, on the expert clock from 10 s), the
    mapping and a plain manifest ``manifest.csv``."""
    folder = tmp_path_factory.mktemp("logs")
    (folder / "map.toml").write_text(CSV_MAPPING)
    trials = dyad_trials(
        [("x", 60.0, 0.08), ("y", 120.0, 0.16)],
        duration_s=20.0,
        force_sd=0.01,
        position_sd=5e-6,
        omega=6.283,
    )
    rows = []
    for i, table in enumerate(trials):
        expert, novice = _write_csv_logs(folder, table, seed=i, offset_s=3.25 + i)
        rows.append(
            {
                "trial_id": schema.trial_id_of(table),
                "expert": expert.name,
                "novice": novice.name,
                "axis": table.column("axis")[0].as_py(),
                "delay_s": table.column("delay_s")[0].as_py(),
                "k0_nominal": table.column("k0_nominal")[0].as_py(),
                "novice_offset_s": 3.25 + i,
            }
        )
    pl.DataFrame(rows).write_csv(folder / "manifest.csv")
    return folder


def _manifest(logs: Path, name: str, frame: pl.DataFrame) -> Path:
    path = logs / name
    frame.write_csv(path)
    return path


def _ingest_estimate(logs: Path, manifest: Path, out: Path, *options: str) -> tuple[Path, Path]:
    trials, results = out / f"{manifest.stem}_trials.parquet", out / f"{manifest.stem}.parquet"
    done = _invoke(
        "ingest", "csv", "--manifest", manifest, "--mapping", logs / "map.toml", "-o", trials
    )
    assert done.exit_code == 0, done.output
    done = _invoke("estimate", trials, "-o", results, *options)
    assert done.exit_code == 0, done.output
    return trials, results


def test_extra_columns_are_typed_conditions_in_trials_and_results(logs, tmp_path):
    plain = pl.read_csv(logs / "manifest.csv")
    frame = plain.with_columns(
        pl.Series("speed_deg_s", ["30", "45"]),
        pl.Series("environment", ["foam", "air"]),
        pl.Series("gain", ["0.5", ""]),
        pl.Series("controller", ["2", "PD"]),
    )
    trials, results = _ingest_estimate(logs, _manifest(logs, "cond.csv", frame), tmp_path)
    table = pq.read_table(trials)
    names = ["speed_deg_s", "environment", "gain", "controller"]
    assert table.schema.names[-4:] == names
    assert [str(table.schema.field(n).type) for n in names] == [
        "int64",
        "string",
        "double",
        "string",
    ]
    per_trial = (
        pl.read_parquet(trials)
        .group_by("trial_id")
        .agg(
            [pl.col(n).n_unique().alias(f"{n}_n") for n in names]
            + [pl.col(n).first() for n in names]
        )
    )
    by_trial = {r["trial_id"]: r for r in per_trial.to_dicts()}
    assert all(by_trial[t][f"{n}_n"] == 1 for t in IDS for n in names)  # constant per trial
    assert [by_trial[IDS[0]][n] for n in names] == [30, "foam", 0.5, "2"]
    assert [by_trial[IDS[1]][n] for n in names] == [45, "air", None, "PD"]
    res = pq.read_table(results)
    assert res.schema.names[:9] == ["trial_id", "axis", "delay_s", "k0_nominal", "repeat", *names]
    assert [n for n in res.schema.names if n not in names] == list(RESULT_NAMES)
    rows = res.to_pylist()
    assert len(rows) == 6
    for row in rows:
        expect = [30, "foam", 0.5, "2"] if row["trial_id"] == IDS[0] else [45, "air", None, "PD"]
        assert [row[n] for n in names] == expect
    kinds = {"speed_deg_s": "int64", "environment": "string", "gain": "float64"}
    kinds["controller"] = "string"
    for path in (trials, results):
        assert conditions_of(provenance.decode(pq.read_schema(path).metadata)) == kinds
    last = provenance.decode(pq.read_schema(results).metadata)["steps"][-1]
    assert last["config"][CONDITIONS_KEY] == [list(p) for p in kinds.items()]
    # the estimates are those of the manifest without conditions
    _, bare = _ingest_estimate(logs, logs / "manifest.csv", tmp_path)
    assert pq.read_table(bare).equals(res.drop_columns(names))


def test_without_conditions_nothing_changes(logs, tmp_path):
    trials, results = _ingest_estimate(logs, logs / "manifest.csv", tmp_path)
    assert pq.read_schema(results).names == list(RESULT_NAMES)
    for path in (trials, results):
        steps = provenance.decode(pq.read_schema(path).metadata)["steps"]
        assert all(CONDITIONS_KEY not in s["config"] for s in steps)
        assert all(
            "windows" not in t and "conditions" not in t for t in steps[0]["config"]["trials"]
        )
    assert "select" not in pq.read_schema(trials).names


@pytest.mark.parametrize(
    ("column", "cells", "row", "expect"),
    [
        ("x1", ["1", "2"], "header row", "named like a column of the trials or results"),
        ("k_hat", ["1", "2"], "header row", "named like a column of the trials or results"),
        ("observer", ["a", "b"], "header row", "named like a column of the trials or results"),
        ("speed deg", ["1", "2"], "header row", "is not a valid condition name"),
        ("_hidden", ["1", "2"], "header row", "is not a valid condition name"),
        ("speed_deg_s", ["30", "inf"], "manifest row 2", "must be finite"),
        ("speed_deg_s", ["nan", "30"], "manifest row 1", "must be finite"),
    ],
)
def test_a_bad_condition_exits_2_naming_manifest_row_and_column(
    logs, tmp_path, column, cells, row, expect
):
    frame = pl.read_csv(logs / "manifest.csv").with_columns(pl.Series(column, cells))
    manifest = _manifest(logs, "bad_condition.csv", frame)
    out = tmp_path / "t.parquet"
    done = _invoke(
        "ingest", "csv", "--manifest", manifest, "--mapping", logs / "map.toml", "-o", out
    )
    assert done.exit_code == 2, done.output
    lines = done.output.strip().splitlines()
    assert len(lines) == 1, done.output
    line = lines[0]
    assert f"manifest column {column!r}" in line and str(manifest) in line, line
    assert row in line and expect in line, line
    assert not out.exists()


def _windows(logs: Path, spans: list[tuple[float, float]], **columns: list[str]) -> pl.DataFrame:
    """The manifest with the first trial given as one row per window of ``spans``."""
    plain = pl.read_csv(logs / "manifest.csv")
    first = plain.filter(pl.col("trial_id") == IDS[0])
    rows = [
        first.with_columns(pl.lit(a).alias("start_s"), pl.lit(b).alias("end_s")) for a, b in spans
    ]
    rest = plain.filter(pl.col("trial_id") != IDS[0]).with_columns(
        pl.lit(None, pl.Float64).alias("start_s"), pl.lit(None, pl.Float64).alias("end_s")
    )
    frame = pl.concat([rows[0], rest, *rows[1:]])  # a trial's rows need not be adjacent
    if columns:
        frame = frame.with_columns(pl.Series(k, v) for k, v in columns.items())
    return frame


def test_repeated_trial_rows_are_one_trial_fitted_on_the_union_of_its_windows(logs, tmp_path):
    frame = _windows(logs, [(18.0, 24.0), (12.0, 16.0)])
    trials, results = _ingest_estimate(logs, _manifest(logs, "windows.csv", frame), tmp_path)
    table = pq.read_table(trials)
    assert sorted(set(table.column("trial_id").to_pylist())) == list(IDS)
    one = table.filter(pq.read_table(trials).column("trial_id").to_numpy() == IDS[0])
    select = one.column("select")[0].as_py()
    assert select == "(t <= 4) or (t >= 6 and t <= 12)"  # the span 12-24 s, from 0
    t = one.column("t").to_numpy()
    assert t[0] == 0.0 and abs(t[-1] - 12.0) < 0.01
    inside = int(((t <= 4) | ((t >= 6) & (t <= 12))).sum())
    rows = {(r["trial_id"], r["method"]): r for r in pq.read_table(results).to_pylist()}
    for method in ("naive", "ols", "nwls"):
        row = rows[(IDS[0], method)]
        assert (row["segments"], row["n_selected"], row["n"]) == (2, inside, t.size)
        assert row["ci_low"] is not None and row["ci_low"] < row["k_hat"] < row["ci_high"]
        assert rows[(IDS[1], method)]["segments"] == 1
    # the same as the span cut by one row and its select given as --select: one estimate
    span = _windows(logs, [(12.0, 24.0)])
    _, direct = _ingest_estimate(
        logs, _manifest(logs, "span.csv", span), tmp_path, "--select", select
    )
    keys = ("k_hat", "ci_low", "ci_high", "se", "n_selected", "segments", "k_ref", "flags")
    for row in pq.read_table(direct).to_pylist():
        if row["trial_id"] == IDS[0]:
            assert {k: row[k] for k in keys} == {k: rows[(IDS[0], row["method"])][k] for k in keys}
    config = provenance.decode(pq.read_schema(trials).metadata)["steps"][0]["config"]
    windowed = next(t for t in config["trials"] if t["trial_id"] == IDS[0])
    assert windowed["windows"] == [[12.0, 16.0], [18.0, 24.0]]
    assert windowed["window"] == [12.0, 24.0]


def test_a_segment_column_labels_windows_and_the_trials_select_applies_inside(logs, tmp_path):
    frame = _windows(
        logs,
        [(12.0, 16.0), (18.0, 24.0)],
        segment=["push1", "", "push2"],
        select=["x2 > 0", "", "x2 > 0"],
    )
    trials, results = _ingest_estimate(logs, _manifest(logs, "segments.csv", frame), tmp_path)
    table = pq.read_table(trials)
    assert "segment" not in table.schema.names  # a label, not a condition
    selects = dict(
        zip(table.column("trial_id").to_pylist(), table.column("select").to_pylist(), strict=True)
    )
    assert selects[IDS[0]] == "((t <= 4) or (t >= 6 and t <= 12)) and (x2 > 0)"
    assert selects[IDS[1]] is None  # its row gives no select
    row = next(r for r in pq.read_table(results).to_pylist() if r["trial_id"] == IDS[0])
    assert row["segments"] >= 2


@pytest.mark.parametrize(
    ("spans", "columns", "column", "expect"),
    [
        ([(12.0, 16.0), (None, None)], {}, "trial_id", "duplicate trial id (also in row 1)"),
        ([(12.0, 16.0), (18.0, 24.0)], {"segment": ["a", "", "a"]}, "segment", "duplicate segment"),
        (
            [(12.0, 16.0), (18.0, 24.0)],
            {"k0_nominal": ["60", "120", "90"]},
            "k0_nominal",
            "only start_s, end_s, segment may differ",
        ),
        (
            [(12.0, 16.0), (18.0, 24.0)],
            {"speed_deg_s": ["30", "45", "31"]},
            "speed_deg_s",
            "in row 1",
        ),
    ],
)
def test_windows_that_disagree_exit_3_naming_row_and_column(
    logs, tmp_path, spans, columns, column, expect
):
    frame = _windows(logs, [(a or 0.0, b or 0.0) for a, b in spans], **columns)
    if spans[-1] == (None, None):
        frame = frame.with_columns(
            pl.when(pl.int_range(pl.len()) == 2).then(None).otherwise(pl.col(c)).alias(c)
            for c in ("start_s", "end_s")
        )
    manifest = _manifest(logs, "bad_windows.csv", frame)
    out = tmp_path / "t.parquet"
    done = _invoke(
        "ingest", "csv", "--manifest", manifest, "--mapping", logs / "map.toml", "-o", out
    )
    assert done.exit_code == 3, done.output
    line = done.output.strip()
    assert str(manifest) in line and f"column {column!r}" in line and "manifest row 3" in line, line
    assert expect in line, line
    assert not out.exists()


def test_a_file_fitted_in_parts_carries_its_conditions(logs, tmp_path):
    """A study fits a big file's row groups on several workers (fit_row_groups) and writes
    the results from their outcomes: the same results, conditions included."""
    frame = pl.read_csv(logs / "manifest.csv").with_columns(pl.Series("env", ["foam", "air"]))
    trials, whole = _ingest_estimate(logs, _manifest(logs, "parts.csv", frame), tmp_path)
    config = EstimateConfig()
    first, identity = fit_row_groups(trials, config, range(0, 1))
    second, _ = fit_row_groups(trials, config, range(1, 2), identity=identity)
    out = tmp_path / "parts.parquet"
    estimate_file(
        trials, out, config, JobContext("test"), fitted=[*first, *second], identity=identity
    )
    assert pq.read_table(out).equals(pq.read_table(whole))
    assert pq.read_table(out).column("env").to_pylist() == ["foam"] * 3 + ["air"] * 3
