"""The pieces compose in a shell pipeline:
``dsest ingest synth -o - | dsest estimate - -o - > results.arrow``."""

import shutil
import subprocess
import sys
from pathlib import Path

import polars as pl

from dsest import tableio

DSEST = shutil.which("dsest") or str(Path(sys.executable).parent / "dsest")


def test_synth_estimate_pipeline_through_a_shell(tmp_path):
    out = tmp_path / "results.arrow"
    cmd = (
        f"set -o pipefail; '{DSEST}' ingest synth --axes x --k0 60,120 --delays 0,160ms "
        f"--repeats 2 --duration 8 --rate 250 -o - -q | '{DSEST}' estimate - -o - -q "
        f"> '{out}'"
    )
    proc = subprocess.run(["bash", "-c", cmd], capture_output=True, cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr
    assert proc.stderr == b""
    source = tableio.open_source(out)
    assert source.format == "arrow_stream"
    results = pl.from_arrow(source.read_all())
    assert results.height == 8 * 3 and results["k_hat"].is_not_null().all()
    steps = source.provenance["steps"]
    assert [s["step"] for s in steps] == ["ingest synth", "estimate"]
    assert steps[1]["inputs"][0]["path"] == "<stdin>"
    # the arrow stream is a valid input for the next step too
    rep = tmp_path / "rep"
    proc = subprocess.run(
        [DSEST, "report", str(out), "-o", str(rep), "-q", "--dpi", "60"], capture_output=True
    )
    assert proc.returncode == 0, proc.stderr
    assert (rep / "index.html").exists() and not (rep / "regression.png").exists()


def test_pipeline_failure_propagates(tmp_path):
    cmd = (
        f"set -o pipefail; '{DSEST}' ingest synth --repeats 0 -o - -q | "
        f"'{DSEST}' estimate - -o - -q > '{tmp_path / 'r.arrow'}'"
    )
    proc = subprocess.run(["bash", "-c", cmd], capture_output=True)
    assert proc.returncode != 0
    assert b"Traceback" not in proc.stderr
