"""``dsest ingest synth`` on the command line: options, exit codes, messages, no partial files."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pyarrow.ipc as ipc
import pytest
from click.testing import CliRunner

from dsest import provenance, tableio
from dsest.cli.main import cli
from dsest.ingest import schema
from dsest.ingest.synth.options import config_from_options

SMALL = ["--duration", "3", "--axes", "x", "--k0", "60", "--delays", "0,80ms", "--repeats", "2"]


def run(args, **kw):
    return CliRunner().invoke(cli, ["ingest", "synth", *args], catch_exceptions=False, **kw)


def test_small_protocol_writes_a_trials_file(tmp_path: Path):
    out = tmp_path / "t.parquet"
    result = run([*SMALL, "--seed", "4", "-q", "-o", str(out)])
    assert result.exit_code == 0, result.output
    source = tableio.open_source(out)
    schema.validate_schema(source.schema, str(out))
    tables = list(source.iter_trials())
    assert [schema.trial_id_of(t) for t in tables] == [
        "x-k060-d000-r00",
        "x-k060-d000-r01",
        "x-k060-d080-r00",
        "x-k060-d080-r01",
    ]
    config = source.provenance["steps"][0]["config"]
    assert config["seed"] == 4 and config["protocol"]["delays_s"] == [0.0, 0.08]
    assert config["duration_s"] == 3.0


@pytest.mark.parametrize(
    "args,key",
    [
        (["--set", "axis.y.m1=-1"], "axis.y.m1"),
        (["--rate", "0"], "sample_rate_hz"),
        (["--delays", "0,40"], "protocol.delays_s"),
        (["--k0", "sixty"], "--k0"),
        (["--axes", "x,z"], "protocol.axes"),
        (["--set", "nonsense"], "--set"),
        (["--set", "noise.colour=1"], "noise.colour"),
    ],
)
def test_invalid_parameters_exit_2_naming_the_key(tmp_path: Path, args, key):
    out = tmp_path / "t.parquet"
    result = run([*args, "-o", str(out)])
    assert result.exit_code == 2
    lines = result.output.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith(f"error: {key}")
    assert "Traceback" not in result.output
    assert not out.exists()


def test_unstable_dyad_exits_3_with_what_to_change(tmp_path: Path):
    out = tmp_path / "t.parquet"
    result = run(
        [*SMALL, "--delays", "0.32", "--set", "axis.x.b1=3", "--set", "axis.x.b2=3", "-o", str(out)]
    )
    assert result.exit_code == 3
    line = result.output.strip()
    assert "\n" not in line and "Traceback" not in line
    for words in ("axis x", "k0 = 60 N/m", "delay 320 ms", "add damping", "coupling.k"):
        assert words in line
    assert not out.exists() and list(tmp_path.iterdir()) == []


def test_config_file_then_set_then_options(tmp_path: Path):
    path = tmp_path / "lab.toml"
    path.write_text("seed = 5\n[protocol]\nrepeats = 4\n[axis.y]\nb1 = 30.0\nb2 = 30.0\n")
    c = config_from_options(
        config=str(path), set_values=("axis.y.b1=40", "protocol.repeats=6"), repeats=2
    )
    assert c.seed == 5 and c.axis["y"].b1 == 40.0 and c.axis["y"].b2 == 30.0
    assert c.protocol.repeats == 2
    assert config_from_options() == config_from_options(seed=None, ideal=None)
    assert config_from_options(ideal=True).ideal is True
    assert config_from_options(delays="0, 0.08s,160ms").protocol.delays_s == (0.0, 0.08, 0.16)


def test_config_file_is_recorded_as_an_input(tmp_path: Path):
    path = tmp_path / "lab.toml"
    path.write_text("seed = 8\n")
    out = tmp_path / "t.parquet"
    result = run([*SMALL, "--config", str(path), "-q", "-o", str(out)])
    assert result.exit_code == 0, result.output
    step = tableio.open_source(out).provenance["steps"][0]
    assert step["config"]["seed"] == 8
    assert step["inputs"] == [{"path": str(path), "sha256": provenance.sha256_file(path)}]


def test_missing_config_file_exits_2(tmp_path: Path):
    result = run(["--config", str(tmp_path / "none.toml"), "-o", str(tmp_path / "t.parquet")])
    assert result.exit_code == 2 and "no such file" in result.output


def test_stdout_is_an_arrow_stream():
    result = CliRunner().invoke(cli, ["ingest", "synth", *SMALL, "-q", "-o", "-"])
    assert result.exit_code == 0
    table = ipc.open_stream(result.stdout_bytes).read_all()
    assert table.num_rows == 4 * 3000 and "k0_true" in table.column_names


def test_emit_logs_writes_logs_next_to_the_trials(tmp_path: Path):
    out = tmp_path / "t.parquet"
    logs = tmp_path / "logs"
    result = run([*SMALL, "-q", "-o", str(out), "--emit-logs", str(logs), "--log-format", "csv"])
    assert result.exit_code == 0, result.output
    assert (logs / "manifest.csv").is_file()
    assert len((logs / "manifest.csv").read_text().strip().splitlines()) >= 4
    assert tableio.open_source(out).num_row_groups == 4


def test_console_script_end_to_end(tmp_path: Path):
    out = tmp_path / "t.parquet"
    exe = Path(sys.executable).parent / "dsest"
    done = subprocess.run(
        [str(exe), "ingest", "synth", *SMALL, "-o", str(out)],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert done.returncode == 0, done.stderr
    assert "synth: 4/4 trials" in done.stderr
    bad = subprocess.run(
        [str(exe), "ingest", "synth", "--set", "axis.x.m1=0", "-o", str(tmp_path / "u.parquet")],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert bad.returncode == 2 and bad.stderr.strip().startswith("error: axis.x.m1")


def test_help_lists_every_synth_option():
    result = CliRunner().invoke(cli, ["ingest", "synth", "--help"])
    assert result.exit_code == 0
    for option in (
        "--config",
        "--axes",
        "--k0",
        "--delays",
        "--repeats",
        "--duration",
        "--rate",
        "--seed",
        "--ideal",
        "--set",
        "--emit-logs",
        "--log-format",
        "--jobs",
        "-o",
    ):
        assert option in result.output
