"""``dsest info`` as a user runs it: synth -> estimate -> info, text and JSON, a stream
on stdin, and bad input (exit 3, one line naming the file)."""

import hashlib
import json
import re

import pytest
from click.testing import CliRunner

from dsest.cli.main import cli

SYNTH = [
    "ingest",
    "synth",
    "--axes",
    "x",
    "--k0",
    "60",
    "--delays",
    "0,80ms",
    "--repeats",
    "2",
    "--duration",
    "2",
    "--rate",
    "250",
    "--seed",
    "11",
    "-q",
]


def run(*args, input=None):
    return CliRunner().invoke(cli, list(args), input=input)


@pytest.fixture(scope="module")
def files(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("info")
    trials, results = tmp / "t.parquet", tmp / "r.parquet"
    assert run(*SYNTH, "-o", str(trials)).exit_code == 0
    assert run("estimate", str(trials), "-o", str(results), "-q").exit_code == 0
    stream = run("estimate", str(trials), "-o", "-", "-q").stdout_bytes
    return trials, results, stream


def test_results_text_shows_the_chain_back_to_the_seed(files):
    trials, results, _ = files
    res = run("info", str(results))
    assert res.exit_code == 0, res.output
    out = res.stdout
    assert out.splitlines()[0] == f"{results}: results, Parquet"
    assert "12 rows, 4 trials" in out
    assert "x     60                0            2" in out  # axis, k0 (N/m), delay (s), trials
    assert "x     60                0.08         2" in out
    assert "1. ingest synth" in out and "seed 11" in out and "2. estimate" in out
    assert f"{trials}  sha256 {hashlib.sha256(trials.read_bytes()).hexdigest()}" in out
    assert re.search(r"^    k_hat +double +N/m ", out, re.M)
    assert "axis.x.m1" not in out
    assert res.stderr == ""


def test_verbose_shows_the_full_configuration(files):
    res = run("info", "-v", str(files[1]))
    assert res.exit_code == 0
    assert "axis.x.m1 = " in res.stdout and "noise.force_sd = " in res.stdout
    assert "seed = 11" in res.stdout


def test_json_for_scripts(files):
    trials, results, _ = files
    res = run("info", "--json", str(trials), str(results))
    assert res.exit_code == 0
    doc = json.loads(res.stdout)
    t, r = doc["files"]
    assert (t["kind"], r["kind"]) == ("trials", "results")
    assert r["steps"][0]["config"]["seed"] == 11
    assert r["steps"][1]["inputs"][0]["sha256"] == t["sha256"]
    assert t["sha256"] == hashlib.sha256(trials.read_bytes()).hexdigest()
    assert {c["name"]: c["unit"] for c in t["columns"]}["f1"] == "N"


def test_arrow_stream_on_stdin(files):
    res = run("info", "-", input=files[2])
    assert res.exit_code == 0, res.output
    assert res.stdout.startswith("<stdin>: results, Arrow IPC stream")
    assert "seed 11" in res.stdout and "-o -" in res.stdout


def test_stdin_only_once(files):
    res = run("info", "-", "-", input=files[2])
    assert res.exit_code == 2 and "only once" in res.stderr


@pytest.mark.parametrize(
    "content,problem",
    [
        (b"", "empty"),
        (b"hello, world\n", "unknown magic bytes"),
        (b"PAR1" + b"\0" * 40, "not a readable parquet file"),
    ],
)
def test_bad_input_exits_3_naming_the_file(files, tmp_path, content, problem):
    bad = tmp_path / "bad.parquet"
    bad.write_bytes(content)
    res = run("info", str(files[0]), str(bad))
    assert res.exit_code == 3
    assert res.stdout == ""  # nothing half-printed
    lines = res.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith(f"error: {bad}: ") and problem in lines[0]


def test_missing_file(tmp_path):
    res = run("info", str(tmp_path / "nope.parquet"))
    assert res.exit_code == 3 and "nope.parquet: no such file" in res.stderr


def test_help_teaches():
    res = run("info", "--help")
    assert res.exit_code == 0
    assert "Examples:" in res.stdout and "dsest info results.parquet" in res.stdout
    assert "--json" in res.stdout and "DESIGN" not in res.stdout
    assert "info" in run("--help").stdout
