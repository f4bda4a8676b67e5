"""``dsest run --select EXPR`` and ``--contact``: passed to the run's estimate step (#24)."""

from __future__ import annotations

from pathlib import Path

import polars as pl
import pyarrow.parquet as pq

from dsest import provenance
from tests.cli.test_run import SMALL, invoke


def test_run_passes_select_to_its_estimate(tmp_path: Path) -> None:
    out = tmp_path / "out"
    r = invoke("run", *SMALL, "--methods", "naive", "--select", "t > 1", "-o", out, "-q")
    assert r.exit_code == 0, r.output
    results = pl.read_parquet(out / "results.parquet")
    assert (results["n_selected"] < results["n"]).all() and (results["segments"] == 1).all()
    meta = pq.read_schema(out / "results.parquet").metadata
    config = provenance.decode(meta)["steps"][-1]["config"]
    assert config["select"] == "t > 1"


def test_run_refuses_a_bad_expression_before_any_work(tmp_path: Path) -> None:
    out = tmp_path / "out"
    r = invoke("run", *SMALL, "--select", "x2 >> 0", "-o", out)
    assert r.exit_code == 2 and "position 5" in r.output
    assert not out.exists()
    r = invoke("run", *SMALL, "--contact", "on", "-o", out)
    assert r.exit_code == 2 and "contact" in r.output
    assert not out.exists()
