"""Outputs: refused before any work when they cannot be right; written by their extension."""

from __future__ import annotations

import os
import pty
import shutil
import subprocess
from pathlib import Path

import numpy as np
import polars as pl
import pytest
import scipy.io

DSEST = shutil.which("dsest")
SMALL = ["--axes", "x", "--k0", "60", "--delays", "0,0.16", "--repeats", "2", "--duration", "8"]


@pytest.fixture(scope="module")
def trials(tmp_path_factory) -> Path:
    path = tmp_path_factory.mktemp("trials") / "trials.parquet"
    subprocess.run([DSEST, "ingest", "synth", *SMALL, "-q", "-o", str(path)], check=True)
    return path


def _run(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run([DSEST, *args], capture_output=True, text=True, check=False)


def _refused_before_work(proc: subprocess.CompletedProcess, *words: str) -> None:
    assert proc.returncode == 2, proc.stderr
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1, proc.stderr  # no progress line: nothing was done
    for word in words:
        assert word in lines[0]


@pytest.mark.parametrize("command", ["estimate", "track"])
def test_an_output_that_is_the_input_is_refused(trials, tmp_path, command):
    before = trials.read_bytes()
    (tmp_path / "link.parquet").symlink_to(trials)
    os.link(trials, tmp_path / "hard.parquet")
    for out in (trials, tmp_path / "link.parquet", tmp_path / "hard.parquet"):
        _refused_before_work(_run(command, str(trials), "-o", str(out)), "is the input")
    assert trials.read_bytes() == before


def test_ingest_refuses_to_overwrite_its_own_log_or_mapping(tmp_path):
    log = tmp_path / "log.csv"
    log.write_text("time,x\n0,1\n")
    mapping = tmp_path / "map.toml"
    mapping.write_text("")
    proc = _run("ingest", "csv", str(log), "--mapping", str(mapping), "-o", str(mapping))
    assert proc.returncode == 2, proc.stderr
    assert mapping.read_text() == ""


@pytest.mark.parametrize(
    "out, words",
    [
        ("missing/r.parquet", ("does not exist",)),
        (".", ("is a folder",)),
        ("r.txt", ("extension", ".parquet", ".csv", ".mat")),
        ("r", ("extension",)),
    ],
)
def test_bad_destinations_are_refused_before_any_work(trials, tmp_path, out, words):
    proc = subprocess.run(
        [DSEST, "estimate", str(trials), "-o", out],
        capture_output=True,
        text=True,
        cwd=tmp_path,
        check=False,
    )
    _refused_before_work(proc, "--output", *words)
    assert sorted(os.listdir(tmp_path)) == []


def test_a_trials_file_is_not_written_as_csv(tmp_path):
    proc = _run("ingest", "synth", *SMALL, "-o", str(tmp_path / "t.csv"))
    _refused_before_work(proc, "trials file", ".parquet")


def test_binary_to_a_terminal_is_refused_before_any_work(trials):
    leader, follower = pty.openpty()
    try:
        proc = subprocess.run(
            [DSEST, "estimate", str(trials), "-o", "-"],
            stdout=follower,
            stderr=subprocess.PIPE,
            text=True,
            check=False,
        )
    finally:
        os.close(follower)
        os.close(leader)
    _refused_before_work(proc, "terminal")


def test_csv_reads_back_equal_to_the_parquet_results(trials, tmp_path):
    for ext in ("parquet", "csv", "arrow"):
        proc = _run("estimate", str(trials), "-q", "-o", str(tmp_path / f"r.{ext}"))
        assert proc.returncode == 0, proc.stderr
    parquet = pl.read_parquet(tmp_path / "r.parquet").with_columns(
        pl.col(pl.Categorical).cast(pl.String)
    )
    csv = pl.read_csv(tmp_path / "r.csv", schema=parquet.schema)
    assert csv.equals(parquet, null_equal=True)
    arrow = pl.read_ipc(tmp_path / "r.arrow").with_columns(pl.col(pl.Categorical).cast(pl.String))
    assert arrow.equals(parquet, null_equal=True)


def test_mat_loads_in_scipy_with_the_same_values(trials, tmp_path):
    for ext in ("parquet", "mat"):
        proc = _run("estimate", str(trials), "-q", "-o", str(tmp_path / f"r.{ext}"))
        assert proc.returncode == 0, proc.stderr
    parquet = pl.read_parquet(tmp_path / "r.parquet")
    mat = scipy.io.loadmat(tmp_path / "r.mat", squeeze_me=True)
    results = mat["results"]
    assert set(results.dtype.names) == set(parquet.columns)
    for name in ("k_hat", "k_ref", "ape_pct", "delay_s", "se", "ci_low", "ci_high"):
        expected = parquet[name].cast(pl.Float64).fill_null(np.nan).to_numpy()
        np.testing.assert_array_equal(np.asarray(results[name].item(), float), expected)
    assert list(results["method"].item()) == parquet["method"].cast(pl.String).to_list()
    assert list(results["trial_id"].item()) == parquet["trial_id"].cast(pl.String).to_list()
    assert '"estimate"' in str(mat["dsest_provenance"])
