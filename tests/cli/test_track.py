"""``dsest track``: files, pipes, the live --follow mode, bad input, options."""

import json
import math
import shutil
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import polars as pl
import pyarrow as pa
import pyarrow.ipc as ipc
import pyarrow.parquet as pq
import pytest
from click.testing import CliRunner

from dsest.cli.main import cli
from dsest.estimators.methods import METHODS
from dsest.estimators.recursive import DEGREE, ew_track
from dsest.estimators.regressions import regression_terms
from dsest.estimators.tracks_schema import TRACKS_SCHEMA
from dsest.ingest import schema
from tests.builders import trial, write_trials
from tests.estimators.dyad import dyad_trial, step_k0

DSEST = shutil.which("dsest") or str(Path(sys.executable).parent / "dsest")


def _trials(n_trials=3, duration=12.0, rate=500.0):
    t = np.arange(int(duration * rate)) / rate
    out = []
    for i in range(n_trials):
        delay = (0.0, 0.08, 0.16)[i % 3]
        out.append(
            dyad_trial(
                f"c{i}",
                axis="xy"[i % 2],
                delay_s=delay,
                k0=step_k0(t, at_s=duration / 2),
                k0_nominal=None,
                repeat=i,
                duration_s=duration,
                rate_hz=rate,
                noise_m=1e-5,
                noise_n=0.01,
                seed=i,
            )
        )
    return out


@pytest.fixture(scope="module")
def trials_file(tmp_path_factory):
    return write_trials(tmp_path_factory.mktemp("track") / "trials.parquet", _trials())


def _run(args, **kwargs):
    return CliRunner().invoke(cli, ["track", *map(str, args)], **kwargs)


def _stream_bytes(tables, metadata=None):
    sch = schema.output_schema(tables[0].schema).with_metadata(metadata or {})
    sink = pa.BufferOutputStream()
    with ipc.new_stream(sink, sch) as writer:
        for table in tables:
            writer.write_table(table.cast(sch))
    return sink.getvalue().to_pybytes()


def test_tracks_file_rows_values_and_provenance(trials_file, tmp_path):
    out = tmp_path / "tracks.parquet"
    result = _run([trials_file, "-o", out, "--tau", "2", "--rate", "25", "-q"])
    assert result.exit_code == 0, result.output
    pf = pq.ParquetFile(out)
    assert pf.schema_arrow.remove_metadata() == TRACKS_SCHEMA
    assert pf.num_row_groups == 3  # one per trial
    tracks = pl.read_parquet(out)
    # 12 s at 25 Hz: grid 0, 0.04, ..., 11.96 (the last sample is at 11.998 s).
    per = tracks.filter(pl.col("trial_id") == "c1")
    assert per.height == 300 * 3
    assert per["method"].to_list()[:6] == ["naive", "ols", "nwls"] * 2
    np.testing.assert_allclose(per["t"].to_numpy()[::3], np.arange(300) / 25.0)
    assert set(per["estimator"]) == {"ew"} and set(per["horizon_s"]) == {2.0}
    # k0_true comes from the trial; k_ref is not tracked when the truth is known.
    assert per["k0_true"].to_list()[::3][:150] == [60.0] * 150
    assert per["k_ref"].null_count() == per.height
    # The values are the recursive estimator's at the last sample at or before each t.
    source = pq.read_table(trials_file).filter(
        pa.compute.equal(
            pa.compute.cast(pq.read_table(trials_file).column("trial_id"), pa.string()), "c1"
        )
    )
    sig = {c: source.column(c).to_numpy() for c in ("t", "f1", "x1", "x2_hat", "x1_tilde")}
    at = np.searchsorted(sig["t"], np.arange(300) / 25.0 + 1e-9, side="right") - 1
    for method in METHODS:
        y, phi, w = regression_terms(
            method,
            f1=sig["f1"],
            x1=sig["x1"],
            x2_hat=sig["x2_hat"],
            x1_tilde=sig["x1_tilde"],
            x2_hat_0=sig["x2_hat"][0],
        )
        expected, _ = ew_track(sig["t"], y, phi, w, tau_s=2.0, degree=DEGREE[method], at=at)
        got = per.filter(pl.col("method") == method)["k_hat"].fill_null(np.nan).to_numpy()
        np.testing.assert_allclose(got, expected.k_hat, rtol=1e-9)
    prov = json.loads(pf.metadata.metadata[b"dsest"])
    assert prov["schema"] == "tracks"
    assert [s["step"] for s in prov["steps"]] == ["test", "track"]
    step = prov["steps"][1]
    assert step["config"]["tau_s"] == 2.0 and step["config"]["rate_hz"] == 25.0
    assert step["inputs"][0]["path"] == str(trials_file)
    assert len(step["inputs"][0]["sha256"]) == 64


def test_a_step_is_followed_and_the_naive_bias_stays(tmp_path):
    # The done-when scenario on the quasi-static dyad: 60 -> 120 N/m at 30 s, delay 160 ms.
    t = np.arange(60000) / 1000.0
    path = write_trials(
        tmp_path / "step.parquet", [dyad_trial("s", delay_s=0.16, k0=step_k0(t), k0_nominal=None)]
    )
    out = tmp_path / "tracks.parquet"
    assert _run([path, "-o", out, "-q"]).exit_code == 0
    from dsest.reports.figures_tracking import tracking_metrics_table

    m = {r["method"]: r for r in tracking_metrics_table(pl.read_parquet(out)).to_dicts()}
    assert m["nwls"]["settled"] and m["nwls"]["settling_s"] <= 20.0
    assert m["nwls"]["ss_ape_pct"] < 2.0
    assert m["naive"]["ss_bias_pct"] < -2.0


def test_window_and_reference_options(trials_file, tmp_path):
    out = tmp_path / "w.parquet"
    result = _run(
        [trials_file, "-o", out, "--window", "2", "--methods", "nwls", "--reference", "-q"]
    )
    assert result.exit_code == 0, result.output
    tracks = pl.read_parquet(out)
    assert set(tracks["method"]) == {"nwls"} and set(tracks["estimator"]) == {"window"}
    assert set(tracks["horizon_s"]) == {2.0}
    # The novice-side reference sees the true k0 without delay: once its window has passed
    # the step (6 s; plus the dead-zone time near the turnaround), it is 120.
    late = tracks.filter(pl.col("t") > 9.0)
    np.testing.assert_allclose(late["k_ref"].to_numpy(), 120.0, rtol=0.01)


def test_jobs_and_follow_give_the_same_rows_as_a_plain_run(trials_file, tmp_path):
    outs = {}
    for name, extra in (("plain", []), ("jobs", ["-j", "3"])):
        out = tmp_path / f"{name}.parquet"
        assert _run([trials_file, "-o", out, "-q", *extra]).exit_code == 0
        outs[name] = pl.read_parquet(out)
    assert outs["plain"].equals(outs["jobs"])
    # --follow on a complete Arrow stream file: the same rows (to rounding, chunks differ).
    stream = tmp_path / "trials.arrows"
    tables = [t.slice(i, 777) for t in _trials() for i in range(0, t.num_rows, 777)]
    stream.write_bytes(_stream_bytes(tables))
    out = tmp_path / "follow.parquet"
    result = _run([stream, "--follow", "-o", out, "-q"])
    assert result.exit_code == 0, result.output
    followed = pl.read_parquet(out)
    assert followed.drop("k_hat").equals(outs["plain"].drop("k_hat"))
    np.testing.assert_allclose(
        followed["k_hat"].fill_null(np.nan).to_numpy(),
        outs["plain"]["k_hat"].fill_null(np.nan).to_numpy(),
        rtol=1e-10,
    )


def test_pipe_in_and_out(trials_file, tmp_path):
    whole = pq.read_table(trials_file)
    data = _stream_bytes([whole], metadata=whole.schema.metadata)
    proc = subprocess.run(
        [DSEST, "track", "-", "-o", "-", "-q"], input=data, capture_output=True, check=False
    )
    assert proc.returncode == 0, proc.stderr
    piped = pl.from_arrow(ipc.open_stream(proc.stdout).read_all())
    out = tmp_path / "file.parquet"
    assert _run([trials_file, "-o", out, "-q"]).exit_code == 0
    assert piped.equals(pl.read_parquet(out))


def test_follow_writes_rows_while_the_input_is_still_open(tmp_path):
    """A live logger: batches arrive one by one; rows come out before the input ends."""
    table = _trials(1, duration=6.0)[0]
    sch = schema.output_schema(table.schema)
    proc = subprocess.Popen(
        [DSEST, "track", "-", "--follow", "-o", "-", "--rate", "10", "-q"],
        stdin=subprocess.PIPE,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
    )
    try:
        writer = ipc.new_stream(proc.stdin, sch)
        writer.write_table(table.slice(0, 1000).cast(sch))  # the first 2 s
        proc.stdin.flush()
        reader = ipc.open_stream(proc.stdout)  # blocks until the output's schema arrives
        first = reader.read_next_batch()
        # Grid 0, 0.1, ..., 1.9 s of the first 2 s, three methods: the input is still open.
        assert first.num_rows == 20 * 3
        assert proc.poll() is None
        writer.write_table(table.slice(1000).cast(sch))
        writer.close()
        proc.stdin.close()
        rest = reader.read_all()
        assert proc.wait(timeout=60) == 0, proc.stderr.read()
    finally:
        if proc.poll() is None:
            proc.kill()
    got = pa.concat_tables([pa.Table.from_batches([first]), rest])
    assert got.num_rows == 60 * 3
    np.testing.assert_allclose(got.column("t").to_numpy()[::3], np.arange(60) / 10.0)


def test_follow_a_file_that_is_still_being_written(tmp_path):
    table = _trials(1, duration=6.0)[0]
    data = _stream_bytes([table.slice(0, 1500), table.slice(1500)])
    path = tmp_path / "live.arrows"
    cut = len(data) // 2
    path.write_bytes(data[:cut])  # the logger has written half of it
    out = tmp_path / "tracks.parquet"
    proc = subprocess.Popen(
        [DSEST, "track", str(path), "--follow", "-o", str(out), "-q"], stderr=subprocess.PIPE
    )
    try:
        time.sleep(0.5)
        assert proc.poll() is None  # waiting for more
        with open(path, "ab") as fh:
            fh.write(data[cut:])  # the rest, with the end-of-stream marker
        assert proc.wait(timeout=60) == 0, proc.stderr.read()
    finally:
        if proc.poll() is None:
            proc.kill()
    assert pl.read_parquet(out).height == 6 * 50 * 3


def test_follow_idle_timeout_ends_a_stream_without_its_end_marker(tmp_path):
    table = _trials(1, duration=4.0)[0]
    data = _stream_bytes([table])
    path = tmp_path / "crashed.arrows"
    path.write_bytes(data[:-8])  # no end-of-stream marker: the logger died
    out = tmp_path / "tracks.parquet"
    start = time.monotonic()
    result = subprocess.run(
        [DSEST, "track", str(path), "--follow", "--idle-timeout", "0.5", "-o", str(out)],
        capture_output=True,
        text=True,
        check=False,
    )
    assert result.returncode == 0, result.stderr
    assert time.monotonic() - start < 30
    assert "no new data for 0.5 s" in result.stderr
    assert pl.read_parquet(out).height == 4 * 50 * 3


def test_follow_needs_an_arrow_stream(trials_file, tmp_path):
    result = _run([trials_file, "--follow", "-o", tmp_path / "o.parquet"])
    assert result.exit_code == 3
    assert "--follow needs an Arrow IPC stream" in result.stderr
    assert not (tmp_path / "o.parquet").exists()


def _bad_trials(tmp_path):
    good = trial("g", n=200)

    def with_col(name, values, tid="bad"):
        t = trial(tid, n=200)
        return t.set_column(t.schema.get_field_index(name), name, pa.array(values))

    t = np.arange(200) / 100.0
    nan_f1 = np.ones(200)
    nan_f1[50] = np.nan
    back = t.copy()
    back[70] = back[69]
    return {
        "non-finite": ([good, with_col("f1", nan_f1)], "column 'f1': non-finite value nan"),
        "time": ([good, with_col("t", back)], "column 't': not strictly increasing"),
        "axis": ([good, with_col("axis", ["z"] * 200)], "column 'axis'"),
    }


@pytest.mark.parametrize("case", ["non-finite", "time", "axis"])
def test_bad_input_exits_3_with_one_line_and_no_output(tmp_path, case):
    tables, message = _bad_trials(tmp_path)[case]
    path = write_trials(tmp_path / "bad.parquet", tables)
    out = tmp_path / "tracks.parquet"
    out.write_bytes(b"keep me")
    result = _run([path, "-o", out])
    assert result.exit_code == 3, result.output
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1 and "trial 'bad'" in lines[0] and message in lines[0], lines
    assert out.read_bytes() == b"keep me"
    assert [p.name for p in tmp_path.iterdir() if p.name.startswith(".")] == []
    # The same through --follow on a stream.
    stream = tmp_path / "bad.arrows"
    stream.write_bytes(_stream_bytes(tables))
    result = _run([stream, "--follow", "-o", out])
    assert result.exit_code == 3 and message in result.stderr
    assert out.read_bytes() == b"keep me"


def test_missing_column_and_missing_file(tmp_path):
    table = trial("a", n=50).drop_columns(["x1_tilde"])
    path = tmp_path / "t.parquet"
    pq.write_table(table, path)
    result = _run([path, "-o", tmp_path / "o.parquet"])
    assert result.exit_code == 3 and "column 'x1_tilde': missing column" in result.stderr
    result = _run([tmp_path / "nope.parquet", "-o", tmp_path / "o.parquet"])
    assert result.exit_code == 3 and "no such file" in result.stderr


@pytest.mark.parametrize(
    "args, key",
    [
        (["--tau", "0"], "--tau"),
        (["--tau", "-1"], "--tau"),
        (["--tau", "2", "--window", "4"], "--window"),
        (["--window", "0"], "--window"),
        (["--rate", "0"], "--rate"),
        (["--methods", "magic"], "--methods"),
        (["--methods", "nwls,nwls"], "--methods"),
        (["--eps", "0"], "--eps"),
        (["--min-excitation", "-1"], "--min-excitation"),
    ],
)
def test_bad_options_are_usage_errors(trials_file, tmp_path, args, key):
    out = tmp_path / "o.parquet"
    result = _run([trials_file, "-o", out, *args])
    assert result.exit_code == 2, result.output
    assert key in result.stderr
    assert not out.exists()


def test_tau_inf_is_the_running_batch_estimate(trials_file, tmp_path):
    out = tmp_path / "inf.parquet"
    result = _run([trials_file, "-o", out, "--tau", "inf", "--min-excitation", "0", "-q"])
    assert result.exit_code == 0, result.output
    tracks = pl.read_parquet(out)
    assert set(tracks["horizon_s"]) == {math.inf}
    prov = json.loads(pq.ParquetFile(out).metadata.metadata[b"dsest"])
    assert prov["steps"][-1]["config"]["tau_s"] == "inf"
    from dsest.estimators.nwls import nwls

    source = pl.read_parquet(trials_file).filter(pl.col("trial_id") == "c2")
    last = tracks.filter((pl.col("trial_id") == "c2") & (pl.col("method") == "nwls"))[-1]
    n = int(np.searchsorted(source["t"].to_numpy(), last["t"][0] + 1e-9, side="right"))
    batch = nwls(*(source[c].to_numpy()[:n] for c in ("f1", "x1", "x2_hat", "x1_tilde")))
    assert last["k_hat"][0] == pytest.approx(batch, rel=1e-9)


def test_help_lists_the_options():
    result = CliRunner().invoke(cli, ["track", "--help"])
    assert result.exit_code == 0
    for option in (
        "--tau",
        "--window",
        "--rate",
        "--methods",
        "--follow",
        "--idle-timeout",
        "--min-excitation",
        "--reference",
        "--model",
        "--velocity-window",
        "--robot",
    ):
        assert option in result.output


def test_tracking_figure_and_metrics_from_a_tracks_file(trials_file, tmp_path):
    """What dsest report calls: the figure files and the metrics of a tracks file."""
    from dsest import tableio
    from dsest.reports.figures_tracking import (
        tracking_figure,
        tracking_metrics_table,
        tracking_summary,
    )

    out = tmp_path / "tracks.parquet"
    assert _run([trials_file, "-o", out, "--tau", "1", "-q"]).exit_code == 0
    tracks = tableio.open_source(out).read_all()  # dictionary-typed keys, as a reader gets them
    (tmp_path / "fig").mkdir()
    files = tracking_figure(tracks, tmp_path / "fig" / "tracking.png", vector="svg")
    assert [f.name for f in files] == ["tracking.png", "tracking.svg"]
    assert files[0].read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and files[0].stat().st_size > 10_000
    assert b"<svg" in files[1].read_bytes()[:500]
    metrics = tracking_metrics_table(tracks)
    assert metrics.height == 3 * 3 and set(metrics["truth"]) == {"k0_true"}
    # Each trial steps 60 -> 120 at 6 s; OLS and NWLS follow it (tau = 1 s, short trials).
    good = metrics.filter(pl.col("method") != "naive")
    assert (good["n_changes"] == 1).all() and good["settled"].all()
    assert (good["settling_s"] <= 3 * 1.0 + 2 * good["delay_s"]).all()
    summary = tracking_summary(metrics)
    assert summary.height == 3 * 3 and summary["n"].to_list() == [1] * 9
    with pytest.raises(ValueError):
        tracking_figure(pl.from_arrow(tracks).head(0), tmp_path / "empty")


def test_hardware_trials_are_scored_against_the_novice_side_reference(tmp_path):
    tables = [t.drop_columns(["k0_true"]) for t in _trials(2)]
    path = write_trials(tmp_path / "hw.parquet", tables)
    out = tmp_path / "tracks.parquet"
    assert _run([path, "-o", out, "-q"]).exit_code == 0
    tracks = pl.read_parquet(out)
    assert tracks["k0_true"].null_count() == tracks.height
    assert tracks["k_ref"].null_count() < tracks.height  # --reference is on by default here
    from dsest.reports.figures_tracking import tracking_figure, tracking_metrics_table

    metrics = tracking_metrics_table(tracks)
    assert set(metrics["truth"]) == {"k_ref"}
    # A measured reference has no steps: no settling, but a steady error and a lag. The
    # reference sees k0 at once, the expert side after the delay: OLS/NWLS lag it by ~delay.
    assert metrics["settling_s"].null_count() == metrics.height
    nwls = metrics.filter(pl.col("method") == "nwls")
    assert (nwls["ss_ape_pct"] < 10).all()
    assert (nwls["lag_s"] >= 0).all() and (nwls["lag_s"] <= nwls["delay_s"] + 1.0).all()
    assert len(tracking_figure(tracks, tmp_path / "hw", vector=None)) == 1


def test_offsets_fit_option(trials_file, tmp_path):
    outs = {}
    for mode in ("start", "fit"):
        out = tmp_path / f"{mode}.parquet"
        result = _run([trials_file, "-o", out, "--offsets", mode, "-q"])
        assert result.exit_code == 0, result.output
        outs[mode] = pl.read_parquet(out)
        prov = json.loads(pq.ParquetFile(out).metadata.metadata[b"dsest"])
        assert prov["steps"][-1]["config"]["offsets"] == mode
    a, b = outs["start"], outs["fit"]
    assert a.height == b.height
    assert not np.allclose(a["k_hat"].fill_null(0).to_numpy(), b["k_hat"].fill_null(0).to_numpy())


def test_a_huge_output_rate_is_refused_before_allocating(trials_file, tmp_path):
    out = tmp_path / "o.parquet"
    result = _run([trials_file, "-o", out, "--rate", "1e12"])
    assert result.exit_code == 2, result.output
    assert "--rate" in result.stderr and "memory" in result.stderr
    assert not out.exists()


def _follow_chunks(tmp_path, chunks):
    stream = tmp_path / "chunks.arrows"
    stream.write_bytes(_stream_bytes(chunks))
    out = tmp_path / "f.parquet"
    return _run([stream, "--follow", "-o", out, "-q"]), out


def test_follow_checks_across_chunks_with_trial_row_numbers(tmp_path):
    whole = trial("a", n=300)
    t = whole.column("t").to_numpy().copy()
    # A first row alone, then the rest in two chunks: the same rows as one run.
    parts = [whole.slice(0, 1), whole.slice(1, 150), whole.slice(151)]
    result, out = _follow_chunks(tmp_path, parts)
    assert result.exit_code == 0, result.output
    batch = tmp_path / "b.parquet"
    assert _run([write_trials(tmp_path / "w.parquet", [whole]), "-o", batch, "-q"]).exit_code == 0
    got, want = pl.read_parquet(out), pl.read_parquet(batch)
    assert got.drop("k_hat", "k_ref").equals(want.drop("k_hat", "k_ref"))
    for col in ("k_hat", "k_ref"):  # chunked sums: equal to rounding
        assert np.allclose(
            got[col].fill_null(np.nan).to_numpy(),
            want[col].fill_null(np.nan).to_numpy(),
            rtol=1e-9,
            equal_nan=True,
        )
    # Time going back at a chunk boundary: named with the trial's row number.
    back = whole.set_column(
        whole.schema.get_field_index("t"), "t", pa.array(np.concatenate([t[:200], t[199:299]]))
    )
    result, _ = _follow_chunks(tmp_path, [back.slice(0, 200), back.slice(200)])
    assert result.exit_code == 3
    assert "trial 'a': column 't': not strictly increasing at row 200" in result.stderr
    # A per-trial column that changes between chunks.
    other = whole.slice(150).set_column(
        whole.schema.get_field_index("axis"), "axis", pa.array(["y"] * 150)
    )
    result, _ = _follow_chunks(tmp_path, [whole.slice(0, 150), other])
    assert result.exit_code == 3 and "column 'axis': not constant" in result.stderr


def test_follow_checks_the_round_trip_against_the_whole_trial(tmp_path):
    short = trial("s", n=100, delay_s=0.8)  # 1 s at 100 Hz: 2 delta = 1.6 s
    result, out = _follow_chunks(tmp_path, [short.slice(0, 50), short.slice(50)])
    assert result.exit_code == 3 and "column 'delay_s'" in result.stderr
    assert "too long" in result.stderr


# --- #22: nothing hidden -----------------------------------------------------------------


def _with_column(table: pa.Table, name: str, values) -> pa.Table:
    array = values if isinstance(values, pa.Array) else pa.array(values)
    return table.set_column(table.schema.get_field_index(name), name, array)


def test_a_trial_without_motion_warns_as_estimate_does(tmp_path):
    still = _with_column(trial("still", n=400), "x2_hat", np.zeros(400))
    path = write_trials(tmp_path / "still.parquet", [trial("moving", n=400), still])
    result = _run([path, "-o", tmp_path / "tracks.parquet"])
    assert result.exit_code == 0, result.output
    lines = result.stderr.splitlines()
    for method in METHODS:
        null = [
            x
            for x in lines
            if x.startswith(
                f"warning: trial 'still': {method} estimate is null: k_hat(t) is null at all "
            )
        ]
        assert len(null) == 1 and "min_excitation_m = 0.001 m" in null[0], lines
    assert not any("'moving'" in x and "is null" in x for x in lines)
    tracks = pl.read_parquet(tmp_path / "tracks.parquet")
    assert tracks.filter(pl.col("trial_id") == "still")["k_hat"].null_count() > 0
    # The flags' lines are dsest estimate's, word for word (one helper).
    est = CliRunner().invoke(cli, ["estimate", str(path), "-o", str(tmp_path / "r.parquet")])
    assert est.exit_code == 0, est.output

    def flagged(text):
        return sorted(
            x for x in text.splitlines() if "k_hat flagged" in x and "offset_suspect" not in x
        )

    want = [x for x in flagged(est.stderr) if "'still'" in x]
    assert want and [x for x in flagged(result.stderr) if "'still'" in x] == want
    # -q: nothing.
    quiet = _run([path, "-o", tmp_path / "q.parquet", "-q"])
    assert quiet.exit_code == 0 and quiet.stderr == ""


def test_follow_warns_of_a_track_that_is_null_throughout(tmp_path):
    still = _with_column(trial("still", n=400), "x2_hat", np.zeros(400))
    stream = tmp_path / "still.arrows"
    stream.write_bytes(_stream_bytes([still.slice(0, 150), still.slice(150)]))
    result = _run([stream, "--follow", "-o", tmp_path / "f.parquet"])
    assert result.exit_code == 0, result.output
    for method in METHODS:
        assert (
            f"warning: trial 'still': {method} estimate is null: k_hat(t) is null at all "
            in result.stderr
        ), result.stderr


def _progress_lines(stderr: str, label: str) -> list[str]:
    return [x for x in stderr.splitlines() if x.startswith(f"{label}: ")]


@pytest.mark.parametrize("command", ["track", "estimate"])
def test_progress_counts_trials_not_row_groups(tmp_path, command):
    tables = [trial("a", n=300), trial("b", n=300), trial("c", n=300)]
    whole = pa.concat_tables(tables)
    meta = pq.read_schema(write_trials(tmp_path / "w.parquet", tables)).metadata
    one_group = tmp_path / "one_group.parquet"  # three trials in one row group
    pq.write_table(whole.replace_schema_metadata(meta), one_group)
    split = tmp_path / "split.parquet"  # one trial over three row groups
    pq.write_table(tables[0].replace_schema_metadata(meta), split, row_group_size=100)
    for path, n in ((one_group, 3), (split, 1), (tmp_path / "w.parquet", 3)):
        result = CliRunner().invoke(cli, [command, str(path), "-o", str(tmp_path / "o.parquet")])
        assert result.exit_code == 0, result.output
        lines = _progress_lines(result.stderr, command)
        assert lines and lines[-1].startswith(f"{command}: {n}/{n} trials"), (path.name, lines)
        for line in lines:  # never more trials done than the total it gives
            done, total = line.split()[1].split("/")
            assert int(done) <= int(total), (path.name, lines)


@pytest.mark.parametrize(
    "column, dtype, words",
    [
        ("x1", pa.int32(), "positions are float metres"),
        ("x2_hat", pa.int64(), "positions are float metres"),
        ("f1", pa.int16(), "forces are float newtons"),
    ],
)
def test_an_integer_position_or_force_column_is_refused(tmp_path, column, dtype, words):
    mm = trial("mm", n=300)
    values = np.round(mm.column(column).to_numpy() * 1000)  # millimetres (mN), say
    bad = _with_column(mm, column, pa.array(values.astype(np.int64), dtype))
    path = tmp_path / "int.parquet"  # the column's type is the file's: every trial has it
    pq.write_table(bad, path)
    for command in ("track", "estimate"):
        out = tmp_path / f"{command}.parquet"
        result = CliRunner().invoke(cli, [command, str(path), "-o", str(out)])
        assert result.exit_code == 3, (command, result.output)
        lines = result.stderr.strip().splitlines()
        assert len(lines) == 1, (command, lines)
        assert lines[0].startswith(
            f"error: {path}: trial 'mm': column '{column}': has type {dtype}: {words}"
        ), lines
        assert not out.exists()
    stream = tmp_path / "int.arrows"
    with ipc.new_stream(str(stream), bad.schema) as writer:  # as the file has it: integers
        writer.write_table(bad)
    result = _run([stream, "--follow", "-o", tmp_path / "f.parquet"])
    assert result.exit_code == 3 and f"column '{column}': has type {dtype}" in result.stderr
