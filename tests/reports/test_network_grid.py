"""The network grid and the observers: summaries per cell × observer × method, headline,
per-observer reports (each trial counted once), paired observer tests, dsest run."""

from __future__ import annotations

import csv
from pathlib import PurePosixPath

import numpy as np
import polars as pl
import pytest
from click.testing import CliRunner

from dsest import manifest
from dsest.cli.main import cli
from dsest.jobs.run import RUN_WRITES
from dsest.reports.network_grid import grid_rows, headline, headline_table, markdown
from dsest.reports.observers import observer_tests, pair_ids


def _rows():
    """Results of 3 repeats in 4 cells x 2 observers x 2 methods, with known APEs."""
    results, conditions = [], {}
    for jitter in (0.0, 0.03):
        for obs in ("echo", "shift"):
            for r in range(3):
                tid = f"x-k060-d160-j{jitter * 1e3:03.0f}-l00-r{r:02d}-{obs}"
                conditions[tid] = {"jitter_sd_s": jitter, "loss_rate": 0.0, "observer": obs}
                for method, base in (("naive", -12.0), ("nwls", 10.0)):
                    err = base + r  # signed error in %: base, base + 1, base + 2
                    if jitter and obs == "shift" and method == "nwls":
                        err -= 10.0  # the misaligned shift pulls NWLS down
                    if jitter and obs == "echo" and method == "nwls":
                        err += 2.0
                    k_ref = 60.0
                    results.append(
                        {
                            "trial_id": tid,
                            "axis": "x",
                            "k0_nominal": 60.0,
                            "delay_s": 0.16,
                            "method": method,
                            "k_hat": k_ref * (1 + err / 100),
                            "k_ref": k_ref,
                            "ape_pct": abs(err),
                        }
                    )
    results.append(
        {
            "trial_id": "unknown",
            "axis": "x",
            "k0_nominal": 60.0,
            "delay_s": 0.16,
            "method": "nwls",
            "k_hat": 1.0,
            "k_ref": 1.0,
            "ape_pct": 0.0,
        }
    )
    return results, conditions


def test_grid_rows_summarise_each_cell_observer_and_method():
    results, conditions = _rows()
    rows = grid_rows(results, conditions)
    assert len(rows) == 2 * 2 * 2  # the unknown trial is skipped
    cell = {(r["jitter_sd_s"], r["observer"], r["method"]): r for r in rows}
    c = cell[(0.0, "echo", "nwls")]
    assert (c["n"], c["median_ape_pct"], c["q1_ape_pct"], c["q3_ape_pct"]) == (3, 11.0, 10.5, 11.5)
    assert c["median_signed_pct"] == pytest.approx(11.0) and c["ratio_to_constant"] == 1.0
    assert cell[(0.03, "echo", "nwls")]["ratio_to_constant"] == pytest.approx(13.0 / 11.0)
    shift = cell[(0.03, "shift", "nwls")]
    assert shift["median_ape_pct"] == pytest.approx(1.0)
    assert shift["median_signed_pct"] == pytest.approx(1.0)
    assert cell[(0.0, "shift", "naive")]["median_signed_pct"] == pytest.approx(-11.0)
    # sorted: jitter, then echo before shift, then naive before nwls
    assert [(r["jitter_sd_s"], r["observer"], r["method"]) for r in rows[:4]] == [
        (0.0, "echo", "naive"),
        (0.0, "echo", "nwls"),
        (0.0, "shift", "naive"),
        (0.0, "shift", "nwls"),
    ]


def test_headline_and_markdown_show_both_observers():
    rows = grid_rows(*_rows())
    (h,) = headline(rows)
    assert h["echo_ratio"] == pytest.approx(13 / 11)
    assert h["echo_moved"] == pytest.approx(2.0) and h["shift_moved"] == pytest.approx(10.0)
    text = markdown(rows)
    assert "## Headline: NWLS at 160 ms, jitter 30 ms, no loss" in text
    assert "| x | 60 | 11.00 → 13.00 (1.18) | yes | 11.00 → 1.00 (0.09) |" in text
    assert "| 160 | 30 | 0 | 11.0 | 11.0 | 13.0 | 1.0 | 13.0 | 1.0 |" in text
    assert headline([r for r in rows if r["jitter_sd_s"] == 0]) == []


def test_headline_table_for_people():
    head, rows = headline_table(grid_rows(*_rows()))
    assert len(head) == len(rows[0]) and rows[0][3] == "yes"


def test_observer_tests_pair_by_simulated_trial_and_refuse_a_trial_twice():
    results, conditions = _rows()
    frame = pl.DataFrame(
        [
            r
            | {
                "observer": conditions[r["trial_id"]]["observer"],
                "repeat": int(r["trial_id"].split("-r")[1][:2]),
                "jitter_sd_s": conditions[r["trial_id"]]["jitter_sd_s"],
                "loss_rate": 0.0,
            }
            for r in results
            if r["trial_id"] in conditions
        ]
    )
    ids = frame.select(pair_ids(frame).alias("p"))["p"]
    assert ids[0] == "x-k060-d160-j000-l00-r00"
    fam = observer_tests(frame, 0.05)
    # one condition (x, 60, 160 ms) x 2 methods; 6 simulated trials pair echo with shift
    assert fam.table.height == 2 and set(fam.table["observer_a"]) == {"shift"}
    nwls = fam.table.filter(pl.col("method") == "nwls").row(0, named=True)
    assert nwls["n_a"] == 3  # the jitter-0 pairs are identical (zero differences dropped)
    doubled = pl.concat([frame, frame.filter(pl.col("trial_id").str.ends_with("echo")).head(1)])
    with pytest.raises(ValueError, match="appears 2 times"):
        observer_tests(doubled, 0.05)


def test_dsest_run_protocol_network_reports_per_observer(tmp_path):
    out = tmp_path / "net"
    r = CliRunner().invoke(
        cli,
        [
            "run",
            "--protocol",
            "network",
            "--axes",
            "x",
            "--k0",
            "60",
            "--delays",
            "0,0.16",
            "--repeats",
            "2",
            "--duration",
            "12",
            "--dpi",
            "50",
            "-o",
            str(out),
        ],
    )
    assert r.exit_code == 0, r.output
    names = {p.name for p in out.iterdir()}
    assert {
        "network_grid.csv",
        "network_grid.md",
        "network_grid.png",
        "network_grid.pdf",
        "index.html",
        "results.parquet",
        "trials.parquet",
        "wilcoxon_observers.csv",
        "trials.csv",
        "observer_echo",
        "observer_shift",
    } <= names
    assert not any(n.startswith(".") for n in names - {manifest.NAME})  # no temporary left
    # Every file the run wrote (per observer too) is at a place a run declares it writes.
    written = manifest.Manifest.read(out)
    assert written is not None and "observer_echo/index.html" in written.files
    assert all(RUN_WRITES.writes(PurePosixPath(f)) for f in written.files)
    # 2 delays x 3 jitters x 3 losses x 2 repeats = 36 simulated trials per observer
    assert "echo n = 36 trials" in r.stderr and "shift n = 36 trials" in r.stderr
    results = pl.read_parquet(out / "results.parquet")
    for obs in ("echo", "shift"):
        sub = out / f"observer_{obs}"
        trials = pl.read_csv(sub / "trials.csv")
        assert trials.height == 36 and set(trials["observer"]) == {obs}
        # never a trial twice: every comparison's n is the condition's distinct trials
        ids = trials.with_columns(pl.col("trial_id").str.strip_suffix(f"-{obs}").alias("sim"))
        assert ids["sim"].n_unique() == ids.height
        methods = pl.read_csv(sub / "wilcoxon_methods.csv")
        per_cond = trials.group_by("delay_s").len()
        for row in methods.iter_rows(named=True):
            n = per_cond.filter(pl.col("delay_s") == row["delay_s"])["len"][0]
            assert row["n_a"] == row["n_b"] == n == 18
        assert (sub / "ape_boxplot.png").exists() and (sub / "regression.png").exists()
    paired = pl.read_csv(out / "wilcoxon_observers.csv")
    assert paired.height == 2 * 3  # 2 delays x 3 methods
    assert (paired["n_a"] <= 18).all()  # pairs of simulated trials, never pooled copies
    assert results["trial_id"].n_unique() == 72
    page = (out / "index.html").read_text()
    assert "Network grid" in page and "observer_echo/index.html" in page
    with open(out / "network_grid.csv") as fh:
        rows = list(csv.DictReader(fh))
    # 2 delays x 3 jitters x 3 losses x 2 observers x 3 methods
    assert len(rows) == 2 * 3 * 3 * 2 * 3
    assert {r["observer"] for r in rows} == {"echo", "shift"}
    assert all(int(r["n"]) == 2 for r in rows)
    by = {
        (r["delay_s"], r["jitter_sd_s"], r["loss_rate"], r["observer"], r["method"]): float(
            r["median_ape_pct"]
        )
        for r in rows
    }
    # At zero jitter and loss the two observers are the same trial, the same estimates.
    for m in ("naive", "ols", "nwls"):
        assert by[("0.16", "0.0", "0.0", "echo", m)] == by[("0.16", "0.0", "0.0", "shift", m)]
    # naive ignores x1_tilde: the same for both observers in every cell
    naive = np.array(
        [
            [by[(d, j, lo, o, "naive")] for o in ("echo", "shift")]
            for (d, j, lo, o2, m) in by
            if m == "naive" and o2 == "echo"
        ]
    )
    np.testing.assert_array_equal(naive[:, 0], naive[:, 1])
    text = (out / "network_grid.md").read_text()
    assert "## Headline" in text and "## Axis x, k0 = 60 N/m" in text
    # one observer on request: the standard report at the top, n per observer
    one = tmp_path / "echo"
    r = CliRunner().invoke(
        cli,
        [
            "report",
            str(out / "results.parquet"),
            "--samples",
            str(out / "trials.parquet"),
            "--observer",
            "echo",
            "--dpi",
            "50",
            "-q",
            "-o",
            str(one),
        ],
    )
    assert r.exit_code == 0, r.output
    assert pl.read_csv(one / "trials.csv").height == 36
    assert not (one / "observer_echo").exists()
    r = CliRunner().invoke(
        cli,
        [
            "report",
            str(out / "results.parquet"),
            "--samples",
            str(out / "trials.parquet"),
            "--observer",
            "nope",
            "-q",
            "-o",
            str(tmp_path / "x"),
        ],
    )
    assert r.exit_code == 2 and "--observer" in r.stderr


def test_constant_delay_run_has_no_grid(tmp_path):
    out = tmp_path / "c"
    r = CliRunner().invoke(
        cli,
        [
            "run",
            "--axes",
            "x",
            "--k0",
            "60",
            "--delays",
            "0",
            "--repeats",
            "1",
            "--duration",
            "5",
            "--dpi",
            "50",
            "-q",
            "-o",
            str(out),
        ],
    )
    assert r.exit_code == 0, r.output
    assert not (out / "network_grid.md").exists()  # the paper protocol: no grid
    assert not (out / "wilcoxon_observers.csv").exists()
