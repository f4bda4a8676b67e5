"""One message style on stderr (#22 What 7): every usage error is one ``error:`` line,
control bytes in names are escaped, numpy's floating-point warnings never show, a closed
stderr never stops the work, every command reads delays alike, and ingest warns about a
delay that is a large part of a trial."""

import os
import shutil
import subprocess
import sys
from pathlib import Path

import polars as pl
import pyarrow as pa
import pyarrow.parquet as pq
import pytest
from click.testing import CliRunner

from dsest.cli.main import cli

DSEST = shutil.which("dsest") or str(Path(sys.executable).parent / "dsest")
#: A tiny protocol: 2 trials of 10 s.
TINY = ["--axes", "x", "--k0", "60", "--delays", "0", "--repeats", "2", "--duration", "10"]


def invoke(*args):
    return CliRunner().invoke(cli, [str(a) for a in args])


@pytest.fixture(scope="module")
def trials(tmp_path_factory):
    out = tmp_path_factory.mktemp("messages") / "trials.parquet"
    r = invoke("-q", "ingest", "synth", *TINY, "--rate", "200", "-o", out)
    assert r.exit_code == 0, r.output
    return out


@pytest.fixture(scope="module")
def logs(tmp_path_factory):
    """CSV logs of one 10 s trial (200 Hz) and a manifest without delays (``--delay``
    gives it)."""
    tmp = tmp_path_factory.mktemp("messages-logs")
    r = invoke(
        "-q",
        "ingest",
        "synth",
        "--axes",
        "x",
        "--k0",
        "60",
        "--delays",
        "0",
        "--repeats",
        "1",
        "--duration",
        "10",
        "--rate",
        "200",
        "-o",
        tmp / "synth.parquet",
        "--emit-logs",
        tmp / "logs",
    )
    assert r.exit_code == 0, r.output
    logs = tmp / "logs"
    pl.read_csv(logs / "manifest.csv").drop("delay_s").write_csv(logs / "nodelay.csv")
    return logs


def _ingest(logs, out, *args):
    return invoke(
        "ingest",
        "csv",
        "--manifest",
        logs / "nodelay.csv",
        "--mapping",
        logs / "mapping.toml",
        "-o",
        out,
        *args,
    )


def _one_error_line(result) -> str:
    assert result.exit_code == 2, result.output
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: "), result.stderr
    assert "Usage:" not in result.output and "Try '" not in result.output
    return lines[0]


# ------------------------------------------------------------------- usage errors


def test_every_usage_error_is_one_error_line(tmp_path, trials):
    grid = tmp_path / "grid.toml"
    grid.write_text("[base]\nduration_s = 2.0\n[grid]\nseed = [1, 2]\n")
    cases = [
        (("estimate", trials, "--jobs", 0, "-o", tmp_path / "r.parquet"), "error: --jobs: "),
        (("sweep", grid, "--chunk", 0, "-o", tmp_path / "s"), "error: --chunk: "),
        (
            ("plan", "--from", 60, "--to", 72, "--experiments", 1, "-o", tmp_path / "p"),
            "error: --experiments: ",
        ),
        (
            ("plan", "--from", 60, "--to", 72, "--delay", "nan", "-o", tmp_path / "p"),
            "error: --delay: ",
        ),
        (
            (
                "ingest",
                "csv",
                "a.csv",
                "--mapping",
                "m.toml",
                "--delay",
                "nan",
                "-o",
                tmp_path / "i.parquet",
            ),
            "error: --delay: ",
        ),
        (("estimate", trials, "--model", "q", "-o", tmp_path / "r.parquet"), "error: --model: "),
        (("report", trials, "--dpi", 5, "-o", tmp_path / "rep"), "error: --dpi: "),
        (("track", trials, "--jobs", -1, "-o", tmp_path / "t.parquet"), "error: --jobs: "),
        (("run", *TINY, "--jobs", 0, "-o", tmp_path / "run"), "error: --jobs: "),
        (("estimate", trials, "--bogus", "-o", tmp_path / "r.parquet"), "--bogus"),
        (("estimate",), "TRIALS"),
        (("ingest", "csv", "--delay", "0"), "--mapping"),
        (("nosuchcommand",), "nosuchcommand"),
        (("--nosuchoption", "estimate"), "--nosuchoption"),
    ]
    for args, expect in cases:
        line = _one_error_line(invoke(*args))
        assert expect in line, (args, line)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["grid.toml"]


def test_help_is_unchanged():
    r = invoke("estimate", "--help")
    assert r.exit_code == 0 and r.output.startswith("Usage: ") and "--jobs" in r.output
    bare = invoke()  # a group without its command shows its help, as click does
    assert "Usage: " in bare.output and "Commands:" in bare.output


def test_the_dsest_program_prints_one_line_too(tmp_path):
    proc = subprocess.run(
        [
            DSEST,
            "plan",
            "--from",
            "60",
            "--to",
            "72",
            "--experiments",
            "1",
            "-o",
            str(tmp_path / "p"),
        ],
        capture_output=True,
        text=True,
    )
    assert proc.returncode == 2
    assert proc.stderr.splitlines() == ["error: --experiments: 1 is not in the range x>=2"], (
        proc.stderr
    )


# ------------------------------------------------------------- control characters


def test_control_bytes_in_names_are_escaped_in_errors_and_warnings(tmp_path, trials):
    folder = tmp_path / "d\a\bx"
    folder.mkdir()
    missing = invoke("estimate", folder / "t\a.parquet", "-o", tmp_path / "r.parquet")
    assert missing.exit_code == 3
    assert "\a" not in missing.stderr and "\b" not in missing.stderr
    assert "d\\x07\\x08x/t\\x07.parquet" in missing.stderr
    shutil.copy(trials, folder / "t\a.parquet")
    warned = invoke("estimate", folder, "-o", tmp_path / "res\a")  # a study: warnings
    assert warned.exit_code == 0, warned.output
    assert "warning: " in warned.stderr
    assert "\a" not in warned.stderr and "\b" not in warned.stderr
    assert "res\\x07" in warned.stderr  # the info line too
    bad = invoke("estimate", trials, "-o", tmp_path / "r\x1b[31m.txt")
    assert bad.exit_code == 2 and "\x1b" not in bad.stderr and "\\x1b[31m" in bad.stderr


def test_the_error_line_of_a_bad_file_in_a_study_is_escaped(tmp_path, trials):
    study = tmp_path / "study"
    study.mkdir()
    shutil.copy(trials, study / "good.parquet")
    (study / "bad\a.parquet").write_bytes(b"PAR1 not a table PAR1")
    result = invoke("-q", "estimate", study, "-o", tmp_path / "res")
    assert result.exit_code == 3, result.output
    assert "\a" not in result.stderr and "bad\\x07.parquet" in result.stderr


def test_a_usage_error_about_a_control_byte_is_escaped(tmp_path):
    line = _one_error_line(
        invoke("estimate", "x.parquet", "--model", "k\a", "-o", tmp_path / "r.parquet")
    )
    assert "\a" not in line and "k\\x07" in line


# ----------------------------------------------------------- floating-point warnings


def _with_cell(src, dest, column, value):
    table = pq.read_table(src)
    values = table.column(column).to_numpy().copy()
    values[len(values) // 3] = value
    i = table.schema.get_field_index(column)
    pq.write_table(table.set_column(i, table.schema.field(i), pa.array(values)), dest)


def test_numpy_float_warnings_never_reach_stderr_and_1e308_ends_clearly(logs, tmp_path):
    # A 1e308 force cell in a log: the interpolation makes inf. Before: "warning: invalid
    # value encountered in reduce" then the error line. Now only the error line, exit 3.
    copy = tmp_path / "logs"
    shutil.copytree(logs, copy)
    expert = next(copy.glob("*_expert.csv"))
    lines = expert.read_text().splitlines()
    header = lines[0].split(",")
    force = header.index(next(h for h in header if h.startswith("force_")))
    row = lines[len(lines) // 2].split(",")
    row[force] = "1e308"
    lines[len(lines) // 2] = ",".join(row)
    expert.write_text("\n".join(lines) + "\n")
    result = _ingest(copy, tmp_path / "o.parquet", "--delay", "0")
    assert result.exit_code == 3, result.output
    assert result.stderr.strip().splitlines() == [result.stderr.strip()]  # one line
    assert result.stderr.startswith("error: ") and "non-finite" in result.stderr
    assert "encountered" not in result.stderr
    # A mapping scale of 1e308: exit 3 naming the mapping key, no warning line either.
    mapping = copy / "mapping.toml"
    shutil.copy(logs / next(logs.glob("*_expert.csv")).name, expert)  # the good log back
    text = mapping.read_text()
    assert "scale = 0.001" in text
    mapping.write_text(text.replace("scale = 0.001", "scale = 1e308", 1))
    scaled = _ingest(copy, tmp_path / "o.parquet", "--delay", "0")
    assert scaled.exit_code == 3, scaled.output
    assert scaled.stderr.strip().splitlines() == [scaled.stderr.strip()]
    assert "scale 1e+308" in scaled.stderr and "encountered" not in scaled.stderr
    # The same 1e308 in a trials file: a result, each degenerate fit said in words.
    big = tmp_path / "big.parquet"
    _with_cell(logs.parent / "synth.parquet", big, "x2_hat", 1e308)
    est = invoke("estimate", big, "-o", tmp_path / "r.parquet")
    assert est.exit_code == 0, est.output
    assert "encountered" not in est.stderr and "overflowed" in est.stderr


# ---------------------------------------------------------------- a closed stderr


def test_a_closed_stderr_never_stops_the_work(tmp_path):
    """``dsest … 2>&1 | head -1``: the reader of stderr is gone; the job still writes its
    output and exits 0 (before: killed by SIGPIPE, exit 141, nothing written)."""
    out = tmp_path / "t.parquet"
    read, write = os.pipe()
    os.close(read)  # as `head` does once it has its line
    try:
        proc = subprocess.run(
            [DSEST, "-v", "ingest", "synth", *TINY, "-o", str(out)],
            stdout=subprocess.DEVNULL,
            stderr=write,
            timeout=120,
        )
    finally:
        os.close(write)
    assert proc.returncode == 0
    assert pq.read_metadata(out).num_rows == 2 * 10_000
    assert sorted(p.name for p in tmp_path.iterdir()) == ["t.parquet"]


def test_a_closed_stdout_ends_the_job_quietly(tmp_path):
    read, write = os.pipe()
    os.close(read)
    try:
        proc = subprocess.run(
            [DSEST, "ingest", "synth", *TINY, "-o", "-"],
            stdout=write,
            stderr=subprocess.PIPE,
            text=True,
            timeout=120,
        )
    finally:
        os.close(write)
    assert proc.returncode != 0
    assert "Traceback" not in proc.stderr and "Exception ignored" not in proc.stderr
    assert "error" not in proc.stderr


# ---------------------------------------------------------------------- delays


def test_every_delay_option_reads_s_and_ms_alike(logs, tmp_path):
    out = tmp_path / "ms.parquet"
    result = _ingest(logs, out, "--delay", "100ms", "-q")  # refused before
    assert result.exit_code == 0, result.output
    assert pl.read_parquet(out)["delay_s"].unique().to_list() == [0.1]
    seconds = tmp_path / "s.parquet"
    assert _ingest(logs, seconds, "--delay", "0.1s", "-q").exit_code == 0
    assert pl.read_parquet(seconds)["delay_s"].unique().to_list() == [0.1]
    auto = _ingest(logs, tmp_path / "a.parquet", "--delay", "auto", "--max-delay", "300ms", "-q")
    assert auto.exit_code == 0, auto.output
    synth = tmp_path / "synth.parquet"
    r = invoke(
        "-q",
        "ingest",
        "synth",
        "--axes",
        "x",
        "--k0",
        "60",
        "--delays",
        "0,80ms,0.16s",
        "--repeats",
        "1",
        "--duration",
        "2",
        "--rate",
        "100",
        "-o",
        synth,
    )
    assert r.exit_code == 0, r.output
    assert sorted(pl.read_parquet(synth)["delay_s"].unique().to_list()) == [0.0, 0.08, 0.16]


def test_a_bad_delay_is_refused_with_the_same_error_everywhere(logs, tmp_path):
    for bad in ("nan", "inf", "-1", "-5ms"):
        lines = {
            _one_error_line(_ingest(logs, tmp_path / "i.parquet", "--delay", bad)),
            _one_error_line(
                invoke(
                    "ingest",
                    "synth",
                    *TINY[:4],
                    "--delays",
                    f"0,{bad}",
                    "-o",
                    tmp_path / "s.parquet",
                )
            ).replace("--delays", "--delay"),
            _one_error_line(
                invoke("plan", "--from", 60, "--to", 72, "--delay", bad, "-o", tmp_path / "p")
            ),
            _one_error_line(
                invoke("run", *TINY[:4], "--delays", bad, "-o", tmp_path / "r")
            ).replace("--delays", "--delay"),
        }
        assert lines == {
            f"error: --delay: must be a finite number of seconds >= 0 (e.g. 0.08, "
            f"0.08s or 80ms), got {bad!r}"
        }, lines
    line = _one_error_line(
        _ingest(logs, tmp_path / "i.parquet", "--max-delay", "soon", "--delay", "auto")
    )
    assert line.startswith("error: --max-delay: must be a number of seconds")
    assert list(tmp_path.iterdir()) == []


def test_ingest_warns_when_a_delay_is_a_large_part_of_the_trial(logs, tmp_path):
    # 10 s trial: 2 x 2 s is 40 % of it (meant as 2 ms?): a warning, the file is written.
    out = tmp_path / "long.parquet"
    result = _ingest(logs, out, "--delay", "2")
    assert result.exit_code == 0, result.output
    warning = [w for w in result.stderr.splitlines() if w.startswith("warning: ")]
    assert len(warning) == 1, result.stderr
    assert "round trip 2δ = 4 s" in warning[0] and "40 % of the 9.98 s trial" in warning[0]
    assert "written 2ms" in warning[0]
    assert out.exists()
    # 2 x 0.6 s is 12 %: warned, without the unit hint; 2 x 0.4 s is 8 %: silent.
    mid = _ingest(logs, tmp_path / "mid.parquet", "--delay", "0.6").stderr
    assert "12 % of the 9.98 s trial" in mid and "ms" not in mid.split("warning:")[1]
    assert "warning" not in _ingest(logs, tmp_path / "ok.parquet", "--delay", "400ms").stderr
    assert "warning" not in _ingest(logs, tmp_path / "q.parquet", "-q", "--delay", "2").stderr
    # 2δ >= the trial stays an error
    assert _ingest(logs, tmp_path / "no.parquet", "--delay", "5.1").exit_code in (2, 3)
    assert not (tmp_path / "no.parquet").exists()


def test_the_warning_threshold_is_estimates_delay_flag():
    from dsest.estimators.diagnostics import MAX_DELAY_FRACTION
    from dsest.ingest import guards

    assert guards.DELAY_WARN_FRACTION == MAX_DELAY_FRACTION
    assert guards.delay_warning(0.5, 10.0) is None  # exactly 10 %: not over
    assert "11 %" in guards.delay_warning(0.55, 10.0)
    assert guards.delay_warning(float("nan"), 10.0) is None
